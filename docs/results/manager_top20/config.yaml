# `packing train manager --config docs/results/manager_top20/config.yaml --packing-config
# config/bestfit_top20.yaml`: the shipped manager fine-tuned on labels of the bestfit teacher scoring
# the 20 largest objects (`packing label --set hard --cases 40` and `--set easy --cases 15`, `--teacher
# bestfit+hm --config config/bestfit_top20.yaml --out out/manager_labels20`).
labels: out/manager_labels20
out: out/train_manager20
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
