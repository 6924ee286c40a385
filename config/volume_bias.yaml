# The learned manager with a bias toward large objects: its score plus 4 per e-fold of a candidate's
# volume (heuristics.manager_volume_bias). More volume packed (C) for fewer objects; chosen on easy
# training cases (README, "The learned manager", volume bias). Use with sp-hm, sp-pp, sp-check+...
heuristics:
  manager_volume_bias: 4.0
