# The sequence teacher `bestfit` over the 20 largest remaining objects, near-ties (fit ratios within 10 %
# of the best) going to the largest mesh volume (README, the learned manager; chosen on training cases):
# `packing benchmark|label --config config/bestfit_top20_tol10.yaml --methods bestfit+hm ...`.
heuristics:
  bestfit_candidates: 20
  bestfit_tolerance: 0.1
