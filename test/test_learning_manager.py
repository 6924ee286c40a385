"""The learned manager: sequence-teacher labels, a tiny distillation that learns and resumes, `sp-hm`."""
from pathlib import Path

import numpy as np
import pytest
from conftest import box_models

torch = pytest.importorskip("torch")

from packing_planner.learning.labelling import run_labelling  # noqa: E402
from packing_planner.learning.manager_data import LabelledSequenceStates, teacher_target  # noqa: E402
from packing_planner.learning.manager_net import ManagerNet, folded  # noqa: E402
from packing_planner.learning.manager_training import CHECKPOINT_NAME, TrainManagerConfig, train_manager  # noqa: E402
from packing_planner.learning.label_shards import shard_paths  # noqa: E402
from packing_planner.settings import HeuristicConfig, PackingConfig  # noqa: E402

CONFIG = PackingConfig(heuristics=HeuristicConfig(bestfit_candidates=3), top_k=4)
EXTENTS = ((0.12, 0.08, 0.05), (0.08, 0.08, 0.09), (0.16, 0.07, 0.04), (0.10, 0.10, 0.10), (0.20, 0.09, 0.03))


@pytest.fixture(scope="module")
def labelled(tmp_path_factory):
    models = box_models(tmp_path_factory.mktemp("objects"), CONFIG, EXTENTS)
    labels = tmp_path_factory.mktemp("labels")
    summary = run_labelling(CONFIG, models, "all", cases=3, items=6, seed=0, teacher="bestfit+hm", out=labels,
                            workers=1, progress=False)
    return models, labels, summary


def test_the_folded_manager_scores_as_the_trained_one():
    torch.manual_seed(0)
    net = ManagerNet(9, width=4, fit_channels=(7, 8))
    net.train()
    for _ in range(3):  # batch norm statistics away from their initial 0 / 1
        net(torch.rand(2, 3, 9, 20, 20) * 2, torch.rand(2, 3), torch.ones(2, 3, dtype=torch.bool))
    net.eval()
    planes, rank = torch.rand(1, 5, 9, 20, 20), torch.rand(1, 5)
    valid = torch.tensor([[True, True, False, True, True]])
    with torch.inference_mode():
        expected, got = net(planes, rank, valid), folded(net)(planes, rank, valid)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in folded(net).modules())
    assert torch.isinf(got[0, 2]) and torch.allclose(got[valid], expected[valid], atol=1e-5, rtol=1e-5)


def test_manager_labels_hold_the_top_k_slots_and_the_teachers_scores(labelled):
    _models, labels, summary = labelled
    assert summary["states"] == 18  # six boxes always fit, three cases
    data = np.load(shard_paths(labels)[0])
    assert data["object_name"].shape == (6, 4) and data["score"].shape == (6, 4)
    filled = data["object_name"] != ""
    scored = np.isfinite(data["score"])
    assert np.all(scored.sum(axis=1) == np.minimum(filled.sum(axis=1), 3))  # bestfit_candidates = 3
    assert not np.any(scored[:, 3])  # the 4th slot (by bbox volume) is never scored
    best = np.argmax(np.where(scored, data["score"], -np.inf), axis=1)
    assert np.array_equal(data["chosen"], best)  # boxes always fit: the teacher's best is packed
    assert filled.sum(axis=1).tolist() == [4, 4, 4, 3, 2, 1]


def test_the_target_spreads_over_the_scored_slots_only():
    target = teacher_target(np.array([-1.0, -1.2, -np.inf, -1.0]), 0.1)
    assert target[2] == 0 and target.sum() == pytest.approx(1.0) and target[0] == target[3] > target[1]


def test_states_build_planes_per_filled_slot(labelled):
    models, labels, _ = labelled
    states = LabelledSequenceStates(shard_paths(labels), CONFIG, models, factor=4, temperature=0.05)
    last = states.sample(5)
    assert last.planes.shape == (4, 9, 50, 50) and last.valid.tolist() == [True, False, False, False]
    assert np.all(last.planes[1:] == 0) and last.planes[0].max() > 0
    assert np.all(states.sample(0).planes[:, 0] == 0)  # the first decision sees the empty box


