"""The learned worker's stage 1: input planes, symmetries, and a tiny distillation run that learns and resumes."""
import csv
import dataclasses
import itertools

import numpy as np
import pytest
from conftest import box_models

torch = pytest.importorskip("torch")

from packing_planner.learning import training_io  # noqa: E402
from packing_planner.learning.distillation import (  # noqa: E402
    CHECKPOINT_NAME,
    WEIGHTS_NAME,
    TrainWorkerConfig,
    train_worker,
)
from packing_planner.learning.labelling import run_labelling  # noqa: E402
from packing_planner.learning.placement_net import PlacementUNet  # noqa: E402
from packing_planner.learning.label_shards import shard_paths  # noqa: E402
from packing_planner.learning.worker_data import LabelledStates, WorkerSample, transform  # noqa: E402
from packing_planner.settings import HeuristicConfig, PackingConfig  # noqa: E402

CONFIG = PackingConfig(heuristics=HeuristicConfig(teacher_candidates=4))


@pytest.fixture(scope="module")
def labelled(tmp_path_factory):
    models = box_models(tmp_path_factory.mktemp("objects"), CONFIG,
                        ((0.12, 0.08, 0.05), (0.06, 0.06, 0.09), (0.16, 0.07, 0.04)))
    labels = tmp_path_factory.mktemp("labels")
    run_labelling(CONFIG, models, "all", cases=3, items=6, seed=0, teacher="bbox+hm-settled", out=labels,
                  workers=1, progress=False)
    return models, labels


def test_a_symmetry_moves_each_candidate_cell_with_the_planes():
    rng = np.random.default_rng(0)
    planes = rng.random((2, 5, 9, 9)).astype(np.float32)
    sample = WorkerSample(planes, np.array([0, 1, 1]), np.array([[1, 2], [8, 0], [4, 7]]), np.ones(3) / 3, 0,
                          np.array([1.0, 0.0, 1.0]))
    for symmetry in range(8):
        moved = transform(sample, symmetry)
        for (r, c), (r2, c2), p in zip(sample.cell, moved.cell, sample.plane):
            assert np.array_equal(planes[p, :, r, c], moved.planes[p, :, r2, c2]), symmetry
    assert len({transform(sample, k).planes.tobytes() for k in range(8)}) == 8


def test_states_have_planes_for_the_tried_orientations_and_the_teacher_target(labelled):
    models, labels = labelled
    states = LabelledStates(shard_paths(labels), CONFIG, models, factor=2, temperature=0.002)
    assert len(states) == 18  # six boxes always fit, three cases
    sample = states.sample(0)
    assert sample.planes.shape[1:] == (5, 100, 100) and 0.0 <= sample.planes.min() <= sample.planes.max() <= 1.0
    assert sample.target.sum() == pytest.approx(1.0) and len(sample.target) == len(sample.plane) <= 4
    assert np.all(sample.planes[:, 0] == 0)  # the first state is the empty box
    assert np.all(sample.planes[sample.plane, 2, sample.cell[:, 0], sample.cell[:, 1]] == 1.0)  # tried = legal


def test_the_unet_maps_any_size_to_a_score_map_of_that_size():
    net = PlacementUNet(5, width=4)
    for size in ((100, 100), (37, 50)):
        assert net(torch.zeros(3, 5, *size)).shape == (3, *size)


@pytest.mark.parametrize("size", [(100, 100), (20, 14), (9, 12)])
def test_scoring_only_the_candidate_cells_gives_the_whole_maps_scores_there(size):
    from packing_planner.learning.learned_placement import load_worker
    from packing_planner.policies.methods import PLACEMENTS

    net = load_worker(PLACEMENTS["pp"].shipped).net  # trained weights: scores of a realistic size
    generator = torch.Generator().manual_seed(0)
    planes = torch.rand(3, 5, *size, generator=generator)
    slot = torch.randint(0, 3, (40,), generator=generator)
    row = torch.randint(0, size[0], (40,), generator=generator)
    col = torch.randint(0, size[1], (40,), generator=generator)
    row[:4], col[:4] = torch.tensor([0, size[0] - 1, 0, size[0] - 1]), torch.tensor([0, 0, size[1] - 1, size[1] - 1])
    with torch.inference_mode():
        whole = net(planes)[slot, row, col]
        cells = net.scores_at(planes, slot, row, col)
    assert cells.shape == (40,) and whole.abs().max() > 0.1
    assert torch.allclose(cells, whole, atol=1e-5, rtol=0)  # corners and edges included


