"""The stability critic: its input planes, its physics labels, its training and the order it checks (sp-critic)."""
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from conftest import box_models
from packing_planner.geometry.landing import placement_pose
from packing_planner.geometry.object_heightmaps import instance_heightmaps
from packing_planner.learning.stability_inputs import (CHANNELS, CLEARANCE_SCALE, placement_planes, pose_placement,
                                                       symmetric)
from packing_planner.policies.methods import CheckpointError, node_sequences
from packing_planner.policies.sequence_teachers import checked_ranking
from packing_planner.settings import PackingConfig

CONFIG = PackingConfig()


@pytest.fixture(scope="module")
def boxes(tmp_path_factory):
    return box_models(tmp_path_factory.mktemp("critic-objects"), CONFIG)


def _cuboid_maps(boxes):
    from packing_sim.object_model import ObjectInstance

    instance = ObjectInstance(0, boxes[0], 1.0)
    return instance, instance_heightmaps(instance, CONFIG)[0]


def test_a_cuboid_on_the_floor_touches_everywhere_and_one_on_a_step_only_over_it(boxes):
    _, maps = _cuboid_maps(boxes)
    box = np.zeros(CONFIG.box.shape, dtype=np.float32)
    planes = placement_planes(box, maps, 40, 60, 0.0, CONFIG.box, 2)
    assert planes.shape == (len(CHANNELS), 100, 100) and planes.dtype == np.float32
    clearance, footprint = planes[1], planes[2] > 0
    assert footprint.sum() > 0 and np.all(clearance[footprint] == 0) and np.all(clearance[~footprint] == 1)
    assert np.allclose(planes[3][footprint], maps.height / CONFIG.box.height, atol=1e-3)
    assert planes[4].sum() > 0 and np.count_nonzero(planes[4]) == 1  # one block under the centre of mass
    step = box.copy()
    step[40:40 + maps.top.shape[0] // 2, :] = 0.03  # half the footprint on a 3 cm step, the object resting on it
    lifted = placement_planes(step, maps, 40, 60, 0.03, CONFIG.box, 2)
    gaps = lifted[1][lifted[2] > 0]
    assert 0 < np.mean(gaps == 0) < 1 and np.max(gaps) == 1.0  # 3 cm > CLEARANCE_SCALE: no support there
    assert CLEARANCE_SCALE < 0.03


def test_a_footprint_across_the_walls_is_refused(boxes):
    _, maps = _cuboid_maps(boxes)
    with pytest.raises(ValueError, match="crosses the walls"):
        placement_planes(np.zeros(CONFIG.box.shape, np.float32), maps, 180, 0, 0.0, CONFIG.box, 2)


def test_a_pose_gives_back_the_placement_it_was_made_from(boxes):
    _, maps = _cuboid_maps(boxes)
    position, _ = placement_pose(maps, 90, 70, 0.042, CONFIG.box.pixel_size)
    corner_row, corner_col, z = pose_placement(maps, position, CONFIG.box.pixel_size)
    assert (corner_row, corner_col) == (90 - maps.top.shape[0] // 2, 70 - maps.top.shape[1] // 2)
    assert z == pytest.approx(0.042)


def test_the_centred_view_follows_the_footprint_and_shows_walls_beyond_the_box(boxes):
    from packing_planner.learning.stability_inputs import OUTSIDE, centred_view

    _, maps = _cuboid_maps(boxes)
    box = np.zeros(CONFIG.box.shape, dtype=np.float32)
    whole_middle = placement_planes(box, maps, 80, 80, 0.0, CONFIG.box, 2)  # footprint corner pixels
    whole_corner = placement_planes(box, maps, 0, 0, 0.0, CONFIG.box, 2)
    middle, corner = centred_view(whole_middle, 32), centred_view(whole_corner, 32)
    assert middle.shape == corner.shape == (len(CHANNELS), 32, 32)
    for whole, view in ((whole_middle, middle), (whole_corner, corner)):
        assert np.sum(view[2]) == np.sum(whole[2]) > 0  # the whole footprint in view, wherever it is
    assert np.all(middle[0] == 0)  # all inside the empty box
    assert np.all(corner[:, 0, 0] == OUTSIDE)  # the corner placement sees the walls
    with pytest.raises(ValueError, match="no footprint"):
        centred_view(np.zeros((len(CHANNELS), 10, 10), np.float32), 4)


def test_the_eight_symmetries_are_distinct_and_the_first_is_the_identity():
    planes = np.random.default_rng(0).random((2, 6, 6)).astype(np.float32)
    turned = [symmetric(planes, k) for k in range(8)]
    assert np.array_equal(turned[0], planes)
    assert len({t.tobytes() for t in turned}) == 8
    with pytest.raises(ValueError, match="symmetry"):
        symmetric(planes, 8)


def test_a_checked_ranking_puts_the_stable_first_and_the_unstable_last():
    a, b, c, d = (SimpleNamespace(instance_id=i) for i in range(4))
    assert checked_ranking([a, b, c, d], c, [0, 1]) == [c, d, a, b]
    assert checked_ranking([a, b, c, d], None, [0, 1]) == [a, b, c, d]


def test_stability_labels_record_every_tried_placement_and_a_rerun_labels_nothing(boxes, tmp_path, monkeypatch):
    from packing_planner.learning import labelling
    from packing_planner.learning.stability_labels import run_stability_labelling

    kwargs = dict(set_name="all", cases=1, items=4, seed=3, method="bbox+hm", out=tmp_path, checks=2, factor=4,
                  workers=1, progress=False)
    summary = run_stability_labelling(CONFIG, boxes, **kwargs)
    data = np.load(next((tmp_path / summary["folder"].split("/")[-1]).glob("case*.npz")))
    assert summary["labels"] == 2 + 2 + 2 + 1  # two tries per state while two objects remain
    assert data["planes"].shape == (7, len(CHANNELS), 50, 50) and data["planes"].dtype == np.float16
    assert list(data["rank"]) == [0, 1, 0, 1, 0, 1, 0]
    assert summary["stable"] == int(data["stable"].sum()) == 7  # small boxes on a flat floor all stay
    monkeypatch.setattr(labelling, "prepare_case", lambda *a, **k: pytest.fail("a finished case was labelled again"))
    assert run_stability_labelling(CONFIG, boxes, **kwargs) == summary
    with pytest.raises(ValueError, match="unchecked order"):
        run_stability_labelling(CONFIG, boxes, **{**kwargs, "method": "sp-check+hm"})


def _write_labels(folder, seeds=(1, 2, 3), per_case=40, size=50):
    """Synthetic labels: a placement is unstable when its clearance plane is high (learnable)."""
    from packing_planner.learning.labelling import save_arrays

    rng = np.random.default_rng(0)
    for k, seed in enumerate(seeds):
        planes = rng.random((per_case, len(CHANNELS), size, size)).astype(np.float16) * 0.1
        stable = rng.random(per_case) < 0.6
        planes[~stable, 1] += 0.8
        save_arrays(folder / f"case{k:04d}.npz", {"planes": planes, "stable": stable,
                                                  "rank": np.zeros(per_case, np.int16), "case_seed": np.array(seed)})


def test_the_critic_learns_a_separable_rule_resumes_and_loads(tmp_path):
    from packing_planner.learning.learned_check import load_critic
    from packing_planner.learning.stability_training import TrainCriticConfig, train_critic

    _write_labels(tmp_path / "labels")
    train = TrainCriticConfig(labels=str(tmp_path / "labels"), out=str(tmp_path / "run"), width=4, factor=4,
                              batch=16, steps=60, log_every=30, validation_cases=1, learning_rate=3e-3)
    config = PackingConfig()
    half = train_critic(TrainCriticConfig(**{**train.__dict__, "steps": 30}), config, progress=False)
    assert half["step"] == 30
    last = train_critic(train, config, resume=True, progress=False)
    assert last["step"] == 60 and last["validation_recall"] > 0.9 and last["validation_precision"] > 0.9
    assert (tmp_path / "run" / "log.csv").read_text().count("\n") == 3 and (tmp_path / "run" / "curve.png").exists()
    critic = load_critic(tmp_path / "run" / "critic.pt")
    planes = np.full((len(CHANNELS), 50, 50), 0.05, np.float32)
    clear = planes.copy()
    clear[1] += 0.8
    assert critic.chance(planes) > 0.5 > critic.chance(clear)


def test_a_file_that_is_no_critic_is_refused_naming_it(tmp_path):
    from packing_planner.learning.learned_check import load_critic

    torch.save({"role": "manager", "model": {}}, tmp_path / "critic.pt")
    with pytest.raises(CheckpointError, match="not a critic checkpoint"):
        load_critic(tmp_path / "critic.pt")


class _ConstantCritic:
    """A critic stand-in: the chance it gives each object's placement, by the object's id."""

    factor, resolution, threshold, volume_bias = 4, 200, 0.5, None

    def __init__(self, chances):
        self.chances, self.asked = chances, []

    def chance(self, planes):
        self.asked.append(planes.shape)
        return self.chances.pop(0)


def test_the_critic_checked_order_packs_the_first_object_it_judges_stable(boxes, monkeypatch):
    from packing_planner.evaluation.episode import PolicyPlacer, case_heightmaps
    from packing_planner.learning.learned_check import CheckedManager, CriticCheckedSequence
    from packing_planner.policies.methods import SEQUENCES
    from packing_planner.policies.placement import HeightmapMinimization
    from packing_planner.policies.state import ObjectViewCache, PackingState
    from packing_sim.object_model import ObjectInstance

    case = [ObjectInstance(i, model, 1.0) for i, model in enumerate(boxes)]
    heightmaps, _ = case_heightmaps(case, CONFIG)
    manager = SEQUENCES["sp"].load(SEQUENCES["sp"].checkpoint(None))
    critic = _ConstantCritic([0.2, 0.9])
    sequence = CriticCheckedSequence(CONFIG, CheckedManager(manager, critic))
    state = PackingState(np.zeros(CONFIG.box.shape, np.float32), tuple(case), 0.0, (), CONFIG.top_k,
                         ObjectViewCache(CONFIG.box.pixel_size), heightmaps=heightmaps)
    placer = PolicyPlacer(HeightmapMinimization(CONFIG.box, CONFIG.heuristics), heightmaps, CONFIG.box.pixel_size)
    learned = sequence.inner.rank(state)
    checked = sequence.rank_with_placements(state, placer)
    assert checked[0] is learned[1] and checked[-1] is learned[0]  # the first judged unstable, the second stable
    assert critic.asked == [(len(CHANNELS), 50, 50)] * 2
    with pytest.raises(TypeError, match="rank_with_placements"):
        sequence.rank(state)


def test_sp_critic_needs_a_critic_beside_its_manager_and_is_no_select_object_policy(tmp_path):
    from packing_planner.learning.learned_check import load_checked_manager

    (tmp_path / "manager.pt").write_bytes(b"")
    with pytest.raises(CheckpointError, match="critic.pt not found"):
        load_checked_manager(tmp_path / "manager.pt")
    assert "sp-critic" not in node_sequences() and "sp" in node_sequences()


@pytest.mark.parametrize("arguments, message", [
    (["--visit", "sp"], "give no --visit"),
])
def test_stability_labels_refuse_flags_they_cannot_use_before_any_work(arguments, message, monkeypatch, capsys):
    from packing_planner import cli

    monkeypatch.setattr(cli, "_load", lambda *args: pytest.fail("objects were loaded before the check"))
    assert cli.main(["label", "--stability-of", "sp+pp", *arguments]) == 2
    assert message in capsys.readouterr().err


def test_the_critic_training_yaml_holds_the_built_in_defaults():
    from conftest import ROOT
    from packing_planner.learning.stability_training import TrainCriticConfig
    from packing_sim.config import load_config

    assert load_config(ROOT / "config" / "train_critic.yaml", TrainCriticConfig) == TrainCriticConfig()


def test_the_shipped_sp_critic_plans_an_episode_without_physics_trials(boxes):
    from packing_msgs_py.plan import PackingPlan
    from packing_planner.evaluation.cases import prepare_case
    from packing_planner.evaluation.episode import PolicyPlacer, case_heightmaps, run_episode
    from packing_planner.policies.methods import SEQUENCES, policy_factory
    from packing_planner.policies.placement import HeightmapMinimization
    from packing_sim.simulator import PackingSimulator

    sequence = policy_factory("sequence", SEQUENCES, "sp-critic")(CONFIG, 0)  # the shipped manager and critic
    assert sequence.name == "sp-critic" and sequence.critic.threshold == pytest.approx(0.9)
    assert CONFIG.heuristics.manager_volume_bias == 1.0 and sequence.critic.volume_bias == 0.0
    assert sequence.inner._config.heuristics.manager_volume_bias == 0.0  # the critic's bias, chosen with it
    case = prepare_case(CONFIG, boxes, 3, 0, split="train", progress=False)
    simulator = PackingSimulator(CONFIG.box, CONFIG.sim)
    simulator.reset()
    simulator.try_place = lambda *args: pytest.fail("sp-critic tried a placement in physics")
    placer = PolicyPlacer(HeightmapMinimization(CONFIG.box, CONFIG.heuristics), case_heightmaps(case, CONFIG)[0],
                          CONFIG.box.pixel_size)
    plan, _ = run_episode(case, sequence, placer, simulator, CONFIG, PackingPlan("sp-critic+hm", "all", 0, 3))
    assert len(plan.placements) == 3 and not plan.skipped, plan.skipped


def test_a_placement_is_judged_on_the_object_shape_it_was_planned_on(slab_with_taller_collision):
    from packing_planner.evaluation.episode import PlacementDecision
    from packing_planner.learning.stability_inputs import decision_planes
    from packing_planner.policies.sequence_teachers import HeightmapLookup
    from packing_planner.policies.state import ObjectViewCache, PackingState
    from packing_sim.object_model import ObjectInstance

    instance = ObjectInstance(0, slab_with_taller_collision, 1.0)
    state = PackingState(np.zeros(CONFIG.box.shape, np.float32), (instance,), 0.0, (), CONFIG.top_k,
                         ObjectViewCache(CONFIG.box.pixel_size))  # no episode heightmaps: a plan over ROS
    lookup = HeightmapLookup(CONFIG)
    assert lookup.of(state, instance)[0].height == pytest.approx(0.02, abs=0.003)  # the config's: visual
    assert lookup.of(state, instance, "collision")[0].height == pytest.approx(0.04, abs=0.003)
    tops = {}
    for geometry in ("visual", "collision"):
        pose = np.array([0.2, 0.2, 0.0]), (0.0, 0.0, 0.0, 1.0)
        decision = PlacementDecision(*pose, 0, 0.0, 0.0, object_geometry=geometry)
        planes = decision_planes(state, instance, decision, 0, lookup, CONFIG, 4)
        tops[geometry] = float(planes[CHANNELS.index("top")].max()) * CONFIG.box.height  # m
    assert tops["collision"] == pytest.approx(tops["visual"] + 0.02, abs=0.004)


def test_the_critic_beside_the_manager_is_part_of_sp_critics_version_in_shard_keys(tmp_path):
    from packing_planner.evaluation.benchmark import method_version

    (tmp_path / "manager.pt").write_bytes(b"manager")
    (tmp_path / "critic.pt").write_bytes(b"critic A")
    manager = tmp_path / "manager.pt"
    first = method_version("sp-critic+hm", (manager, None))
    assert method_version("sp+hm", (manager, None)) == first.split("-")[0]  # the manager alone
    (tmp_path / "critic.pt").write_bytes(b"critic B")
    assert method_version("sp-critic+hm", (manager, None)) != first  # a new critic: its shards are not reused


def test_sp_pp_is_the_critic_checked_learned_order_and_sp_plus_pp_the_unchecked_one():
    from packing_planner.policies.methods import method_parts

    assert method_parts("sp-pp") == ("sp-critic", "pp")
    assert method_parts("sp+pp") == ("sp", "pp")