def test_empty_slots_score_minus_infinity():
    net = ManagerNet(9, width=4, fit_channels=(7, 8)).eval()
    valid = torch.tensor([[True, False, True]])
    scores = net(torch.rand(1, 3, 9, 20, 20), torch.tensor([[0.0, 0.5, 1.0]]), valid)
    assert torch.isinf(scores[0, 1]) and torch.isfinite(scores[0, [0, 2]]).all()


def test_tiny_manager_training_lowers_the_loss_and_resumes_bit_for_bit(labelled, tmp_path):
    models, labels, _ = labelled
    settings = dict(labels=str(labels), width=4, steps=30, batch_states=4, log_every=10, validation_cases=1,
                    learning_rate=3e-3, validation_episodes=0)
    train_manager(TrainManagerConfig(out=str(tmp_path / "straight"), **settings), CONFIG, models, progress=False)
    log = torch.load(tmp_path / "straight" / CHECKPOINT_NAME, weights_only=False)["log"]
    assert log[-1]["train_loss"] < log[0]["train_loss"]
    assert (tmp_path / "straight" / "log.csv").exists() and (tmp_path / "straight" / "curve.png").exists()
    from packing_planner.learning.learned_sequence import load_manager

    shipped = load_manager(tmp_path / "straight" / "manager.pt")  # float16 weights load like the checkpoint
    full = load_manager(tmp_path / "straight" / CHECKPOINT_NAME)
    weights = [(a, b) for a, b in zip(shipped.net.state_dict().values(), full.net.state_dict().values())]
    assert all(torch.allclose(a.float(), b.float(), rtol=1e-2, atol=1e-3) for a, b in weights)

    train_manager(TrainManagerConfig(out=str(tmp_path / "resumed"), **dict(settings, steps=20)), CONFIG, models,
                  progress=False)
    train_manager(TrainManagerConfig(out=str(tmp_path / "resumed"), **settings), CONFIG, models, resume=True,
                  progress=False)
    first = torch.load(tmp_path / "straight" / CHECKPOINT_NAME, weights_only=False)["model"]
    second = torch.load(tmp_path / "resumed" / CHECKPOINT_NAME, weights_only=False)["model"]
    assert all(torch.equal(first[name], second[name]) for name in first)


@pytest.fixture(scope="module")
def tiny_checkpoint(labelled, tmp_path_factory):
    models, labels, _ = labelled
    out = tmp_path_factory.mktemp("tiny-manager")
    row = train_manager(TrainManagerConfig(labels=str(labels), out=str(out), width=4, steps=4, batch_states=4,
                                           log_every=2, episode_every=4, validation_cases=1, validation_episodes=1,
                                           validation_set="easy", validation_items=4), CONFIG, models,
                        progress=False)
    assert row["validation_objects"] == 4  # the validation episode ran with the network (boxes always fit)
    return out / CHECKPOINT_NAME


def test_a_manager_run_can_start_from_a_trained_manager(labelled, tiny_checkpoint, tmp_path):
    models, labels, _ = labelled
    settings = dict(labels=str(labels), width=4, batch_states=4, log_every=1, validation_cases=1,
                    validation_episodes=0, learning_rate=0.0)  # no learning: the weights stay the initial ones
    train_manager(TrainManagerConfig(out=str(tmp_path / "fine"), steps=1, init=str(tiny_checkpoint),
                                     fit_exponent=0.5, **settings), CONFIG, models, progress=False)
    start = torch.load(tiny_checkpoint, weights_only=False)["model"]
    after = torch.load(tmp_path / "fine" / CHECKPOINT_NAME, weights_only=False)["model"]
    floats = [name for name in start if start[name].is_floating_point() and "running" not in name]
    assert floats and all(torch.equal(start[name], after[name]) for name in floats)
    from packing_planner.learning.learned_sequence import load_manager

    assert load_manager(tiny_checkpoint).fit_exponent == 1.0  # fine-tuned to other fit maps, it plans with them
    assert load_manager(tmp_path / "fine" / "manager.pt").fit_exponent == 0.5
    with pytest.raises(ValueError, match="width 4 at factor 4; this run asks for width 8"):
        train_manager(TrainManagerConfig(out=str(tmp_path / "wide"), steps=1, init=str(tiny_checkpoint),
                                         **dict(settings, width=8)), CONFIG, models, progress=False)