def test_the_worker_re_ranks_at_most_the_configured_number_of_candidates(labelled, tiny_checkpoint):
    from packing_planner.geometry.object_heightmaps import instance_heightmaps
    from packing_planner.policies.methods import make_method
    from packing_sim.config import ConfigError
    from packing_sim.object_model import ObjectInstance

    models, _ = labelled
    config = dataclasses.replace(CONFIG, heuristics=dataclasses.replace(CONFIG.heuristics, worker_candidates=3))
    _, limited = make_method("bbox-pp", config, placement_checkpoint=tiny_checkpoint)
    _, own = make_method("bbox-pp", CONFIG, placement_checkpoint=tiny_checkpoint)
    assert limited.worker.candidates == 3 and own.worker.candidates > 3
    empty = np.zeros(CONFIG.box.shape, np.float32)
    heightmaps = instance_heightmaps(ObjectInstance(0, models[0], 1.0), CONFIG)
    assert len(limited.choose(empty, heightmaps).candidates.score) == 3
    assert len(own.choose(empty, heightmaps).candidates.score) == own.worker.candidates
    with pytest.raises(ConfigError, match="worker_candidates"):
        dataclasses.replace(CONFIG, heuristics=dataclasses.replace(CONFIG.heuristics, worker_candidates=-1))


def test_tiny_distillation_lowers_the_loss_and_resumes_bit_for_bit(labelled, tmp_path):
    models, labels = labelled
    settings = dict(labels=str(labels), width=4, steps=30, batch_states=4, log_every=10, validation_cases=1,
                    learning_rate=3e-3)
    straight = TrainWorkerConfig(out=str(tmp_path / "straight"), **settings)
    train_worker(straight, CONFIG, models, progress=False)
    log = torch.load(tmp_path / "straight" / CHECKPOINT_NAME, weights_only=False)["log"]
    assert log[-1]["train_loss"] < log[0]["train_loss"]
    assert (tmp_path / "straight" / "log.csv").exists() and (tmp_path / "straight" / "curve.png").exists()

    halves = dict(settings, steps=20)
    stopped = TrainWorkerConfig(out=str(tmp_path / "resumed"), **halves)
    train_worker(stopped, CONFIG, models, progress=False)
    train_worker(TrainWorkerConfig(out=str(tmp_path / "resumed"), **settings), CONFIG, models, resume=True,
                 progress=False)
    first = torch.load(tmp_path / "straight" / CHECKPOINT_NAME, weights_only=False)["model"]
    second = torch.load(tmp_path / "resumed" / CHECKPOINT_NAME, weights_only=False)["model"]
    assert all(torch.equal(first[name], second[name]) for name in first)

    shipped = torch.load(tmp_path / "resumed" / WEIGHTS_NAME, weights_only=False)  # what ships: fp16, no Adam
    assert "optimizer" not in shipped and shipped["step"] == 30
    assert all(torch.equal(first[name].half(), shipped["model"][name]) for name in first)


@pytest.fixture(scope="module")
def tiny_checkpoint(labelled, tmp_path_factory):
    models, labels = labelled
    out = tmp_path_factory.mktemp("tiny-worker")
    train_worker(TrainWorkerConfig(labels=str(labels), out=str(out), width=4, steps=5, batch_states=4, log_every=5,
                                   validation_cases=1), CONFIG, models, progress=False)
    return out / CHECKPOINT_NAME


