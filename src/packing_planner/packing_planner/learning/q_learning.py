"""The paper's Q-learning on dJ: the worker alone (stage 2) or the manager and the worker together (joint).

Q-networks: the placement U-Net, whose Q(s, a) is its score at candidate a's
cell over HM's top `candidates` placements (the action set `pp` plans with),
and the manager network, whose Q(s, k) is its score of top-K slot k. Each
round packs one training case (the training seed stream from ROLLOUT_SEED,
never the benchmark's test cases) in PyBullet with epsilon-greedy policies
(epsilon falls linearly over `epsilon_episodes`): the bounding-box order and
the exploring worker for `packing train worker-q`, the exploring manager and
worker for `packing train joint`. A step's reward is dJ = J(s_t+1) - J(s_t)
(alpha, beta, gamma from config.objective, S from the simulator), times
`reward_scale`. The episode's states are written as label shards
(learning.labelling's recorders) and join replay buffers of the last
`replay_episodes` episodes. Then double DQN (target r + discount *
Q_target(s', argmax_a' Q(s', a')), 0 after the last step; Huber loss; Adam;
the target network copies the online one every `target_every` updates):
the worker `updates_per_episode` steps every episode, the manager
`manager_updates` steps every `manager_every` episodes (the paper updates the
worker each epoch, the manager every 4). Worker states are drawn under a
random symmetry of the box. Every `validate_every` episodes the greedy
policies pack fixed validation cases (those of the manager's distillation),
logged beside HM placement with the run's initial sequence (`bbox-hm`, or
`sp-hm` with the initial manager) on the same cases.

Resumable bit for bit at episode boundaries: the checkpoint holds the
networks, their targets and optimizers, both random generators, the counts and
the log; the buffers are rebuilt from the shards. worker.pt and manager.pt
(float16 weights) load as `pp` / `sp` checkpoints.
"""
from __future__ import annotations

import copy
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import torch
from tqdm import tqdm

from packing_msgs_py.plan import PackingPlan
from packing_sim.object_model import ObjectModel
from packing_sim.simulator import PackingSimulator

from packing_planner.evaluation.cases import prepare_case
from packing_planner.evaluation.episode import PolicyPlacer, case_heightmaps, run_episode
from packing_planner.learning.distillation import candidate_scores
from packing_planner.learning.labelling import SequenceRecorder, WorkerRecorder, write_shard
from packing_planner.learning.learned_placement import LearnedPlacement, LoadedWorker, load_initial_worker
from packing_planner.learning.learned_sequence import LearnedSequence, LoadedManager, load_initial_manager
from packing_planner.learning.manager_data import LabelledSequenceStates
from packing_planner.learning.manager_inputs import CHANNELS as MANAGER_CHANNELS
from packing_planner.learning.manager_training import VALIDATION_SEED, batch_tensors
from packing_planner.learning.placement_net import PlacementUNet, bf16_supported
from packing_planner.learning.replay import ReplayBuffer, Transition
from packing_planner.learning.student_inputs import CHANNELS as WORKER_CHANNELS
from packing_planner.learning.training_io import gradient_step, half_precision, save_checkpoint, write_report
from packing_planner.learning.worker_data import SYMMETRIES, LabelledStates
from packing_planner.policies.placement import HeightmapMinimization
from packing_planner.policies.sequence import BoundingBoxSequence
from packing_planner.settings import PackingConfig

CHECKPOINT_NAME = "checkpoint.pt"
ROLLOUT_SEED = 500_000  # rollout cases: training-stream seeds from here on
LOG_FIELDS = ("episode", "step", "epsilon", "train_loss", "manager_loss", "episode_objects", "episode_objective",
              "validation_objects", "validation_objective", "hm_validation_objects",
              "hm_validation_objective", "seconds")
ScoreFunction = Callable[[torch.nn.Module, Sequence[Any]], Sequence[torch.Tensor]]


