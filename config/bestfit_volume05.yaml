# The sequence teacher `bestfit` over the 10 largest remaining objects, the voids of each one's best HM
# placement counted per unit of volume**0.5 instead of per unit of volume, so a smaller object that fits
# as well goes first more often (README, the learned manager; chosen on training cases):
# `packing benchmark|label --config config/bestfit_volume05.yaml --methods bestfit+hm ...`.
heuristics:
  bestfit_candidates: 10
  bestfit_volume_exponent: 0.5
