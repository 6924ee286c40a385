# `packing train manager --config docs/results/manager_wide/config.yaml --packing-config config/wide_pool.yaml`:
# a DAgger round on a wider pool (README, the learned manager): the round-one DAgger manager
# (docs/results/manager_volume05_dagger/manager.pt) trained further on its teacher's (bestfit+hm at volume**0.5)
# labels of the states it reaches itself on training cases of a wider pool (200 random_urdfs blobs instead of 60:
# config/wide_pool.yaml with `pybullet_random_urdfs: 200`, which took folders 000-200, so one held-out blob, folder
# 200, was in 9 of the 60 labelled cases; the config now takes 199): `packing label --config ... --set hard --cases 40
# --seed 4000 --teacher bestfit+hm --visit sp --manager-checkpoint docs/results/manager_volume05_dagger/manager.pt`,
# and `--set easy --cases 20` the same.
labels: out/labels_wide
out: out/train_manager_wide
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
episode_every: 400
init: docs/results/manager_volume05_dagger/manager.pt