@dataclass(frozen=True)
class TrainQConfig:
    """config/train_worker_q.yaml and config/train_joint.yaml: what `packing train worker-q|joint` read."""

    worker_init: str = ""  # stage-1 checkpoint or worker.pt to start from ("default": the shipped one; "": a fresh U-Net)
    manager_init: str = ""  # joint: the manager to start from ("default": the shipped one); "": bbox order
    out: str = "out/train_worker_q"  # episodes/, checkpoint.pt, worker.pt (manager.pt), log.csv, curve.png
    seed: int = 0
    set: str = "hard"  # objects of the rollout and validation cases (training seed stream)
    items: int = 50
    width: int = 16  # fresh U-Net base width (with worker_init: the checkpoint's)
    factor: int = 2  # fresh U-Net working resolution = box resolution / factor
    candidates: int = 8  # HM's top candidates: the worker's action set
    discount: float = 0.5
    reward_scale: float = 100.0  # Q in units of 0.01 J
    learning_rate: float = 1e-4  # Adam, the paper's second-stage rate (both networks)
    batch: int = 16  # transitions per gradient step
    episodes: int = 100
    updates_per_episode: int = 20  # worker gradient steps after each rollout
    manager_every: int = 4  # episodes between manager update rounds
    manager_updates: int = 20  # manager gradient steps per round
    replay_episodes: int = 200  # the buffers keep the last this many episodes
    target_every: int = 100  # gradient steps between target-network copies
    epsilon_start: float = 0.3
    epsilon_end: float = 0.05
    epsilon_episodes: int = 60
    validate_every: int = 10  # episodes between greedy validation episodes (0: never)
    validation_episodes: int = 2
    checkpoint_minutes: float = 5.0

    @classmethod
    def joint(cls) -> TrainQConfig:
        """The joint stage's defaults (config/train_joint.yaml): from the stage-2 worker and the shipped manager."""
        return cls(worker_init="out/train_worker_q/worker.pt", manager_init="default", out="out/train_joint",
                   episodes=60)

    def epsilon(self, episode: int) -> float:
        share = min(1.0, episode / max(1, self.epsilon_episodes))
        return self.epsilon_start + share * (self.epsilon_end - self.epsilon_start)


@dataclass
class QLearner:
    """One Q-network, its target copy and Adam, updated by double DQN."""

    net: torch.nn.Module
    score: ScoreFunction  # (net, samples) -> per sample, the Q of each of its actions
    learning_rate: float
    target: torch.nn.Module = field(init=False)
    optimizer: torch.optim.Optimizer = field(init=False)
    steps: int = 0

    def __post_init__(self) -> None:
        self.target = copy.deepcopy(self.net)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=self.learning_rate)

    def update(self, batch: Sequence[Transition], train: TrainQConfig, bf16: bool) -> float:
        self.net.train()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            loss = double_dqn_loss(self.score, self.net, self.target, batch, train.discount, train.reward_scale)
        value = gradient_step(self.optimizer, loss)
        self.steps += 1
        if self.steps % train.target_every == 0:
            self.target.load_state_dict(self.net.state_dict())
        self.net.eval()
        return value

    def state(self) -> dict[str, Any]:
        return {"model": self.net.state_dict(), "target_model": self.target.state_dict(),
                "optimizer": self.optimizer.state_dict(), "steps": self.steps}

    def load(self, saved: dict[str, Any]) -> None:
        self.net.load_state_dict(saved["model"])
        self.target.load_state_dict(saved["target_model"])
        self.optimizer.load_state_dict(saved["optimizer"])
        self.steps = int(saved["steps"])


def double_dqn_loss(score: ScoreFunction, net: torch.nn.Module, target: torch.nn.Module,
                    batch: Sequence[Transition], discount: float, reward_scale: float) -> torch.Tensor:
    """Huber loss of Q(s, a) against r + discount * Q_target(s', argmax_a' Q(s', a')) (no gradient there)."""
    q = torch.stack([s[t.taken] for s, t in zip(score(net, [t.sample for t in batch]), batch)])
    bootstrap = torch.zeros(len(batch))
    following = [i for i, t in enumerate(batch) if t.next_sample is not None]
    if following:
        with torch.no_grad():
            samples = [batch[i].next_sample for i in following]
            for i, online, frozen in zip(following, score(net, samples), score(target, samples)):
                bootstrap[i] = frozen[int(torch.argmax(online))].float()
    rewards = torch.tensor([t.reward * reward_scale for t in batch])
    return torch.nn.functional.smooth_l1_loss(q.float(), rewards + discount * bootstrap)


def slot_scores(net: torch.nn.Module, samples: Sequence[Any]) -> list[torch.Tensor]:
    """Per manager sample, the network's score of each slot (-inf for empty ones)."""
    planes, rank, valid, _ = batch_tensors(samples)
    return list(net(planes, rank, valid))


