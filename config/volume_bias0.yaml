# The learned manager's own order, without the default bias toward large objects
# (heuristics.manager_volume_bias 0; the default is 1 since 2026-12-24). Every sp-* row measured before then
# used it (README, status table; docs/learned_manager.md, "A smaller bias"). Use with sp-hm, sp-pp, sp-check+...
heuristics:
  manager_volume_bias: 0.0
