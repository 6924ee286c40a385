# The learned manager chooses among the 30 largest bounding boxes while most remaining objects are
# hard-shaped (the pool's easy/hard rule), else among top_k (20). On 16 training cases per set K = 30 packed
# +1.56 +- 0.85 hard objects over K = 20 at the same J and lost J on easy (README, the learned manager, "K").
# `packing benchmark|plan --config config/top_k_irregular.yaml --methods sp-pp ...`
top_k_irregular: 30
