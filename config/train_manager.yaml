# `packing train manager --config config/train_manager.yaml`: distilling a sequence teacher's labels
# (from `packing label --teacher bestfit+hm`) into the learned manager (narrow ResNet-18 + 3 FC layers).
# The values below are the built-in defaults (packing_planner.learning.manager_training.TrainManagerConfig).
labels: out/manager_labels  # label folder (OUT/<key>) or its parent
out: out/train_manager      # checkpoint.pt, log.csv, curve.png
seed: 0
width: 16                   # ResNet-18 base width (16-32-64-128)
factor: 4                   # working resolution = box resolution / factor (50 x 50)
temperature: 0.05           # softness of the teacher's distribution (its scores: minus a volume ratio)
fit_exponent: 1.0           # fit maps as the teacher's heuristics.bestfit_volume_exponent (1: added / volume)
learning_rate: 0.001        # Adam
batch_states: 16
steps: 3000
log_every: 100
checkpoint_minutes: 5.0
validation_cases: 6         # labelled training cases held out for loss and agreement
validation_episodes: 2      # sp+hm episodes on fixed training-stream validation cases (0: none)
validation_set: hard
validation_items: 50
episode_every: 600          # steps between validation episodes
init: ""                    # a manager to start from ("default": the shipped checkpoint); "": a fresh network
