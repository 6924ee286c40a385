heuristics:
  bestfit_checks: 8