class ExploringPlacement(LearnedPlacement):
    """`pp` with an epsilon-greedy choice among the scored candidates (rollouts only)."""

    def __init__(self, config: PackingConfig, worker: LoadedWorker, epsilon: float, rng: np.random.Generator
                 ) -> None:
        super().__init__(config.box, config.heuristics, worker, config.objective)
        self.epsilon, self.rng = epsilon, rng

    def pick(self, scores: np.ndarray) -> int:
        best = super().pick(scores)
        return int(self.rng.integers(len(scores))) if self.rng.random() < self.epsilon else best


class ExploringSequence(LearnedSequence):
    """`sp` with an epsilon-greedy first choice among the top-K slots; keeps `.scores` for the recorder."""

    def __init__(self, config: PackingConfig, manager: LoadedManager, epsilon: float, rng: np.random.Generator
                 ) -> None:
        super().__init__(config, manager)
        self.epsilon, self.rng, self.scores = epsilon, rng, {}

    def rank(self, state):
        ranked = super().rank(state)
        if self.rng.random() < self.epsilon and state.candidates:
            pick = state.candidates[int(self.rng.integers(len(state.candidates)))].instance
            ranked = [pick] + [obj for obj in ranked if obj.instance_id != pick.instance_id]
        return ranked

    def score(self, box_heightmap, slots):
        scores = super().score(box_heightmap, slots)
        self.scores = {instance.instance_id: float(s) for (instance, _), s in zip(slots, scores)}
        return scores


@dataclass
class _Learners:
    """The worker's learner and, for the joint stage, the manager's, with how their policies are built."""

    worker: QLearner
    factor: int  # the worker's working resolution = box resolution / factor
    candidates: int
    manager: QLearner | None = None
    manager_settings: LoadedManager | None = None  # the manager checkpoint it started from: factor, resolution, fit maps
    channels: tuple[str, ...] = WORKER_CHANNELS  # the worker's input planes
    proposer: str = "hm"  # whose ranking gives the worker its candidates (LoadedWorker.proposer)

    def policies(self, config: PackingConfig, epsilon: float, rng: np.random.Generator, bf16: bool) -> tuple:
        """(sequence, placement) of a rollout (epsilon > 0) or a validation episode (epsilon 0)."""
        worker = LoadedWorker(self.worker.net, self.factor, self.candidates, bf16, Path("(training)"), "q",
                              object_geometry=config.heightmaps.object_geometry, resolution=config.box.resolution,
                              channels=self.channels, proposer=self.proposer)
        placement = ExploringPlacement(config, worker, epsilon, rng)
        if self.manager is None:
            return BoundingBoxSequence(), placement
        manager = replace(self.manager_settings, net=self.manager.net, bf16=bf16, path=Path("(training)"))
        return ExploringSequence(config, manager, epsilon, rng), placement

    def state(self) -> dict[str, Any]:
        return {"worker": self.worker.state(), "manager": self.manager.state() if self.manager else None}

    def load(self, saved: dict[str, Any]) -> None:
        self.worker.load(saved["worker"])
        if self.manager is not None:
            self.manager.load(saved["manager"])


def _initial_learners(train: TrainQConfig, bf16: bool, config: PackingConfig) -> _Learners:
    """The stage-1 (or a fresh) worker and, when asked for, the distilled manager."""
    if train.worker_init:
        stage1 = load_initial_worker(train.worker_init, config.heightmaps.object_geometry)
        net, factor, channels, proposer = stage1.net, stage1.factor, stage1.channels, stage1.proposer
    else:
        net, factor = PlacementUNet(len(WORKER_CHANNELS), train.width), train.factor
        channels, proposer = WORKER_CHANNELS, "hm"
    learners = _Learners(QLearner(_fast(net, bf16), candidate_scores, train.learning_rate), factor, train.candidates,
                         channels=channels, proposer=proposer)
    if train.manager_init:
        loaded = load_initial_manager(train.manager_init)
        learners.manager = QLearner(_fast(loaded.net, bf16), slot_scores, train.learning_rate)
        learners.manager_settings = loaded
    return learners


def _fast(net: torch.nn.Module, bf16: bool) -> torch.nn.Module:
    return (net.to(memory_format=torch.channels_last) if bf16 else net).eval()


