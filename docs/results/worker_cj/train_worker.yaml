# The shipped worker fine-tuned toward hm-contact on hm-j's proposals (docs/learned_worker.md, "A teacher with
# more room on blobs"): it re-ranks hm-j's 64 best placements, as the teacher did. Labels (collision-shape object
# heightmaps, training cases only; one folder for all three):
#   packing label --config config/contact_proposed_by_hm_j.yaml --set hard --cases 70 --teacher bbox+hm-contact --out out/labels_cj --workers 2
#   packing label --config config/contact_proposed_by_hm_j.yaml --set easy --cases 50 --teacher bbox+hm-contact --out out/labels_cj --workers 2
#   packing label --config config/validation_blobs_hm_j.yaml --set hard --cases 150 --seed 8400 --teacher bbox+hm-contact --out out/labels_cj --workers 2
# then: packing train worker --config docs/results/worker_cj/train_worker.yaml --packing-config config/wide_pool_hm_j.yaml
labels: out/labels_cj
out: out/worker_cj/train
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
proposer: hm-j
target: choice
rank_prior: true
init: default
