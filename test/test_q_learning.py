"""Q-learning (the worker's stage 2, the joint stage): rollout shards, double-DQN targets, tiny runs that resume."""
import numpy as np
import pytest
from conftest import box_models

torch = pytest.importorskip("torch")

from packing_planner.learning.learned_placement import load_worker  # noqa: E402
from packing_planner.learning.placement_net import PlacementUNet  # noqa: E402
from packing_planner.learning.distillation import candidate_scores  # noqa: E402
from packing_planner.learning.q_learning import CHECKPOINT_NAME, TrainQConfig, double_dqn_loss, train_q  # noqa: E402
from packing_planner.learning.replay import ReplayBuffer, Transition  # noqa: E402
from packing_planner.learning.worker_data import LabelledStates, WorkerSample  # noqa: E402
from packing_planner.settings import PackingConfig  # noqa: E402

CONFIG = PackingConfig()
TINY = dict(width=4, items=6, episodes=4, updates_per_episode=3, batch=4, replay_episodes=3, target_every=4,
            epsilon_start=0.5, epsilon_end=0.1, epsilon_episodes=3, validate_every=2, validation_episodes=1,
            checkpoint_minutes=0.0)


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    return box_models(tmp_path_factory.mktemp("objects"), CONFIG,
                      ((0.12, 0.08, 0.05), (0.06, 0.06, 0.09), (0.16, 0.07, 0.04)))


@pytest.fixture(scope="module")
def straight(models, tmp_path_factory):
    out = tmp_path_factory.mktemp("straight")
    train_q(TrainQConfig(out=str(out), **TINY), CONFIG, models, progress=False)
    return out


def test_rollout_shards_hold_every_decision_with_rewards_that_add_up_to_the_episodes_j(straight):
    saved = torch.load(straight / CHECKPOINT_NAME, weights_only=False)
    log = saved["log"]
    assert [row["episode"] for row in log] == [1, 2, 3, 4] and saved["episode"] == 4
    for row, path in zip(log, sorted((straight / "episodes").glob("worker*.npz"))):
        with np.load(path) as shard:
            assert shard["taken"].size == 6  # six boxes, one decision each
            tried = np.isfinite(shard["score"]).sum(axis=1)
            assert np.all(tried >= 1) and np.all(shard["taken"] < tried)
            assert shard["reward"][:, 3].sum() == pytest.approx(row["episode_objective"], abs=1e-6)
    assert log[1]["validation_objects"] is not None and log[0]["validation_objects"] is None
    assert log[0]["hm_validation_objects"] == 6 and saved["learners"]["manager"] is None
    assert (straight / "log.csv").exists() and (straight / "curve.png").exists()


def test_the_replay_buffer_links_each_step_to_the_next_decision_and_forgets_old_episodes(straight, models):
    states = LabelledStates([], CONFIG, models, factor=2, temperature=1.0)
    buffer = ReplayBuffer(states, capacity=2)
    for episode in range(3):
        buffer.add(episode, straight / "episodes" / f"worker{episode:05d}.npz")
    assert buffer.steps() == list(range(6, 18)) and len(buffer) == 12
    middle, last = buffer.transition(8), buffer.transition(11, 3)
    assert middle.next_sample is not None and last.next_sample is None
    assert np.array_equal(middle.next_sample.planes, states.sample(9).planes)
    assert middle.sample.planes.shape[1:] == (5, 100, 100)
    assert np.array_equal(last.sample.planes, states.sample(11, 3).planes)


def test_the_double_dqn_target_takes_the_online_argmax_valued_by_the_target_network():
    online, frozen = PlacementUNet(5, width=4), PlacementUNet(5, width=4)
    torch.manual_seed(1)
    for p in frozen.parameters():
        p.data.normal_()
    planes = np.random.default_rng(0).random((2, 5, 16, 16)).astype(np.float32)
    sample = WorkerSample(planes, np.array([0, 1, 1]), np.array([[1, 2], [8, 3], [4, 7]]), np.ones(3) / 3, 0,
                          np.zeros(3, np.float32))
    batch = [Transition(sample, 1, 0.02, sample), Transition(sample, 0, -0.01, None)]
    with torch.no_grad():
        maps_online, maps_frozen = online(torch.from_numpy(planes)), frozen(torch.from_numpy(planes))
    q_online = [float(maps_online[p, r, c]) for p, (r, c) in zip(sample.plane, sample.cell)]
    q_frozen = [float(maps_frozen[p, r, c]) for p, (r, c) in zip(sample.plane, sample.cell)]
    targets = torch.tensor([2.0 + 0.5 * q_frozen[int(np.argmax(q_online))], -1.0])
    expected = torch.nn.functional.smooth_l1_loss(torch.tensor([q_online[1], q_online[0]]), targets)
    loss = double_dqn_loss(candidate_scores, online, frozen, batch, 0.5, 100.0)
    assert float(loss.detach()) == pytest.approx(float(expected), rel=1e-5)


