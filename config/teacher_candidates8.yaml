# The physics teachers try 8 of HM's candidates instead of 32 (the default): how the tables with a
# `-check` / `-settled` placement measured before the default changed were made, and the action set of
# bbox-pp (README, the learned worker).
# `packing benchmark --config config/teacher_candidates8.yaml --methods bbox+hm-check ...`
heuristics:
  teacher_candidates: 8
