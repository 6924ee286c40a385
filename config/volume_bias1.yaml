# The learned manager with a small bias toward large objects: its score plus 1 per e-fold of a candidate's
# volume (heuristics.manager_volume_bias). Chosen on 48 easy training cases (docs/learned_manager.md,
# "A smaller bias"); with it `sp-pp` is above `random+hm` in objects and above `volume+hm` in J on the
# 100 easy test cases (README, status table). Use with sp-hm, sp-pp, sp-check+...
heuristics:
  manager_volume_bias: 1.0
