# The sequence teacher `bestfit` scoring the 20 largest remaining objects instead of 10 (the manager's K):
# `packing benchmark|label --config config/bestfit_top20.yaml --methods bestfit+hm ...` (README, the learned manager).
heuristics:
  bestfit_candidates: 20
