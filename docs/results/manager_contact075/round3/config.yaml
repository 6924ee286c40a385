# Round 3 of the side-contact DAgger (docs/learned_manager.md, "A student of the side-contact teacher"):
# labels of the states the round-2 manager visits on 120 easy training cases from seed 6300 (`packing label
# --set easy --cases 120 --seed 6300 --teacher bestfit+hm-contact --config
# docs/results/default_bias1/bestfit_volume075.yaml --visit sp --manager-checkpoint
# docs/results/manager_contact075/round2/manager.pt --out out/labels_c075`), added to rounds 1-2's in the
# same folder, then 600 steps from the round-2 weights.
labels: out/labels_c075
out: out/train_manager_c075r3
seed: 0
width: 16
factor: 4
temperature: 0.05
fit_exponent: 1.0           # the shipped manager's fit maps (its weights were trained on them)
learning_rate: 0.0005
batch_states: 16
steps: 600
log_every: 100
checkpoint_minutes: 5.0
validation_cases: 6
validation_episodes: 2
validation_set: easy
validation_items: 50
episode_every: 300
init: docs/results/manager_contact075/round2/manager.pt  # round 2, the same file as out/train_manager_c075r2/manager.pt
