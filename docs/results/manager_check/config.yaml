# `packing train manager --config docs/results/manager_check/config.yaml --packing-config config/bestfit_volume05.yaml`:
# the DAgger manager (docs/results/manager_volume05_dagger) fine-tuned on the labels of the physics-checked
# teacher's own episodes (`packing label --teacher bestfit-check+hm --config config/bestfit_volume05.yaml`,
# 40 hard + 30 easy training cases; README, the learned manager).
labels: out/labels_check
out: out/train_manager_check
seed: 0
width: 16
factor: 4
temperature: 0.05
fit_exponent: 0.5
learning_rate: 0.0005
batch_states: 16
steps: 1200
log_every: 100
checkpoint_minutes: 5.0
validation_cases: 6
validation_episodes: 2
validation_set: hard
validation_items: 50
episode_every: 400
init: docs/results/manager_volume05_dagger/manager.pt
