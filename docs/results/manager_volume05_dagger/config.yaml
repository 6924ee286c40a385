# `packing train manager --config docs/results/manager_volume05_dagger/config.yaml --packing-config config/bestfit_volume05.yaml`:
# one DAgger round: the manager_volume05_own fine-tune trained further on its teacher's labels of its own
# episodes plus of the states a mid-run checkpoint of it visited (`packing label --teacher bestfit+hm --config
# config/bestfit_volume05.yaml --visit sp --manager-checkpoint ...`, 30 easy + 30 hard training cases from seed
# 2000), all in one folder of label keys (README, the learned manager).
labels: out/labels_p05_aggregate
out: out/train_manager_p05dagger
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
init: out/train_manager_p05own/manager.pt
