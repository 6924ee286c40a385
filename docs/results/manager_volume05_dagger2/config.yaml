# `packing train manager --config docs/results/manager_volume05_dagger2/config.yaml --packing-config config/bestfit_volume05.yaml`:
# a second DAgger round: the first round's manager (manager_volume05_dagger) trained 800 more steps on all the labels
# before plus its teacher's labels of the states it visited itself (`packing label --teacher bestfit+hm --config
# config/bestfit_volume05.yaml --visit sp --manager-checkpoint docs/results/manager_volume05_dagger/manager.pt --seed 3000`,
# 30 easy + 30 hard training cases), all in one folder of label keys (README, the learned manager).
labels: out/labels_p05_aggregate2
out: out/train_manager_p05dagger2
seed: 0
width: 16
factor: 4
temperature: 0.05
fit_exponent: 0.5
learning_rate: 0.0005
batch_states: 16
steps: 800
log_every: 100
checkpoint_minutes: 5.0
validation_cases: 6
validation_episodes: 2
validation_set: hard
validation_items: 50
episode_every: 500
init: docs/results/manager_volume05_dagger/manager.pt
