# `packing train worker-q --config config/train_worker_q.yaml [--resume]`: stage 2 of the learned worker
# (the paper's Q-learning on dJ over HM's top candidates, in the bounding-box order, from the stage-1 weights).
# The values below are the built-in defaults (packing_planner.learning.q_learning.TrainQConfig).
worker_init: ""             # stage-1 checkpoint (packing train worker) or worker.pt to start from ("default": the shipped one); "": fresh
manager_init: ""            # "": the bounding-box order (the worker alone)
out: out/train_worker_q     # episodes/ (rollout shards), checkpoint.pt, worker.pt, log.csv, curve.png
seed: 0
set: hard                   # objects of the rollout and validation cases (training seed stream)
items: 50
width: 16                   # fresh U-Net base width (with worker_init: the checkpoint's)
factor: 2                   # fresh U-Net working resolution = box resolution / factor
candidates: 8               # HM's top candidates: the action set
discount: 0.5               # of the next decision's Q in the target
reward_scale: 100.0         # Q in units of 0.01 J
learning_rate: 0.0001       # Adam, the paper's second-stage rate (both networks)
batch: 16                   # transitions per gradient step
episodes: 100               # rollout episodes (one case each)
updates_per_episode: 20     # worker gradient steps after each rollout
manager_every: 4            # joint only: episodes between manager update rounds (the paper: every 4 epochs)
manager_updates: 20         # joint only: manager gradient steps per round
replay_episodes: 200        # the buffers keep the last this many episodes
target_every: 100           # gradient steps between target-network copies
epsilon_start: 0.3          # exploration: a random candidate with this probability ...
epsilon_end: 0.05           # ... falling linearly to this
epsilon_episodes: 60        # ... over this many episodes
validate_every: 10          # episodes between greedy validation episodes (0: none)
validation_episodes: 2      # fixed validation cases (the manager's: training-stream seeds 900000..)
checkpoint_minutes: 5.0
