# K = top_k (20) throughout, as before top_k_irregular = 30 became the default: the setting of every
# table in the README measured before it (they say so) and of the shipped checkpoints' training labels.
# `packing benchmark|plan|label --config config/fixed_k.yaml ...`
top_k_irregular: 0