def test_a_worker_run_can_start_from_a_trained_worker(labelled, tiny_checkpoint, tmp_path):
    models, labels = labelled
    settings = dict(labels=str(labels), width=4, batch_states=4, log_every=1, validation_cases=1,
                    learning_rate=0.0)  # no learning: the weights stay the initial ones
    train_worker(TrainWorkerConfig(out=str(tmp_path / "fine"), steps=1, init=str(tiny_checkpoint), **settings),
                 CONFIG, models, progress=False)
    start = torch.load(tiny_checkpoint, weights_only=False)["model"]
    after = torch.load(tmp_path / "fine" / CHECKPOINT_NAME, weights_only=False)["model"]
    assert all(torch.equal(start[name], after[name]) for name in start)
    with pytest.raises(ValueError, match="width 4 at factor 2; this run asks for width 8"):
        train_worker(TrainWorkerConfig(out=str(tmp_path / "wide"), steps=1, init=str(tiny_checkpoint),
                                       **dict(settings, width=8)), CONFIG, models, progress=False)
    collision = dataclasses.replace(CONFIG, heightmaps=dataclasses.replace(CONFIG.heightmaps,
                                                                           object_geometry="collision"))
    with pytest.raises(ValueError, match="was trained on visual object heightmaps; this run's config has "
                                         "heightmaps.object_geometry 'collision'"):
        train_worker(TrainWorkerConfig(out=str(tmp_path / "other"), steps=1, init=str(tiny_checkpoint), **settings),
                     collision, models, progress=False)


def test_a_run_with_the_footprint_planes_starts_as_its_init_and_plans(labelled, tiny_checkpoint, tmp_path):
    from packing_planner.geometry.object_heightmaps import instance_heightmaps
    from packing_planner.learning.learned_placement import LearnedPlacement, load_worker
    from packing_planner.learning.student_inputs import CHANNELS, KNOWN_CHANNELS
    from packing_planner.policies.methods import CheckpointError
    from packing_sim.object_model import ObjectInstance

    models, labels = labelled
    settings = dict(labels=str(labels), width=4, batch_states=4, log_every=1, validation_cases=1, learning_rate=0.0,
                    init=str(tiny_checkpoint))
    train_worker(TrainWorkerConfig(out=str(tmp_path / "wider"), steps=1, channels=KNOWN_CHANNELS, **settings),
                 CONFIG, models, progress=False)
    wider, init = load_worker(tmp_path / "wider" / WEIGHTS_NAME), load_worker(tiny_checkpoint)
    assert wider.channels == KNOWN_CHANNELS and init.channels == CHANNELS
    first = wider.net.down[0][0].weight
    assert first.shape[1] == len(KNOWN_CHANNELS) and not first[:, len(CHANNELS):].any()
    empty = np.zeros(CONFIG.box.shape, np.float32)
    heightmaps = instance_heightmaps(ObjectInstance(0, models[1], 1.0), CONFIG)
    planners = [LearnedPlacement(CONFIG.box, CONFIG.heuristics, worker, CONFIG.objective) for worker in (wider, init)]
    choices = planners[1].choices(empty, heightmaps)
    planes, _ = planners[0].network_inputs(empty, choices)
    assert planes.shape[1] == len(KNOWN_CHANNELS) and planes[:, -1, 50, 50].abs().max() < 1e-6  # empty box, middle
    assert planes[:, -1, 0, 0].min() > 0.5  # a corner's ring is mostly wall, read as the lid
    assert np.allclose(planners[0].score(empty, choices), planners[1].score(empty, choices), atol=1e-2)
    with pytest.raises(ValueError, match="must start with them"):
        train_worker(TrainWorkerConfig(out=str(tmp_path / "other"), steps=1, channels=KNOWN_CHANNELS[1:], **settings),
                     CONFIG, models, progress=False)
    with pytest.raises(ValueError, match="channels must be distinct names"):
        TrainWorkerConfig(channels=("box", "depth"))
    saved = torch.load(tiny_checkpoint, weights_only=False)
    torch.save({**saved, "channels": ("box", "depth")}, tmp_path / "odd.pt")
    with pytest.raises(CheckpointError, match="odd.pt was trained on input planes"):
        load_worker(tmp_path / "odd.pt")


