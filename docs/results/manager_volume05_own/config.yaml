# `packing train manager --config docs/results/manager_volume05_own/config.yaml --packing-config config/bestfit_volume05.yaml`:
# the shipped manager fine-tuned on the p = 0.5 teacher's own episodes (`packing label --teacher bestfit+hm
# --config config/bestfit_volume05.yaml`, 45 easy + 60 hard training cases), fit maps weighted as the teacher
# (README, the learned manager). Planned for 3000 steps, stopped at a checkpoint at 1509 (validation loss rising).
labels: out/labels_p05
out: out/train_manager_p05own
seed: 0
width: 16
factor: 4
temperature: 0.05
fit_exponent: 0.5
learning_rate: 0.0005
batch_states: 16
steps: 1509
log_every: 100
checkpoint_minutes: 5.0
validation_cases: 6
validation_episodes: 2
validation_set: hard
validation_items: 50
episode_every: 500
init: default