def test_a_visiting_policy_packs_while_the_teacher_scores_the_states_it_reaches(labelled, tiny_checkpoint, tmp_path):
    import json

    from packing_planner.learning.labelling import Visitor, check_teacher
    from packing_sim.mesh_cache import file_digest

    models, labels, _ = labelled
    own = np.load(shard_paths(labels)[0])
    randomly = run_labelling(CONFIG, models, "all", cases=3, items=6, seed=0, teacher="bestfit+hm", out=tmp_path,
                             workers=1, progress=False, visitor=Visitor.resolve("random"))
    visited = [np.load(path) for path in shard_paths(randomly["folder"])]
    assert randomly["visit"] == "random" and randomly["folder"] != str(shard_paths(labels)[0].parent)
    assert np.array_equal(visited[0]["score"][0], own["score"][0])  # the same first state, the teacher's scores
    best = [np.argmax(np.where(np.isfinite(v["score"]), v["score"], -np.inf), axis=1) for v in visited]
    assert any(np.any(v["chosen"] != b) for v, b in zip(visited, best))  # the visitor, not the teacher, packed
    for v in visited:
        assert np.all(np.isfinite(v["score"]).sum(axis=1) == np.minimum((v["object_name"] != "").sum(axis=1), 3))

    learned = run_labelling(CONFIG, models, "all", cases=1, items=6, seed=0, teacher="bestfit+hm", out=tmp_path,
                            workers=1, progress=False, visitor=Visitor.resolve("sp", tiny_checkpoint))
    key = json.loads((Path(learned["folder"]) / "key.json").read_text())
    assert key["visit"] == "sp" and key["visit_version"] == file_digest(tiny_checkpoint)[:12]
    assert learned["states"] == 6  # six boxes always fit
    with pytest.raises(ValueError, match="needs a sequence teacher"):
        check_teacher("bbox+hm-settled", Visitor("random"))
    with pytest.raises(ValueError, match="missing.pt not found"):
        Visitor.resolve("sp", tmp_path / "missing.pt")


def test_sp_hm_plans_a_case_with_a_trained_checkpoint(labelled, tiny_checkpoint):
    from packing_planner.evaluation.planning import plan_case
    from packing_sim.case_spec import physics_ready
    from packing_sim.object_sets import draw_case

    models, _, _ = labelled
    case = physics_ready(draw_case(models, 5, 2, CONFIG.cases, split="test"), CONFIG)
    result = plan_case(CONFIG, case, "sp-hm", seed=2, set_name="all", sequence_checkpoint=tiny_checkpoint)
    try:
        assert result.plan.metrics.packed == 5
    finally:
        result.simulator.close()



def test_a_manager_kept_across_scenes_scores_a_new_object_under_an_old_id_afresh(labelled, tiny_checkpoint):
    from packing_sim.object_model import ObjectInstance
    from packing_planner.learning.learned_sequence import LearnedSequence, load_manager
    from packing_planner.policies.state import ObjectViewCache

    models, _, _ = labelled
    manager = load_manager(tiny_checkpoint)
    box = np.zeros(CONFIG.box.shape, np.float32)
    box[:, 100:] = 0.05
    first, second = (ObjectInstance(0, model, 1.0) for model in models[:2])  # two scenes, both with object id 0
    kept = LearnedSequence(CONFIG, manager)  # as manager_node keeps its policy between requests
    before = kept.score(box, [(first, ObjectViewCache(CONFIG.box.pixel_size).views(first))])
    views = ObjectViewCache(CONFIG.box.pixel_size).views(second)
    after = kept.score(box, [(second, views)])
    assert np.array_equal(after, LearnedSequence(CONFIG, manager).score(box, [(second, views)]))
    assert not np.array_equal(after, before)

