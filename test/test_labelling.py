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

    monkeypatch.setattr(labelling, "_label_case", lambda *a: pytest.fail("a finished case was labelled again"))
    again = run_labelling(CONFIG, boxes, "all", cases=2, items=4, seed=3, teacher="bbox+hm-settled",
                          out=tmp_path, workers=1, progress=False)
    assert again == summary


def test_a_method_that_tries_nothing_in_physics_is_no_teacher():
    check_teacher("volume+hm-check")
    check_teacher("bestfit+hm")  # a sequence teacher: manager labels
    with pytest.raises(ValueError, match="is no teacher"):
        check_teacher("bbox-hm")
