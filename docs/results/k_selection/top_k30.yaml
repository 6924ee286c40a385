top_k: 30
