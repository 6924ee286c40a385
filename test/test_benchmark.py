"""The benchmark: statistics, table, JSON layout, on a tiny generated object set."""
import json
import math

import pytest
import trimesh

from packing_planner.evaluation.benchmark import format_table, mean_ci95, run_benchmark
from packing_planner.evaluation.cases import load_set
from packing_planner.cli import main
from packing_sim.config import PackingConfig


def test_mean_and_95_percent_t_interval():
    stats = mean_ci95([1.0, 2.0, 3.0, 4.0])
    assert stats["mean"] == 2.5
    # t(0.975, 3) = 3.1824, s = 1.2910, n = 4
    assert stats["ci95"] == pytest.approx(3.18245 * 1.29099 / 2, rel=1e-4)
    assert mean_ci95([7.0]) == {"mean": 7.0, "ci95": 0.0}
    assert math.isnan(mean_ci95([])["mean"])


@pytest.fixture(scope="module")
def tiny_set(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bench-objects")
    for i, extents in enumerate([(0.10, 0.08, 0.05), (0.06, 0.06, 0.06), (0.14, 0.07, 0.04)]):
        trimesh.creation.box(extents=extents).export(folder / f"box{i}.stl")
    return folder


def test_benchmark_json_has_every_method_metric_and_case(tiny_set):
    config = PackingConfig()
    _pool, models = load_set(config, "all", tiny_set, progress=False)
    result = run_benchmark(config, models, "all", cases=2, items=5, methods=["random", "bbox-hm"], seed=4,
                           workers=1, progress=False)
    assert set(result["methods"]) == {"random", "bbox-hm"}
    assert all(c["packed"] == 5 for c in result["methods"]["bbox-hm"]["cases"])  # five small boxes always fit
    # Random does not check the lid: an object it would stack over the lid is left out, none is lost
    assert all(c["packed"] + c["skipped"] == 5 for c in result["methods"]["random"]["cases"])
    for row in result["methods"].values():
        for key in ("compactness", "pyramidality", "stability", "packed", "latency_s"):
            assert set(row[key]) == {"mean", "ci95"}
        assert [c["case"] for c in row["cases"]] == [0, 1]
        assert [c["seed"] for c in row["cases"]] == [4, 5]
    assert result["config"]["items"] == 5 and result["config"]["packing"]["box"]["resolution"] == 200
    table = format_table(result["methods"])
    assert table.splitlines()[0].split()[:2] == ["method", "C"] and "bbox-hm" in table


def test_benchmark_cli_writes_json_and_plot(tiny_set, tmp_path, capsys):
    out = tmp_path / "bench.json"
    code = main(["benchmark", "--objects", str(tiny_set), "--set", "all", "--cases", "1", "--items", "4",
                 "--methods", "packit,stable-hm", "--json", str(out), "--workers", "1"])
    assert code == 0
    data = json.loads(out.read_text())
    assert set(data["methods"]) == {"packit", "stable-hm"}
    assert out.with_suffix(".png").stat().st_size > 10_000
    assert "stable-hm" in capsys.readouterr().out


def test_benchmark_rejects_unknown_methods_before_working(tiny_set, capsys):
    assert main(["benchmark", "--objects", str(tiny_set), "--methods", "random,bbox-pp"]) == 2
    assert "unknown method 'bbox-pp'" in capsys.readouterr().err