def test_bbox_pp_plans_a_case_with_a_trained_checkpoint(labelled, tiny_checkpoint):
    from packing_planner.evaluation.planning import plan_case
    from packing_sim.case_spec import physics_ready
    from packing_sim.object_sets import draw_case

    models, _ = labelled
    case = physics_ready(draw_case(models, 5, 2, CONFIG.cases, split="test"), CONFIG)
    result = plan_case(CONFIG, case, "bbox-pp", seed=2, set_name="all", placement_checkpoint=tiny_checkpoint)
    try:
        assert result.plan.metrics.packed == 5
        assert len(result.plan.placements) == 5
    finally:
        result.simulator.close()


def test_a_worker_proposed_hm_js_candidates_re_ranks_hm_js_first(labelled, tiny_checkpoint, tmp_path):
    """proposer hm-j (a student of hm-contact on hm-j's proposals): its candidates are hm-j's first, in its order."""
    from packing_planner.geometry.object_heightmaps import instance_heightmaps
    from packing_planner.learning.learned_placement import LearnedPlacement, load_worker
    from packing_planner.policies.methods import CheckpointError
    from packing_planner.policies.placement import ObjectiveGreedyHM
    from packing_sim.object_model import ObjectInstance

    models, _ = labelled
    worker = dataclasses.replace(load_worker(tiny_checkpoint), proposer="hm-j")
    planner = LearnedPlacement(CONFIG.box, CONFIG.heuristics, worker, CONFIG.objective)
    box = np.zeros(CONFIG.box.shape, np.float32)
    box[:60, :80] = 0.05
    heightmaps = instance_heightmaps(ObjectInstance(0, models[0], 1.0), CONFIG)
    tried = planner.choose(box, heightmaps).candidates
    proposed = ObjectiveGreedyHM(CONFIG.box, CONFIG.heuristics, CONFIG.objective).choose(box, heightmaps).candidates
    hm = LearnedPlacement(CONFIG.box, CONFIG.heuristics, load_worker(tiny_checkpoint), CONFIG.objective)
    n = len(tried)
    for name in ("orientation_index", "row", "col"):
        np.testing.assert_array_equal(getattr(tried, name), getattr(proposed, name)[:n])
    assert not np.array_equal(tried.row, hm.choose(box, heightmaps).candidates.row)  # not HM's first n
    with pytest.raises(ValueError, match="proposer must be one of"):
        TrainWorkerConfig(proposer="packit")
    saved = torch.load(tiny_checkpoint, weights_only=False)
    saved["train_config"]["proposer"] = "packit"
    torch.save(saved, tmp_path / "foreign.pt")
    with pytest.raises(CheckpointError, match="candidate proposer 'packit'"):
        load_worker(tmp_path / "foreign.pt")


def test_bad_worker_checkpoints_are_refused_naming_the_file(tiny_checkpoint, tmp_path, monkeypatch):
    from conftest import check_checkpoint_rules
    from packing_planner.learning.learned_placement import load_worker
    from packing_planner.policies.methods import PLACEMENTS, CheckpointError, make_method

    check_checkpoint_rules(monkeypatch, tmp_path, PLACEMENTS, "pp", "bbox-pp", CONFIG, tiny_checkpoint, load_worker,
                           lambda policies: policies[1].worker.path, "a U-Net")
    with pytest.raises(CheckpointError, match="not found"):
        make_method("bbox-pp", CONFIG, placement_checkpoint=tmp_path / "missing.pt")
    other = tmp_path / "other.pt"
    torch.save({"weights": 1}, other)
    with pytest.raises(CheckpointError, match="not a placement-worker checkpoint"):
        load_worker(other)


def test_the_shipped_worker_checkpoint_loads_and_is_small():
    from packing_planner.learning.learned_placement import load_worker
    from packing_planner.policies.methods import PLACEMENTS

    shipped = PLACEMENTS["pp"].shipped
    assert shipped.stat().st_size < 20e6
    worker = load_worker(shipped)
    assert worker.factor == 2 and worker.candidates == 64 and worker.path == shipped
    assert worker.object_geometry == "collision" and len(worker.rank_prior) == 64  # the hm-contact student


def test_the_shipped_training_yaml_equals_the_defaults():
    from conftest import ROOT
    from packing_sim.config import load_config

    assert load_config(ROOT / "config" / "train_worker.yaml", TrainWorkerConfig) == TrainWorkerConfig()


