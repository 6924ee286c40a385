top_k: 10
