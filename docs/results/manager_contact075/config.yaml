# `packing train manager --config docs/results/manager_contact075/config.yaml --packing-config
# docs/results/default_bias1/bestfit_volume075.yaml`: the shipped manager fine-tuned toward the bestfit
# teacher with side-contact placements and voids per unit of volume**0.75, on that teacher's labels of the
# states the shipped manager (with the default volume bias) visits (`packing label --teacher
# bestfit+hm-contact --config docs/results/default_bias1/bestfit_volume075.yaml --visit sp`, 80 easy training
# cases from seed 6000; no hard labels: on hard this teacher packs fewer objects than the shipped order;
# docs/learned_manager.md, "A student of the side-contact teacher").
labels: out/labels_c075
out: out/train_manager_c075
seed: 0
width: 16
factor: 4
temperature: 0.05
fit_exponent: 1.0           # the shipped manager's fit maps (its weights were trained on them)
learning_rate: 0.0005
batch_states: 16
steps: 1000
log_every: 100
checkpoint_minutes: 5.0
validation_cases: 6
validation_episodes: 2
validation_set: easy
validation_items: 50
episode_every: 500
init: default
