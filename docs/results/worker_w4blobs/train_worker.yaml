# The shipped worker fine-tuned on a weight-4 teacher's labels of blobs 060-199 beside its own labels
# (docs/learned_worker.md, "A student of the weight-4 teacher on blobs"). Labels (collision-shape object
# heightmaps, teacher bbox+hm-contact, training cases only):
#   packing label --config docs/results/worker_contact_planes/teacher_weights/validation_blobs_w4.0.yaml --set hard --cases 150 --seed 8400 --teacher bbox+hm-contact --out out/labels_w4 --workers 2
#   packing label --config config/collision_objects.yaml --set hard --cases 70 --teacher bbox+hm-contact --out out/labels_shipped --workers 2
#   packing label --config config/collision_objects.yaml --set easy --cases 50 --teacher bbox+hm-contact --out out/labels_shipped --workers 2
# (one folder holding the three label folders), then:
#   packing train worker --config docs/results/worker_w4blobs/train_worker.yaml --packing-config config/wide_pool_collision.yaml
labels: out/labels_w4mix
out: out/worker_w4blobs/train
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
