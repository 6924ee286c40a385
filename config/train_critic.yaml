# `packing train critic --config config/train_critic.yaml`: the stability critic of `sp-critic`, trained on
# physics outcomes (from `packing label --stability-of sp+pp`). The values below are the built-in defaults
# (packing_planner.learning.stability_training.TrainCriticConfig).
labels: out/stability_labels  # label folder(s), comma-separated, or their parent
out: out/train_critic         # checkpoint.pt, critic.pt, log.csv, curve.png
seed: 0
width: 16                     # base width of the five convolutions (16-32-64-64-64)
factor: 2                     # the labels' working factor (100 x 100 at box resolution 200)
view: 64                      # blocks a side of the window centred on the footprint (0: the whole box)
learning_rate: 0.001          # Adam
batch: 64
steps: 3000
unstable_weight: 3.0          # loss weight of an unstable placement (the rarer class)
threshold: 0.5                # a placement whose stable chance is below this is judged unstable
log_every: 100
checkpoint_minutes: 3.0
validation_cases: 8           # labelled case seeds held out for the loss, recall and precision
