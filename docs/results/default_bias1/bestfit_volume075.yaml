# The sequence teacher `bestfit` with the voids of each candidate's best HM placement counted per unit of
# volume**0.75: between config/bestfit_volume05.yaml (more objects) and the default ratio (more J); tried on
# 48 easy training cases with hm-contact placements (docs/learned_manager.md, "Against every heuristic pairing").
heuristics:
  bestfit_candidates: 10
  bestfit_volume_exponent: 0.75
