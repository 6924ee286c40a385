# The shipped worker fine-tuned with two more input planes, support_mean and ring_mean (student_inputs):
# the footprint- and ring-mean box heights its teacher's two terms are made of (docs/learned_worker.md,
# "Footprint planes"). The same labels as the shipped worker (bbox+hm-contact, collision-shape object
# heightmaps, training cases only):
#   packing label --config config/collision_objects.yaml --set hard --cases 70 --teacher bbox+hm-contact --out out/labels_shipped --workers 2
#   packing label --config config/collision_objects.yaml --set easy --cases 50 --teacher bbox+hm-contact --out out/labels_shipped --workers 2
# then: packing train worker --config docs/results/worker_contact_planes/train_worker.yaml --packing-config config/collision_objects.yaml
labels: out/labels_shipped
out: out/contact_planes/train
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
channels: [box, landing, legal, object_top, object_bottom, support_mean, ring_mean]