def _episode(config: PackingConfig, case: list, policies: tuple, simulator: PackingSimulator, seed: int,
             recorders: Sequence[Callable[..., None]] = ()) -> PackingPlan:
    sequence, placement = policies
    heightmaps, _ = case_heightmaps(case, config)
    plan = PackingPlan(method=f"{sequence.name}+{placement.name}", set_name="q-learning", seed=seed,
                       items=len(case))
    simulator.reset()

    def observe(*step: Any) -> None:
        for recorder in recorders:
            recorder(*step)

    run_episode(case, sequence, PolicyPlacer(placement, heightmaps, config.box.pixel_size), simulator, config,
                plan, observer=observe)
    return plan


def _validation(config: PackingConfig, cases: list[list], policies: Callable[[], tuple],
                simulator: PackingSimulator) -> tuple[float, float]:
    """Mean (objects packed, J) of greedy episodes on the validation cases."""
    plans = [_episode(config, case, policies(), simulator, VALIDATION_SEED + i) for i, case in enumerate(cases)]
    return float(np.mean([p.metrics.packed for p in plans])), float(np.mean([p.metrics.objective for p in plans]))


def _updates(learner: QLearner, buffer: ReplayBuffer, count: int, train: TrainQConfig, rng: np.random.Generator,
             bf16: bool, symmetric: bool) -> float | None:
    """`count` gradient steps on batches drawn from the buffer; their mean loss (None when none ran)."""
    steps = buffer.steps()
    losses = []
    for _ in range(count if steps else 0):
        picks = rng.choice(len(steps), size=min(train.batch, len(steps)), replace=False)
        symmetries = rng.integers(SYMMETRIES, size=len(picks))
        batch = [buffer.transition(steps[int(i)], *((int(k),) if symmetric else ()))
                 for i, k in zip(picks, symmetries)]
        losses.append(learner.update(batch, train, bf16))
    return float(np.mean(losses)) if losses else None


def train_q(train: TrainQConfig, config: PackingConfig, models: Sequence[ObjectModel], resume: bool = False,
            progress: bool = True) -> dict[str, Any]:
    """Run (or resume) worker-only or joint Q-learning; returns the last log row."""
    out = Path(train.out)
    (out / "episodes").mkdir(parents=True, exist_ok=True)
    chosen_models = [m for m in models if m.difficulty == train.set] or list(models)
    torch.manual_seed(train.seed)
    bf16 = bf16_supported()
    learners = _initial_learners(train, bf16, config)
    rng = np.random.default_rng(train.seed)
    episode, rows = 0, []
    checkpoint = out / CHECKPOINT_NAME
    if resume and checkpoint.exists():
        saved = torch.load(checkpoint, weights_only=False)
        learners.load(saved["learners"])
        rng.bit_generator.state = saved["numpy_rng"]
        torch.set_rng_state(saved["torch_rng"])
        episode, rows = int(saved["episode"]), saved["log"]
    worker_buffer = ReplayBuffer(LabelledStates([], config, models, learners.factor, 1.0, learners.channels),
                                 train.replay_episodes)
    settings = learners.manager_settings
    manager_buffer = (ReplayBuffer(LabelledSequenceStates([], config, models, settings.factor, 1.0,
                                                          settings.fit_exponent),
                                   train.replay_episodes) if learners.manager else None)
    for e in range(max(0, episode - train.replay_episodes), episode):
        worker_buffer.add(e, out / "episodes" / f"worker{e:05d}.npz")
        if manager_buffer is not None:
            manager_buffer.add(e, out / "episodes" / f"manager{e:05d}.npz")
    validation = [prepare_case(config, chosen_models, train.items, VALIDATION_SEED + i, split="train",
                               progress=False) for i in range(train.validation_episodes)]
    simulator = PackingSimulator(config.box, config.sim)
    greedy = lambda: learners.policies(config, 0.0, np.random.default_rng(0), bf16)  # noqa: E731
    reference: tuple[float | None, float | None] = (None, None)  # HM placement, the run's initial sequence
    if rows:
        reference = rows[0]["hm_validation_objects"], rows[0]["hm_validation_objective"]
    elif train.validate_every > 0 and validation:
        hm = HeightmapMinimization(config.box, config.heuristics)
        reference = _validation(config, validation, lambda: (greedy()[0], hm), simulator)
    last_save = time.monotonic()
    clock = time.monotonic() - (rows[-1]["seconds"] if rows else 0.0)
    try:
        with tqdm(total=train.episodes, initial=episode, desc="Q-learning", unit="episode",
                  disable=not progress) as bar:
            while episode < train.episodes:
                seed = ROLLOUT_SEED + episode
                case = prepare_case(config, chosen_models, train.items, seed, split="train", progress=False)
                epsilon = train.epsilon(episode)
                sequence, placement = learners.policies(config, epsilon, rng, bf16)
                worker_rows = WorkerRecorder()
                recorders = [worker_rows] + ([SequenceRecorder(sequence)] if learners.manager else [])
                plan = _episode(config, case, (sequence, placement), simulator, seed, recorders)
                write_shard(out / "episodes" / f"worker{episode:05d}.npz", worker_rows.rows, seed)
                worker_buffer.add(episode, out / "episodes" / f"worker{episode:05d}.npz")
                manager_loss = None
                if manager_buffer is not None:
                    write_shard(out / "episodes" / f"manager{episode:05d}.npz", recorders[1].rows, seed)
                    manager_buffer.add(episode, out / "episodes" / f"manager{episode:05d}.npz")
                worker_loss = _updates(learners.worker, worker_buffer, train.updates_per_episode, train, rng, bf16,
                                       symmetric=True)
                episode += 1
                if manager_buffer is not None and episode % train.manager_every == 0:
                    manager_loss = _updates(learners.manager, manager_buffer, train.manager_updates, train, rng,
                                            bf16, symmetric=False)
                validate = train.validate_every > 0 and validation and (
                    episode % train.validate_every == 0 or episode == train.episodes)
                objects, objective = _validation(config, validation, greedy, simulator) if validate else (None, None)
                rows.append({"episode": episode, "step": learners.worker.steps, "epsilon": epsilon,
                             "train_loss": worker_loss, "manager_loss": manager_loss,
                             "episode_objects": plan.metrics.packed, "episode_objective": plan.metrics.objective,
                             "validation_objects": objects, "validation_objective": objective,
                             "hm_validation_objects": reference[0], "hm_validation_objective": reference[1],
                             "seconds": time.monotonic() - clock})
                bar.update()
                bar.set_postfix(objects=plan.metrics.packed, J=f"{plan.metrics.objective:.3f}")
                if time.monotonic() - last_save > 60 * train.checkpoint_minutes or episode == train.episodes:
                    _save(out, train, learners, rng, episode, rows, config)
                    last_save = time.monotonic()
    finally:
        simulator.close()
    return rows[-1] if rows else {}


