# `packing train joint --config config/train_joint.yaml [--resume]`: the paper's joint stage, Q-learning of
# the manager and the worker together on dJ, from the stage-2 worker and the distilled (shipped) manager.
# The values below are the built-in defaults (packing_planner.learning.q_learning.TrainQConfig.joint()).
worker_init: out/train_worker_q/worker.pt  # the worker to start from (stage 2's weights)
manager_init: default       # the manager to start from; default: the shipped checkpoint
out: out/train_joint        # episodes/ (rollout shards), checkpoint.pt, worker.pt, manager.pt, log.csv, curve.png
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
episodes: 60                # rollout episodes (one case each)
updates_per_episode: 20     # worker gradient steps after each rollout
manager_every: 4            # episodes between manager update rounds (the paper: every 4 epochs)
manager_updates: 20         # manager gradient steps per round
replay_episodes: 200        # the buffers keep the last this many episodes
target_every: 100           # gradient steps between target-network copies
epsilon_start: 0.3          # exploration: a random candidate with this probability ...
epsilon_end: 0.05           # ... falling linearly to this
epsilon_episodes: 60        # ... over this many episodes
validate_every: 10          # episodes between greedy validation episodes (0: none)
validation_episodes: 2      # fixed validation cases (the manager's: training-stream seeds 900000..)
checkpoint_minutes: 5.0
