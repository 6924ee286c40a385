# `packing train manager --config docs/results/manager_volume05/config.yaml --packing-config config/bestfit_volume05.yaml`:
# the shipped manager fine-tuned on bestfit-20 labels rescored as the 10-candidate teacher with voids per
# unit of volume**0.5 (scripts/rescore_sequence_labels.py --volume-exponent 0.5 --candidates 10; README, the learned manager).
labels: out/manager_labels_p05
out: out/train_manager_p05
seed: 0
width: 16
factor: 4
temperature: 0.05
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
