# `packing train manager --config docs/results/manager_volume05_fit/config.yaml --packing-config config/bestfit_volume05.yaml`:
# as manager_volume05 (bestfit-20 labels rescored: 10 candidates, voids per unit of volume**0.5), with the
# fit maps weighted the same way (fit_exponent 0.5; README, the learned manager).
labels: out/manager_labels_p05
out: out/train_manager_p05fit
seed: 0
width: 16
factor: 4
temperature: 0.05
fit_exponent: 0.5
learning_rate: 0.0005
batch_states: 16
steps: 1500
log_every: 100
checkpoint_minutes: 5.0
validation_cases: 6
validation_episodes: 2
validation_set: hard
validation_items: 50
episode_every: 500
init: default
