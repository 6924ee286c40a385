"""Teacher-labelled states: one shard per training case, the teacher's choice highest, resumable."""
import numpy as np
import pytest
from conftest import box_models
from packing_planner.learning.labelling import check_teacher, run_labelling
from packing_planner.settings import HeuristicConfig, PackingConfig

CONFIG = PackingConfig(heuristics=HeuristicConfig(teacher_candidates=3))


@pytest.fixture(scope="module")
def boxes(tmp_path_factory):
    return box_models(tmp_path_factory.mktemp("label-objects"), CONFIG)


def test_labelling_writes_a_shard_per_case_and_a_rerun_labels_nothing(boxes, tmp_path, monkeypatch):
    summary = run_labelling(CONFIG, boxes, "all", cases=2, items=4, seed=3, teacher="bbox+hm-settled",
                            out=tmp_path, workers=1, progress=False)
    shards = sorted((tmp_path / summary["folder"].split("/")[-1]).glob("case*.npz"))
    assert [p.name for p in shards] == ["case0000.npz", "case0001.npz"]
    assert summary["states"] == 8  # four small boxes always fit: one state per placement
    data = np.load(shards[0])
    assert data["box_heightmap"].shape == (4, *CONFIG.box.shape) and data["box_heightmap"].dtype == np.float16
    assert np.all(data["box_heightmap"][0] == 0)  # the first decision sees the empty box
    assert set(data["object_name"]) <= {m.name for m in boxes}
    tried = data["score"] > -np.inf
    assert np.all(tried.sum(axis=1) >= 1) and np.all(tried.sum(axis=1) <= 3)
    assert np.all(data["orientation_index"][tried] >= 0) and np.all(data["orientation_index"][~tried] == -1)
    assert data["reward"].shape == (4, 4) and np.all(data["reward"][:, 2] == 1.0)  # every box settled stable
    assert int(data["case_seed"]) == 3

    import packing_planner.learning.labelling as labelling

    monkeypatch.setattr(labelling, "prepare_case", lambda *a, **k: pytest.fail("a finished case was labelled again"))
    again = run_labelling(CONFIG, boxes, "all", cases=2, items=4, seed=3, teacher="bbox+hm-settled",
                          out=tmp_path, workers=1, progress=False)
    assert again == summary


@pytest.mark.parametrize("teacher", ["bbox+hm-contact", "bbox+hm-j"])
def test_a_geometric_teacher_labels_its_ranking_over_hms_first_candidates(boxes, tmp_path, teacher):
    config = PackingConfig(heuristics=HeuristicConfig(contact_candidates=5, objective_candidates=5))
    summary = run_labelling(config, boxes, "all", cases=1, items=4, seed=3, teacher=teacher,
                            out=tmp_path, workers=1, progress=False)
    data = np.load(next((tmp_path / summary["folder"].split("/")[-1]).glob("case*.npz")))
    scored = np.isfinite(data["score"])
    assert summary["states"] == 4 and np.all(scored.sum(axis=1) == 5)  # HM's first 5, no physics trials
    assert np.all(data["taken"] == np.argmax(np.where(scored, data["score"], -np.inf), axis=1))


def test_a_visiting_placement_places_while_the_teacher_ranks_its_candidates(boxes, tmp_path):
    from packing_planner.learning.label_shards import shard_paths
    from packing_planner.learning.labelling import Visitor

    config = PackingConfig(heuristics=HeuristicConfig(contact_candidates=5))
    kwargs = dict(set_name="all", cases=1, items=4, seed=3, teacher="bbox+hm-contact", workers=1, progress=False)
    own = run_labelling(config, boxes, out=tmp_path / "own", **kwargs)
    visitor = Visitor.resolve("random-legal", role="placement")
    visited = run_labelling(config, boxes, out=tmp_path / "visited", visitor=visitor, **kwargs)
    assert visited["visit"] == "random-legal" and visited["states"] == own["states"] == 4
    mine, theirs = np.load(shard_paths(own["folder"])[0]), np.load(shard_paths(visited["folder"])[0])
    assert np.array_equal(mine["score"][0], theirs["score"][0])  # the empty box: the teacher's own ranking
    assert np.all(np.isfinite(theirs["score"]).sum(axis=1) == 5)  # every visited state ranked by the teacher
    assert not np.array_equal(mine["box_heightmap"], theirs["box_heightmap"])  # the visitor, not the teacher, placed
    key = (shard_paths(visited["folder"])[0].parent / "key.json").read_text()
    assert '"visit_placement": "random-legal"' in key


