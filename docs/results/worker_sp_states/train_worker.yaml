# The shipped worker fine-tuned on hm-contact labels of the learned order's states and of the bounding-box order's
# (docs/learned_worker.md, "The worker on the learned order's states"). Labels (collision-shape object heightmaps):
#   packing label --config config/collision_objects.yaml --set easy --cases 80 --seed 7000 --teacher sp+hm-contact --out out/labels_ppsp --workers 2
#   packing label --config config/collision_objects.yaml --set hard --cases 40 --seed 7000 --teacher sp+hm-contact --out out/labels_ppsp --workers 2
#   packing label --config config/collision_objects.yaml --set hard --cases 70 --teacher bbox+hm-contact --out out/labels_ppsp --workers 2
#   packing label --config config/collision_objects.yaml --set easy --cases 50 --teacher bbox+hm-contact --out out/labels_ppsp --workers 2
# then: packing train worker --config docs/results/worker_sp_states/train_worker.yaml --packing-config config/collision_objects.yaml
labels: out/labels_ppsp
out: out/ppsp/train
seed: 0
width: 16
factor: 2
temperature: 0.25
learning_rate: 0.0005
batch_states: 8
steps: 1500
log_every: 50
checkpoint_minutes: 5.0
validation_cases: 4
candidates: 64
target: choice
rank_prior: true
init: default
