# A DAgger round for the student of hm-contact on hm-j's proposals (docs/results/worker_cj): the cj student placed
# (bbox order) while the teacher ranked every state it reached; fine-tuned from cj on cj's labels plus these.
# New labels (training cases only, one folder):
#   V="--teacher bbox+hm-contact --visit-placement pp --worker-checkpoint docs/results/worker_cj/worker.pt --out out/labels_dag --workers 2"
#   packing label --config config/validation_blobs_hm_j.yaml --set hard --cases 150 --seed 8600 $V
#   packing label --config config/contact_proposed_by_hm_j.yaml --set hard --cases 70 --seed 1000 $V
#   packing label --config config/contact_proposed_by_hm_j.yaml --set easy --cases 50 --seed 1000 $V
# out/labels_cjdag holds links to the key folders of out/labels_cj (docs/results/worker_cj/train_worker.yaml's
# commands, the blob folder labelled with 139 blobs) and of out/labels_dag.
# then: packing train worker --config docs/results/worker_dagger/train_worker.yaml --packing-config config/wide_pool_hm_j.yaml
labels: out/labels_cjdag
out: out/worker_dagger/train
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
init: docs/results/worker_cj/worker.pt
