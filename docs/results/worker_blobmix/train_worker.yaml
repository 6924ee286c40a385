# The shipped worker fine-tuned on more blob shapes (docs/learned_worker.md, "More blob shapes for the worker").
# Labels (collision-shape object heightmaps, teacher bbox+hm-contact, training cases only):
#   packing label --config config/wide_pool_collision.yaml --set hard --cases 100 --seed 8000 --teacher bbox+hm-contact --out out/labels_blobmix --workers 2
#   packing label --config config/collision_objects.yaml --set hard --cases 70 --teacher bbox+hm-contact --out out/labels_blobmix --workers 2
#   packing label --config config/collision_objects.yaml --set easy --cases 50 --teacher bbox+hm-contact --out out/labels_blobmix --workers 2
# then: packing train worker --config docs/results/worker_blobmix/train_worker.yaml --packing-config config/wide_pool_collision.yaml
labels: out/labels_blobmix
out: out/blobmix/train
seed: 0
width: 16
factor: 2
temperature: 0.25
learning_rate: 0.0005
batch_states: 8
steps: 1200
log_every: 50
checkpoint_minutes: 5.0
validation_cases: 4
candidates: 64
target: choice
rank_prior: true
init: default
