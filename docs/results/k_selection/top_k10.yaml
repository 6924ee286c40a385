top_k: 10
top_k_irregular: 0  # fixed K