def test_the_stability_target_trains_on_each_candidates_settled_flag(labelled, tmp_path):
    models, labels = labelled
    states = LabelledStates(shard_paths(labels), CONFIG, models, factor=2, temperature=0.002)
    assert all(set(np.unique(states.sample(i).stable)) <= {0.0, 1.0} for i in range(len(states)))
    out = tmp_path / "stability"
    train_worker(TrainWorkerConfig(labels=str(labels), out=str(out), width=4, steps=20, batch_states=4, log_every=10,
                                   validation_cases=1, learning_rate=3e-3, target="stability"), CONFIG, models,
                 progress=False)
    saved = torch.load(out / CHECKPOINT_NAME, weights_only=False)
    assert saved["log"][-1]["train_loss"] < saved["log"][0]["train_loss"] or saved["log"][-1]["train_loss"] < 0.1
    from packing_planner.learning.learned_placement import load_worker

    assert load_worker(out / CHECKPOINT_NAME).target == "stability"
    with pytest.raises(ValueError, match="target must be"):
        TrainWorkerConfig(target="height")


def test_labels_of_collision_geometry_train_on_the_objects_convex_parts(labelled):
    from packing_planner.geometry.object_heightmaps import instance_heightmaps
    from packing_sim.object_model import ObjectInstance
    from packing_sim.object_sets import with_collision

    models, labels = labelled
    config = dataclasses.replace(CONFIG, heightmaps=dataclasses.replace(CONFIG.heightmaps, object_geometry="collision"))
    assert not models[0].collision_path  # as the pool loads it: no decomposition yet
    states = LabelledStates(shard_paths(labels), config, models, factor=2, temperature=0.002)
    built = states.object_heightmaps(models[0].name, 1.0)
    expected = instance_heightmaps(ObjectInstance(0, with_collision([models[0]], config)[0], 1.0), config)
    assert [hm.orientation.index for hm in built] == [hm.orientation.index for hm in expected]
    assert all(np.array_equal(a.bottom, b.bottom) and np.array_equal(a.top, b.top) for a, b in zip(built, expected))


def test_the_rank_prior_is_the_teachers_pick_rate_by_hm_rank_and_the_worker_adds_it(labelled, tmp_path):
    from packing_planner.geometry.object_heightmaps import instance_heightmaps
    from packing_planner.learning.distillation import rank_prior
    from packing_planner.learning.learned_placement import LearnedPlacement, load_worker, prior_logits
    from packing_sim.object_model import ObjectInstance

    models, labels = labelled
    states = LabelledStates(shard_paths(labels), CONFIG, models, factor=2, temperature=0.002)
    indices = list(range(len(states)))
    prior = rank_prior(states, indices)
    counts = np.ones(len(prior))
    for i in indices:
        counts[: len(states.sample(i).target)] += states.sample(i).target
    assert np.allclose(np.exp(prior), counts / counts.sum(), atol=1e-6)
    assert np.array_equal(prior_logits(prior, 2), prior[:2])
    assert prior_logits(prior, len(prior) + 2)[-1] == prior.min() and not prior_logits((), 3).any()

    out = tmp_path / "prior"
    train_worker(TrainWorkerConfig(labels=str(labels), out=str(out), width=4, steps=4, batch_states=4, log_every=2,
                                   validation_cases=1, rank_prior=True), CONFIG, models, progress=False)
    worker = load_worker(out / CHECKPOINT_NAME)
    assert len(worker.rank_prior) == len(prior) and np.all(np.isfinite(worker.rank_prior))
    assert load_worker(out / WEIGHTS_NAME).rank_prior == worker.rank_prior  # the shipped weights keep it
    with_prior = LearnedPlacement(CONFIG.box, CONFIG.heuristics, worker, CONFIG.objective)
    without = LearnedPlacement(CONFIG.box, CONFIG.heuristics, dataclasses.replace(worker, rank_prior=()), CONFIG.objective)
    empty = np.zeros(CONFIG.box.shape, np.float32)
    heightmaps = instance_heightmaps(ObjectInstance(0, models[0], 1.0), CONFIG)
    candidates, pooled = with_prior._candidates(empty, heightmaps)
    choices = [with_prior._refine(empty, heightmaps, pooled, candidates, k) for k in range(3)]
    assert np.allclose(with_prior.score(empty, choices) - without.score(empty, choices),
                       prior_logits(worker.rank_prior, 3), atol=1e-5)
    with pytest.raises(ValueError, match="rank_prior needs target 'choice'"):
        TrainWorkerConfig(target="stability", rank_prior=True)


