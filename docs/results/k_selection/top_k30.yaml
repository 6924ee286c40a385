top_k: 30
top_k_irregular: 0  # fixed K
