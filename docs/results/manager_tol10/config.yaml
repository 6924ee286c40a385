# `packing train manager --config docs/results/manager_tol10/config.yaml --packing-config config/bestfit_top20_tol10.yaml`:
# the shipped manager fine-tuned on bestfit-20 labels rescored with near-ties by volume
# (scripts/rescore_sequence_labels.py --tolerance 0.1; README, the learned manager).
labels: out/manager_labels20_tol10
out: out/train_manager_tol10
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
