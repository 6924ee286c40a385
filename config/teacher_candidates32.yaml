# The physics teachers try 32 of HM's candidates instead of 8: what re-ranking only HM's top 8 (the
# action set of bbox-pp) costs (README, the learned worker).
# `packing benchmark --config config/teacher_candidates32.yaml --methods bbox+hm-settled ...`
heuristics:
  teacher_candidates: 32