def test_the_volume_bias_moves_larger_objects_up_the_learned_order(labelled, tiny_checkpoint):
    from dataclasses import replace
    from packing_sim.object_model import ObjectInstance
    from packing_planner.learning.learned_sequence import LearnedSequence, load_manager
    from packing_planner.policies.state import ObjectViewCache, PackingState

    models, _, _ = labelled
    manager = load_manager(tiny_checkpoint)
    objects = [ObjectInstance(i, model, 1.0) for i, model in enumerate(models)]
    state = PackingState(np.zeros(CONFIG.box.shape, np.float32), objects, 0.0, top_k=CONFIG.top_k,
                         views=ObjectViewCache(CONFIG.box.pixel_size))
    slots = [c.instance for c in state.candidates]
    scores = LearnedSequence(CONFIG, manager).score(state.box_heightmap, [(c.instance, c.views) for c in
                                                                         state.candidates])
    plain = LearnedSequence(CONFIG, manager).rank(state)
    assert [o.instance_id for o in plain[:len(slots)]] == [slots[k].instance_id for k in np.argsort(-scores)]
    biased = replace(CONFIG, heuristics=replace(CONFIG.heuristics, manager_volume_bias=1e6))
    ranked = LearnedSequence(biased, manager).rank(state)[:len(slots)]
    assert [o.volume for o in ranked] == sorted((o.volume for o in slots), reverse=True)
    smallest = replace(CONFIG, heuristics=replace(CONFIG.heuristics, manager_volume_bias=-1e6))
    ranked = LearnedSequence(smallest, manager).rank(state)[:len(slots)]
    assert [o.volume for o in ranked] == sorted(o.volume for o in slots)


def test_select_object_plans_with_the_views_a_request_sent_without_reading_the_meshes(labelled, tiny_checkpoint):
    import dataclasses

    pytest.importorskip("packing_msgs", reason="packing_msgs is not built; run scripts/build_interfaces.sh .venv")
    from packing_sim.object_model import ObjectInstance
    from packing_planner.learning.learned_sequence import LearnedSequence, load_manager
    from packing_planner.policies.state import ObjectViewCache
    from packing_planner.ros.manager_node import PlanRequestError, select_object

    models, _, _ = labelled
    policy = LearnedSequence(CONFIG, load_manager(tiny_checkpoint))
    objects = [ObjectInstance(i, model, 1.0) for i, model in enumerate(models)]
    box = np.zeros(CONFIG.box.shape, np.float32)
    box[:40] = 0.06
    chosen, _ = select_object(policy, "sp", box, objects, CONFIG)  # views computed from the meshes
    cache = ObjectViewCache(CONFIG.box.pixel_size)
    sent = {o.instance_id: cache.views(o) for o in objects}
    unreadable = [ObjectInstance(o.instance_id, dataclasses.replace(o.model, mesh_path="/nonexistent/x.obj"), 1.0)
                  for o in objects]
    again, _ = select_object(LearnedSequence(CONFIG, load_manager(tiny_checkpoint)), "sp", box, unreadable, CONFIG,
                             sent)
    assert again.instance_id == chosen.instance_id
    sent[0] = sent[0][:, :-3, :-3]  # views at another pixel size
    with pytest.raises(PlanRequestError, match=r"object 0: its views are \(6, .*needs \(6, "):
        select_object(policy, "sp", box, unreadable, CONFIG, sent)