def test_q_updates_on_a_fixed_batch_lower_the_loss(straight, models):
    buffer = ReplayBuffer(LabelledStates([], CONFIG, models, factor=2, temperature=1.0), capacity=1)
    buffer.add(0, straight / "episodes" / "worker00000.npz")
    batch = [buffer.transition(t) for t in range(1, 6)]  # the first step (J from 0 to ~0.5) is an outlier
    torch.manual_seed(0)
    net, frozen = PlacementUNet(5, width=4), PlacementUNet(5, width=4)
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-2)
    losses = []
    for _ in range(40):
        loss = double_dqn_loss(candidate_scores, net, frozen, batch, 0.5, 100.0)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.5 * losses[0]


def test_a_stopped_run_resumes_bit_for_bit(straight, models, tmp_path):
    train_q(TrainQConfig(out=str(tmp_path), **{**TINY, "episodes": 2}), CONFIG, models, progress=False)
    train_q(TrainQConfig(out=str(tmp_path), **TINY), CONFIG, models, resume=True, progress=False)
    first = torch.load(straight / CHECKPOINT_NAME, weights_only=False)
    second = torch.load(tmp_path / CHECKPOINT_NAME, weights_only=False)
    for key in ("model", "target_model"):
        one, two = first["learners"]["worker"][key], second["learners"]["worker"][key]
        assert all(torch.equal(one[name], two[name]) for name in one)
    assert [r["train_loss"] for r in first["log"]] == [r["train_loss"] for r in second["log"]]


def test_the_shipped_weights_load_as_a_worker_that_takes_the_highest_q(straight):
    worker = load_worker(straight / "worker.pt")
    assert worker.target == "q" and worker.candidates == 8 and worker.factor == 2


def test_the_shipped_q_learning_yaml_equals_the_defaults():
    from packing_sim.config import load_config

    assert load_config("config/train_worker_q.yaml", TrainQConfig) == TrainQConfig()
    assert load_config("config/train_joint.yaml", TrainQConfig) == TrainQConfig.joint()


def test_a_tiny_joint_run_updates_the_manager_every_few_episodes_and_ships_both_networks(models, tmp_path):
    from packing_planner.learning.learned_sequence import load_manager

    settings = {**TINY, "episodes": 3, "manager_every": 2, "manager_updates": 2, "validate_every": 0}
    train_q(TrainQConfig(out=str(tmp_path), manager_init="default", **settings), CONFIG, models, progress=False)
    saved = torch.load(tmp_path / CHECKPOINT_NAME, weights_only=False)
    assert saved["learners"]["manager"]["steps"] == 2  # one round, after the second episode
    assert [row["manager_loss"] is not None for row in saved["log"]] == [False, True, False]
    with np.load(tmp_path / "episodes" / "manager00000.npz") as shard:
        assert shard["chosen"].size == 6 and np.all(np.isfinite(shard["score"][0][:3]))
    assert load_manager(tmp_path / "manager.pt").factor == 4
    assert load_worker(tmp_path / "worker.pt").target == "q"


def test_the_cli_refuses_a_joint_run_without_a_manager_and_a_worker_run_with_one(tmp_path, capsys):
    from packing_planner.cli import main

    worker_only, joint = tmp_path / "worker.yaml", tmp_path / "joint.yaml"
    worker_only.write_text("manager_init: ''\n")
    joint.write_text("manager_init: default\n")
    assert main(["train", "joint", "--config", str(worker_only)]) == 2
    assert "needs manager_init" in capsys.readouterr().err
    assert main(["train", "worker-q", "--config", str(joint)]) == 2