def test_a_visited_state_the_teacher_cannot_rank_keeps_the_visitors_placement_without_a_label():
    from types import SimpleNamespace

    from packing_planner.learning.labelling import VisitedPlacement
    from packing_planner.policies.base import PlacementChoice

    choice = PlacementChoice(heightmaps=None, row=3, col=4, z=0.0, score=1.0, candidates="the visitor's own")
    teacher = SimpleNamespace(choose=lambda box, maps: None)
    visitor = SimpleNamespace(name="pp", choose=lambda box, maps: choice)
    placed = VisitedPlacement(teacher, visitor).choose(None, [])
    assert (placed.row, placed.col, placed.candidates) == (3, 4, None)  # placed as the visitor chose, no label


def test_a_visiting_placement_needs_a_placement_teacher_that_ranks_without_physics():
    from packing_planner.learning.labelling import Visitor

    visitor = Visitor.resolve("random-legal", role="placement")
    check_teacher("bbox+hm-contact", visitor)
    with pytest.raises(ValueError, match="ranks without physics"):
        check_teacher("bbox+hm-check", visitor)
    with pytest.raises(ValueError, match="needs a placement teacher"):
        check_teacher("bestfit+hm", visitor)


def test_a_method_that_keeps_no_candidate_scores_is_no_teacher():
    check_teacher("volume+hm-check")
    check_teacher("bestfit+hm")  # a sequence teacher: manager labels
    check_teacher("bbox+hm-contact")  # a geometric placement teacher: its contact scores are the labels
    check_teacher("bbox+hm-j")  # another: its value losses over HM's first candidates
    with pytest.raises(ValueError, match="is no teacher"):
        check_teacher("bbox-hm")


def test_labels_of_the_other_kind_are_refused_naming_the_shard(boxes, tmp_path):
    from packing_planner.learning.label_shards import LabelDataError, label_kind, shard_paths
    from packing_planner.learning.manager_data import LabelledSequenceStates
    from packing_planner.learning.worker_data import LabelledStates

    worker = run_labelling(CONFIG, boxes, "all", cases=1, items=3, seed=5, teacher="bbox+hm-check",
                           out=tmp_path / "worker", workers=1, progress=False)
    manager = run_labelling(CONFIG, boxes, "all", cases=1, items=3, seed=5, teacher="bestfit+hm",
                            out=tmp_path / "manager", workers=1, progress=False)
    worker_shards, manager_shards = shard_paths(worker["folder"]), shard_paths(manager["folder"])
    assert label_kind(dict(np.load(worker_shards[0]))) == "worker"
    assert label_kind(dict(np.load(manager_shards[0]))) == "manager"
    with pytest.raises(LabelDataError, match=r"case0000.npz holds manager labels, not worker labels"):
        LabelledStates(manager_shards, CONFIG, boxes, 2, 0.002)
    with pytest.raises(LabelDataError, match=r"case0000.npz holds worker labels, not manager labels"):
        LabelledSequenceStates(worker_shards, CONFIG, boxes, 4, 0.05)
    assert len(LabelledStates(worker_shards, CONFIG, boxes, 2, 0.002)) == 3


def test_the_physics_sequence_teacher_labels_in_the_simulator_and_packs_its_best_scored_object(boxes, tmp_path):
    from packing_planner.learning.label_shards import shard_paths
    from packing_planner.policies.methods import SEQUENCES, node_sequences

    assert "bestfit-check" in SEQUENCES and "bestfit-check" not in node_sequences()
    check_teacher("bestfit-check+hm")  # a sequence teacher: manager labels
    summary = run_labelling(CONFIG, boxes, "all", cases=1, items=4, seed=5, teacher="bestfit-check+hm",
                            out=tmp_path, workers=1, progress=False)
    data = np.load(shard_paths(summary["folder"])[0])
    assert summary["states"] == len(data["chosen"]) > 0
    assert np.array_equal(np.argmax(data["score"], axis=1), data["chosen"])  # what it packed is its best


@pytest.mark.parametrize("arguments, message", [
    (["--worker-checkpoint", "w.pt"], "give --visit-placement too"),
    (["--visit", "random", "--visit-placement", "random-legal"], "give one visiting policy"),
    (["--visit-placement", "pp", "--worker-checkpoint", "missing.pt"], "missing.pt not found"),
    (["--visit-placement", "random-legal", "--teacher", "bbox+hm-check"], "ranks without physics"),
])
def test_label_refuses_a_visiting_placement_it_cannot_use_before_any_work(arguments, message, monkeypatch, capsys):
    from packing_planner import cli

    monkeypatch.setattr(cli, "_load", lambda *args: pytest.fail("objects were loaded before the check"))
    teacher = [] if "--teacher" in arguments else ["--teacher", "bbox+hm-contact"]
    assert cli.main(["label", *teacher, *arguments]) == 2
    assert message in capsys.readouterr().err
