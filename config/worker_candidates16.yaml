# The learned worker re-ranking HM's 16 best candidates instead of the 64 it was trained on
# (heuristics.worker_candidates): fewer orientations through the U-Net, about a third less time per
# object. 16 from training cases, where the worker's choice lies among HM's first 16 in 92 % (hard) and
# 98 % (easy) of decisions. On 30 test cases per set bbox-pp is level with 64; sp-pp loses about
# 0.01 J (README, "The learned worker", fewer candidates). Use with bbox-pp, sp-pp, ...
heuristics:
  worker_candidates: 16