def test_bad_manager_checkpoints_are_refused_naming_the_file(tiny_checkpoint, tmp_path, monkeypatch):
    from conftest import check_checkpoint_rules
    from packing_planner.learning.learned_sequence import load_manager
    from packing_planner.policies.methods import SEQUENCES, CheckpointError

    check_checkpoint_rules(monkeypatch, tmp_path, SEQUENCES, "sp", "sp-hm", CONFIG, tiny_checkpoint, load_manager,
                           lambda policies: policies[0].manager.path, "a manager network")
    saved = torch.load(tiny_checkpoint, weights_only=False)
    worker = tmp_path / "worker.pt"
    torch.save({key: value for key, value in saved.items() if key != "role"}, worker)
    with pytest.raises(CheckpointError, match="not a sequence-manager checkpoint"):
        load_manager(worker)


def test_the_shipped_training_yaml_equals_the_defaults():
    from conftest import ROOT
    from packing_sim.config import load_config

    assert load_config(ROOT / "config" / "train_manager.yaml", TrainManagerConfig) == TrainManagerConfig()


def test_the_k_ablation_runs_the_bbox_order_for_k0_and_the_manager_otherwise(labelled, tiny_checkpoint, tmp_path):
    from packing_planner.evaluation.ablations import ablation_summary, format_ablation, run_ablation
    from packing_planner.evaluation.render import save_benchmark_png

    models, _, _ = labelled
    result = run_ablation("k", CONFIG, models, "all", cases=1, items=4, method="sp-hm", seed=0, out=tmp_path,
                          progress=False, manager_checkpoint=tiny_checkpoint)
    assert [row["setting"] for row in result["rows"]] == ["K=0", "K=10", "K=20", "K=30"]
    assert [row["method"] for row in result["rows"]] == ["bbox+hm", "sp-hm", "sp-hm", "sp-hm"]
    assert all(row["packed"]["mean"] == 4 for row in result["rows"])  # boxes always fit
    assert "K=30" in format_ablation(result) and len(list(tmp_path.iterdir())) == 4  # a shard folder per setting
    assert result["reference"] == "K=20" and list(result["paired"]) == ["K=0", "K=10", "K=30"]
    assert all(diff["packed"] == {"mean": 0.0, "ci95": 0.0} for diff in result["paired"].values())
    assert "paired difference from K=20" in format_ablation(result)
    png = save_benchmark_png(tmp_path / "k.png", ablation_summary(result), "k", result["paired"], "K=20")
    assert png.stat().st_size > 0


def test_the_manager_keeps_its_working_resolution_at_other_box_resolutions():
    from packing_planner.learning.learned_sequence import LoadedManager

    manager = LoadedManager(ManagerNet(9, width=4), factor=4, bf16=False, path=Path("x"), resolution=200)
    assert [manager.factor_at(r) for r in (100, 200, 400)] == [2, 4, 8]  # 50 x 50 planes at each


def test_benchmark_shards_of_a_learned_method_carry_its_checkpoint_digest(labelled, tiny_checkpoint, tmp_path):
    from packing_planner.evaluation.benchmark import run_benchmark
    from packing_sim.mesh_cache import file_digest

    models, _, _ = labelled
    run_benchmark(CONFIG, models, "all", 1, 4, ["bbox-hm", "sp-hm"], 0, progress=False, out=tmp_path,
                  manager_checkpoint=tiny_checkpoint)
    names = sorted(p.name for p in tmp_path.glob("*/case*.json"))
    assert names == ["case0000-bbox-hm.json", f"case0000-sp-hm@{file_digest(tiny_checkpoint)[:12]}.json"]


def test_the_shipped_manager_checkpoint_loads_and_is_small():
    from packing_planner.learning.learned_sequence import load_manager
    from packing_planner.policies.methods import SEQUENCES

    shipped = SEQUENCES["sp"].shipped
    assert shipped.stat().st_size < 25e6
    manager = load_manager(shipped)
    assert manager.factor == 4 and manager.resolution == 200
