# The learned order with half the default bias toward large objects (selection: docs/results/critic/bias_rule.txt)
heuristics:
  manager_volume_bias: 0.5
