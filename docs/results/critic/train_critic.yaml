# The shipped stability critic's training (`packing train critic --config docs/results/critic/train_critic.yaml`).
# Labels: `packing label --stability-of sp+pp --checks 5 --items 50 --set easy --cases 60 --seed 7000
#          --out out/stab/labels_easy` and `--set hard --cases 40 --seed 7200 --out out/stab/labels_hard`.
labels: out/stab/labels_easy,out/stab/labels_hard
out: docs/results/critic
seed: 0
width: 16
factor: 2
view: 64
learning_rate: 0.001
batch: 64
steps: 2000
unstable_weight: 3.0
threshold: 0.5
log_every: 100
checkpoint_minutes: 3.0
validation_cases: 8
