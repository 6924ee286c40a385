# `packing train worker --config config/train_worker.yaml`: stage 1 of the learned worker
# (distilling a physics teacher's labels, from `packing label`, into the placement U-Net).
# The values below are the built-in defaults (packing_planner.learning.distillation.TrainWorkerConfig).
labels: out/labels          # label folder (OUT/<key>) or its parent
out: out/train_worker       # checkpoint.pt, log.csv, curve.png
seed: 0
width: 16                   # U-Net base width (16-32-64-128)
factor: 2                   # working resolution = box resolution / factor (100 x 100)
temperature: 0.002          # m^3: softness of the teacher's score distribution
learning_rate: 0.001        # Adam, the paper's first-stage rate
batch_states: 8
steps: 2000
log_every: 50
checkpoint_minutes: 5.0
validation_cases: 4         # training cases held out for validation
candidates: 8               # HM candidates the trained worker re-ranks when it plans
proposer: hm                # whose ranking gives them: hm or hm-j (as the labels' teacher's heuristics.contact_proposer)
target: choice              # choice (the teacher's pick) or stability (each candidate's settled-stable flag)
rank_prior: false           # choice only: add log(how often the teacher takes HM's k-th candidate) to logit k
init: ""                    # a worker to start from ("default": the shipped checkpoint); "": a fresh network
channels: [box, landing, legal, object_top, object_bottom]  # input planes; support_mean, ring_mean may follow (student_inputs)
