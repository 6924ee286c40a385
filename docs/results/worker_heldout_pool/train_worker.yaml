# `packing train worker --config config/train_worker.yaml`: stage 1 of the learned worker
# (distilling a physics teacher's labels, from `packing label`, into the placement U-Net).
# The values below are the built-in defaults (packing_planner.learning.distillation.TrainWorkerConfig).
labels: out/labels_heldout_pool         # bbox+hm-contact labels on config/held_out_pool_training.yaml (70 hard + 50 easy training cases)
out: out/train_worker_heldout_pool
seed: 0
width: 16                   # U-Net base width (16-32-64-128)
factor: 2                   # working resolution = box resolution / factor (100 x 100)
temperature: 0.25            # HM's units (m summed over coarse pixels): the median gap between the teacher's best two is 0.7
learning_rate: 0.001        # Adam, the paper's first-stage rate
batch_states: 8
steps: 3000                 # as the shipped worker; run in four parts (536, 824, 1,450 on the fp32 machine; 3,000 on the bf16 one, README)
log_every: 50
checkpoint_minutes: 5.0
validation_cases: 4         # training cases held out for validation
candidates: 64              # as the teacher: HM's first heuristics.contact_candidates
target: choice              # choice (the teacher's pick) or stability (each candidate's settled-stable flag)
rank_prior: true
