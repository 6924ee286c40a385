heuristics:
  bestfit_checks: 3