def test_the_worker_keeps_its_working_resolution_at_other_box_resolutions(tiny_checkpoint):
    from packing_planner.learning.learned_placement import load_worker

    worker = dataclasses.replace(load_worker(tiny_checkpoint), factor=2, resolution=200)
    assert [worker.factor_at(r) for r in (100, 200, 400)] == [1, 2, 4]  # 100 x 100 planes at each


def test_a_worker_plans_with_the_object_geometry_it_was_trained_on(labelled, tmp_path, slab_with_taller_collision):
    from packing_planner.evaluation.episode import case_heightmaps, policy_geometry
    from packing_planner.learning.learned_placement import load_worker
    from packing_planner.policies.methods import CheckpointError, make_method
    from packing_sim.object_model import ObjectInstance

    models, labels = labelled
    collision = dataclasses.replace(CONFIG, heightmaps=dataclasses.replace(CONFIG.heightmaps,
                                                                           object_geometry="collision"))
    out = tmp_path / "collision"
    train_worker(TrainWorkerConfig(labels=str(labels), out=str(out), width=4, steps=2, batch_states=2, log_every=2,
                                   validation_cases=1), collision, models, progress=False)
    checkpoint = out / CHECKPOINT_NAME
    assert load_worker(checkpoint).object_geometry == "collision"
    assert load_worker(out / WEIGHTS_NAME).object_geometry == "collision"
    assert load_worker(out / WEIGHTS_NAME).resolution == CONFIG.box.resolution  # kept for other box resolutions
    _, pp = make_method("bbox-pp", CONFIG, placement_checkpoint=checkpoint)  # a visual config
    _, hm = make_method("bbox-hm", CONFIG)
    assert policy_geometry(pp, CONFIG) == "collision" and policy_geometry(hm, CONFIG) == "visual"

    case = [ObjectInstance(0, slab_with_taller_collision, 1.0)]
    visual_maps, _ = case_heightmaps(case, CONFIG, policy_geometry(hm, CONFIG))
    collision_maps, _ = case_heightmaps(case, CONFIG, policy_geometry(pp, CONFIG))
    assert visual_maps[0][0].height == pytest.approx(0.02, abs=0.003)
    assert collision_maps[0][0].height == pytest.approx(0.04, abs=0.003)

    saved = torch.load(checkpoint, weights_only=False)
    saved["object_geometry"] = "convex"
    torch.save(saved, tmp_path / "odd.pt")
    with pytest.raises(CheckpointError, match="odd.pt names object geometry 'convex'"):
        load_worker(tmp_path / "odd.pt")


def test_a_stopped_run_keeps_its_log_and_curve_up_to_the_last_checkpoint(labelled, tmp_path, monkeypatch):
    models, labels = labelled
    calls, real_step = itertools.count(), training_io.gradient_step

    def stop_during_step_seven(optimizer, loss):
        if next(calls) == 6:
            raise KeyboardInterrupt
        return real_step(optimizer, loss)

    monkeypatch.setattr(training_io, "gradient_step", stop_during_step_seven)
    train = TrainWorkerConfig(out=str(tmp_path), labels=str(labels), width=4, steps=12, batch_states=4, log_every=3,
                              validation_cases=1, checkpoint_minutes=0.0)
    with pytest.raises(KeyboardInterrupt):
        train_worker(train, CONFIG, models, progress=False)
    with open(tmp_path / "log.csv") as stream:
        assert [int(row["step"]) for row in csv.DictReader(stream)] == [3, 6]
    assert (tmp_path / "curve.png").stat().st_size > 0