def _save(out: Path, train: TrainQConfig, learners: _Learners, rng: np.random.Generator, episode: int,
          rows: list[dict[str, Any]], config: PackingConfig) -> None:
    """The resumable checkpoint, the float16 weights that load as `pp` (and `sp`) checkpoints, log and curve."""
    save_checkpoint(out / CHECKPOINT_NAME, {"learners": learners.state(), "numpy_rng": rng.bit_generator.state,
                                            "torch_rng": torch.get_rng_state(), "episode": episode, "log": rows,
                                            "train_config": asdict(train)})
    worker_config = {"width": learners.worker.net.head.in_channels, "factor": learners.factor,
                     "candidates": learners.candidates, "proposer": learners.proposer, "target": "q",
                     "q_learning": asdict(train)}
    save_checkpoint(out / "worker.pt", {"model": half_precision(learners.worker.net.state_dict()),
                                        "train_config": worker_config, "channels": learners.channels,
                                        "object_geometry": config.heightmaps.object_geometry,
                                        "box_resolution": config.box.resolution, "episode": episode, "log": rows})
    if learners.manager is not None:
        settings = learners.manager_settings
        manager_config = {"width": learners.manager.net.stem[0].out_channels, "factor": settings.factor,
                          "fit_exponent": settings.fit_exponent, "q_learning": asdict(train)}
        save_checkpoint(out / "manager.pt", {"model": half_precision(learners.manager.net.state_dict()),
                                             "train_config": manager_config, "channels": MANAGER_CHANNELS,
                                             "role": "manager", "box_resolution": config.box.resolution,
                                             "episode": episode, "log": rows})
    write_report(out, rows, LOG_FIELDS, "Huber loss (0.01 J)", [
        ("validation_objects", "validation objects packed (greedy)", "hm_validation_objects"),
        ("validation_objective", "validation J (greedy)", "hm_validation_objective"),
    ])
