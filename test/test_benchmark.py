"""The benchmark: statistics, table, JSON layout, workers, shards and resume, on a tiny generated object set."""
import json
import math
import multiprocessing
import os
import shutil
import signal
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor

import pytest
import trimesh

from conftest import ROOT
from packing_planner import cli
from packing_planner.evaluation import benchmark
from packing_planner.evaluation.benchmark import Unit, next_unit, run_benchmark
from packing_planner.evaluation.cases import load_set, prepare_case
from packing_planner.evaluation.render import save_benchmark_png
from packing_planner.evaluation.shards import ShardStore, shard_inputs
from packing_planner.evaluation.statistics import format_paired_table, format_table, mean_ci95, paired_differences
from packing_planner.cli import main
from packing_sim.config import BoxSpec
from packing_planner.settings import ObjectiveWeights, PackingConfig
from packing_sim.convex_decomposition import process_context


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


def test_ablation_cli_pairs_settings_with_the_reference_on_the_chosen_split(tiny_set, tmp_path, capsys):
    out = tmp_path / "intervals.json"
    assert main(["benchmark", "--objects", str(tiny_set), "--set", "all", "--cases", "1", "--items", "3",
                 "--methods", "bbox-hm", "--ablation", "intervals", "--split", "train", "--json", str(out),
                 "--workers", "1"]) == 0
    data = json.loads(out.read_text())
    assert data["split"] == "train" and data["reference"] == "roll/pitch pi/2, yaw pi/2"
    assert list(data["paired"]) == [row["setting"] for row in data["rows"][1:]]
    assert out.with_suffix(".png").stat().st_size > 10_000
    assert "paired difference from roll/pitch pi/2, yaw pi/2" in capsys.readouterr().out
    assert main(["benchmark", "--objects", str(tiny_set), "--methods", "bbox-hm", "--ablation", "k",
                 "--baseline", "bbox-hm"]) == 2
    assert "--baseline does not apply to --ablation" in capsys.readouterr().err


def test_benchmark_rejects_unknown_methods_before_working(tiny_set, capsys):
    assert main(["benchmark", "--objects", str(tiny_set), "--methods", "random,bbox-sp"]) == 2
    assert "unknown method 'bbox-sp'" in capsys.readouterr().err


def test_paired_differences_match_a_hand_computation():
    def row(method, case, packed, c, p, s, j):
        return {"method": method, "case": case, "packed": packed, "compactness": c, "pyramidality": p,
                "stability": s, "objective": j}

    rows = [
        row("base", 0, 10, 0.50, 0.60, 1.00, 0.70), row("new", 0, 12, 0.55, 0.60, 0.90, 0.71),
        row("base", 1, 11, 0.40, 0.50, 0.80, 0.60), row("new", 1, 11, 0.50, 0.70, 0.80, 0.66),
        row("base", 2, 9, 0.45, 0.55, 0.90, 0.65), row("new", 2, 10, 0.45, 0.65, 1.00, 0.68),
        row("other", 0, 10, 0.50, 0.60, 1.00, 0.70),  # ran on case 0 only: only that case is paired
    ]
    paired = paired_differences(rows, ["base", "new", "other"], "base")
    assert set(paired) == {"new", "other"}
    t975_2 = 4.302653  # t(0.975, 2)
    # packed differences 2, 0, 1: mean 1, s = 1
    assert paired["new"]["packed"]["mean"] == pytest.approx(1.0)
    assert paired["new"]["packed"]["ci95"] == pytest.approx(t975_2 / math.sqrt(3), rel=1e-5)
    # C differences .05, .10, 0: mean .05, s = .05
    assert paired["new"]["compactness"]["mean"] == pytest.approx(0.05)
    assert paired["new"]["compactness"]["ci95"] == pytest.approx(t975_2 * 0.05 / math.sqrt(3), rel=1e-5)
    # P differences 0, .2, .1: mean .1, s = .1
    assert paired["new"]["pyramidality"]["mean"] == pytest.approx(0.1)
    assert paired["new"]["pyramidality"]["ci95"] == pytest.approx(t975_2 * 0.1 / math.sqrt(3), rel=1e-5)
    # S differences -.1, 0, .1: mean 0, s = .1
    assert paired["new"]["stability"]["mean"] == pytest.approx(0.0, abs=1e-12)
    assert paired["new"]["stability"]["ci95"] == pytest.approx(t975_2 * 0.1 / math.sqrt(3), rel=1e-5)
    # J differences .01, .06, .03: mean .0333, s = .025166
    assert paired["new"]["objective"]["mean"] == pytest.approx(0.1 / 3)
    assert paired["new"]["objective"]["ci95"] == pytest.approx(t975_2 * 0.0251661 / math.sqrt(3), rel=1e-5)
    assert paired["other"]["packed"] == {"mean": 0.0, "ci95": 0.0}
    table = format_paired_table(paired, "base")
    assert "base" in table.splitlines()[0] and "+1.00 ± 2.48" in table


def test_benchmark_plot_adds_a_row_of_paired_differences(tmp_path):
    def png_size(path):
        header = path.read_bytes()[16:24]  # IHDR: width, height
        return int.from_bytes(header[:4], "big"), int.from_bytes(header[4:], "big")

    metric = {"mean": 0.5, "ci95": 0.1}
    summary = {m: {k: metric for k in ("compactness", "pyramidality", "stability", "packed", "latency_s")}
               for m in ("base", "new")}
    paired = {"new": {k: {"mean": 0.02, "ci95": 0.01}
                      for k in ("compactness", "pyramidality", "stability", "packed", "objective")}}
    plain = save_benchmark_png(tmp_path / "plain.png", summary, "t")
    with_paired = save_benchmark_png(tmp_path / "paired.png", summary, "t", paired, "base")
    width, height = png_size(plain)
    assert png_size(with_paired) == (width, 2 * height)


def test_benchmark_cli_reports_paired_differences_from_the_baseline(tiny_set, tmp_path, capsys):
    out = tmp_path / "bench.json"
    code = main(["benchmark", "--objects", str(tiny_set), "--set", "all", "--cases", "2", "--items", "3",
                 "--methods", "bbox-hm,random", "--baseline", "bbox-hm", "--json", str(out), "--workers", "1"])
    assert code == 0
    data = json.loads(out.read_text())
    assert set(data) == {"methods", "paired", "config"}
    assert set(data["paired"]) == {"random"}
    assert set(data["paired"]["random"]) == {"packed", "compactness", "pyramidality", "stability", "objective"}
    cases = {m: {c["case"]: c for c in data["methods"][m]["cases"]} for m in ("bbox-hm", "random")}
    packed_differences = [cases["random"][i]["packed"] - cases["bbox-hm"][i]["packed"] for i in (0, 1)]
    assert data["paired"]["random"]["packed"] == mean_ci95(packed_differences)
    assert data["config"]["baseline"] == "bbox-hm" and data["config"]["out"] is None
    assert "paired difference from bbox-hm" in capsys.readouterr().out


def test_benchmark_rejects_a_baseline_not_among_the_methods_before_working(tiny_set, monkeypatch, capsys):
    monkeypatch.setattr(cli, "_load", lambda *args: pytest.fail("objects were loaded before the check"))
    assert main(["benchmark", "--objects", str(tiny_set), "--methods", "random,bbox-hm", "--baseline", "packit"]) == 2
    assert "baseline 'packit' is not one of the methods (random, bbox-hm)" in capsys.readouterr().err


HANG_SCRIPT = """
import json, sys
import numpy as np
from packing_planner.evaluation.benchmark import run_benchmark
from packing_planner.evaluation.cases import load_set
from packing_planner.geometry.landing import landing_height_maps
from packing_planner.settings import PackingConfig

if __name__ == "__main__":
    box_heightmap = np.random.default_rng(0).uniform(0, 0.05, (60, 60)).astype(np.float32)
    landing_height_maps(box_heightmap, [np.zeros((5, 5)), np.zeros((3, 7))])  # this process's pool now runs
    config = PackingConfig()
    _pool, models = load_set(config, "all", sys.argv[1], progress=False)
    # random-legal is the placement that computes landing maps on landing's thread pool
    result = run_benchmark(config, models, "all", cases=2, items=3, methods=["random+random-legal"], seed=0,
                           workers=2, progress=False)
    print(json.dumps([c["placements"] for c in result["methods"]["random+random-legal"]["cases"]]))
"""


def test_benchmark_workers_answer_after_the_parent_computed_landing_maps(tiny_set, tmp_path):
    script = tmp_path / "bench_after_landing.py"
    script.write_text(HANG_SCRIPT)
    source_paths = [str(ROOT / "src" / package) for package in ("packing_sim", "packing_planner", "packing_msgs_py")]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(source_paths)}
    process = subprocess.Popen([sys.executable, str(script), str(tiny_set)], env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        stdout, stderr = process.communicate(timeout=240)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.communicate()
        pytest.fail("the benchmark hung: its workers never answered after the parent used the landing pool")
    assert process.returncode == 0, stderr
    assert json.loads(stdout.splitlines()[-1]) == [3, 3]  # three small boxes always fit


@pytest.fixture(scope="module")
def tiny_models(tiny_set):
    return load_set(PackingConfig(), "all", tiny_set, progress=False)[1]


def tiny_run(models, out, **changes):
    arguments = {"cases": 2, "items": 3, "methods": ["bbox-hm", "random"], "seed": 7, "baseline": "bbox-hm"}
    arguments.update(changes)
    return run_benchmark(PackingConfig(), models, "all", workers=1, progress=False, out=out, **arguments)


@pytest.fixture(scope="module")
def sharded_run(tiny_models, tmp_path_factory):
    """A finished tiny run's shard folder and JSON text."""
    out = tmp_path_factory.mktemp("shards")
    return out, json.dumps(tiny_run(tiny_models, out), indent=2)


@pytest.fixture
def submitted(monkeypatch):
    """The units the benchmark hands to its process pool, in order."""
    units = []

    class CountingPool(ProcessPoolExecutor):
        def submit(self, fn, /, *args, **kwargs):
            units.append(args[0])
            return super().submit(fn, *args, **kwargs)

    monkeypatch.setattr(benchmark, "ProcessPoolExecutor", CountingPool)
    return units


@pytest.fixture
def prepared_seeds(monkeypatch):
    """The case seeds the benchmark prepares (draw + convex decompositions)."""
    seeds = []

    def counting_prepare_case(config, models, items, seed, **kwargs):
        seeds.append(seed)
        return prepare_case(config, models, items, seed, **kwargs)

    monkeypatch.setattr(benchmark, "prepare_case", counting_prepare_case)
    return seeds


def shard_times(folder):
    return {path.name: path.stat().st_mtime_ns for path in folder.rglob("case*.json")}


def test_a_sharded_run_writes_one_shard_per_unit_and_nothing_else(sharded_run):
    out, text = sharded_run
    result = json.loads(text)
    key = result["config"]["shard_key"]
    assert [p.name for p in out.iterdir()] == [key]
    assert sorted(p.name for p in (out / key).iterdir()) == [
        "case0000-bbox-hm.json", "case0000-random.json", "case0001-bbox-hm.json", "case0001-random.json", "key.json"
    ]
    assert result["config"]["out"] == str(out) and set(result["paired"]) == {"random"}


def test_a_rerun_runs_no_unit_and_gives_identical_json(sharded_run, tiny_models, submitted, prepared_seeds):
    out, text = sharded_run
    before = shard_times(out)
    assert json.dumps(tiny_run(tiny_models, out), indent=2) == text
    assert submitted == [] and prepared_seeds == []
    assert shard_times(out) == before


def test_a_deleted_shard_is_the_only_unit_run_again(sharded_run, tiny_models, tmp_path, submitted, prepared_seeds):
    out = tmp_path / "shards"
    shutil.copytree(sharded_run[0], out)
    first = json.loads(sharded_run[1])
    (deleted,) = out.glob("*/case0001-random.json")
    deleted.unlink()
    kept = shard_times(out)
    result = tiny_run(tiny_models, out)
    assert submitted == [Unit(1, 8, "random")] and prepared_seeds == [8]
    assert deleted.exists() and {k: v for k, v in shard_times(out).items() if k in kept} == kept
    assert result["methods"]["bbox-hm"] == first["methods"]["bbox-hm"]
    rerun, before = result["methods"]["random"]["cases"], first["methods"]["random"]["cases"]
    assert rerun[0] == before[0]
    timings = {"latency_s", "episode_s", "heightmap_s"}
    assert {k: v for k, v in rerun[1].items() if k not in timings} == {
        k: v for k, v in before[1].items() if k not in timings
    }


def test_other_arguments_never_reuse_shards(sharded_run, tiny_models, tiny_set, tmp_path, submitted):
    config = PackingConfig()

    def key(config=config, models=tiny_models, set_name="all", items=3, seed=7, split="test"):
        return ShardStore(tmp_path / "keys", shard_inputs(config, models, set_name, items, seed, split)).key

    copied = shutil.copytree(tiny_set, tmp_path / "copied-objects")
    box = config.box
    keys = [
        key(),
        key(config=config.replace(box=BoxSpec(box.length, box.width, box.height, 100))),
        key(config=config.replace(objective=ObjectiveWeights(1.0, 0.0, 0.0))),
        key(set_name="easy"),
        key(items=4),
        key(seed=8),
        key(split="train"),
        key(models=tiny_models[:1]),
        key(models=load_set(config, "all", copied, progress=False)[1]),
    ]
    assert len(set(keys)) == len(keys)
    assert "split" not in shard_inputs(config, tiny_models, "all", 3, 7)  # test shards keep their earlier keys
    out = tmp_path / "shards"
    shutil.copytree(sharded_run[0], out)
    tiny_run(tiny_models, out, items=2)
    assert len(submitted) == 4 and len(list(out.iterdir())) == 2


def test_a_free_worker_gets_its_previous_case_then_an_idle_case_then_the_longest_queue():
    waiting = [Unit(case, case, method) for case in (1, 2, 3) for method in ("a", "b")] + [Unit(3, 3, "c")]
    assert next_unit(waiting, previous_case=2, busy_cases={1, 3}) == Unit(2, 2, "a")
    assert next_unit(waiting, previous_case=0, busy_cases={1, 3}) == Unit(2, 2, "a")
    assert next_unit(waiting, previous_case=0, busy_cases={1, 2, 3}) == Unit(3, 3, "a")
    assert next_unit(waiting, previous_case=None, busy_cases=set()) == Unit(1, 1, "a")


def test_a_file_given_as_shard_folder_is_refused(tiny_set, tmp_path, capsys):
    not_a_folder = tmp_path / "results.json"
    not_a_folder.write_text("{}")
    assert main(["benchmark", "--objects", str(tiny_set), "--set", "all", "--methods", "random",
                 "--out", str(not_a_folder), "--json", str(tmp_path / "b.json")]) == 2
    assert "is a file; give --out a folder" in capsys.readouterr().err


def test_benchmark_workers_import_the_callers_code_not_an_installed_copy():
    """conftest puts this checkout's src/ first on sys.path; a worker must use the same modules."""
    import packing_sim

    process_context()  # as mesh analysis does before a benchmark: a fork server preloading packing_sim
    context = multiprocessing.get_context(benchmark.WORKER_START_METHOD)
    with ProcessPoolExecutor(1, mp_context=context) as pool:
        worker_file = pool.submit(eval, "__import__('packing_sim').__file__").result(timeout=120)
    assert worker_file == packing_sim.__file__


def test_a_run_on_the_training_stream_says_so_and_an_unknown_split_is_refused(tiny_models, sharded_run):
    result = tiny_run(tiny_models, None, split="train", methods=["bbox-hm"], baseline=None)
    assert result["config"]["split"] == "train"
    first = json.loads(sharded_run[1])
    assert first["config"]["split"] == "test"
    with pytest.raises(ValueError, match="unknown split"):
        tiny_run(tiny_models, None, split="validation", methods=["bbox-hm"], baseline=None)


def test_rows_name_their_machine_and_rows_from_two_machines_are_flagged(sharded_run, tiny_models, tmp_path, caplog):
    from packing_planner.evaluation.machine import machine_signature

    first = json.loads(sharded_run[1])
    assert first["config"]["machines"] == [machine_signature()]
    assert all(case["machine"] == machine_signature() for case in first["methods"]["bbox-hm"]["cases"])
    out = tmp_path / "shards"
    shutil.copytree(sharded_run[0], out)
    shard = next(out.glob("*/case0000-random.json"))
    row = json.loads(shard.read_text())
    shard.write_text(json.dumps({**row, "machine": "another CPU"}))
    with caplog.at_level("WARNING"):
        result = tiny_run(tiny_models, out)
    assert result["config"]["machines"] == sorted(["another CPU", machine_signature()])
    assert "2 machines" in caplog.text


def _run_json(path, seed, methods):
    """A benchmark JSON of two hard cases with the given {method: [(packed, objective), ...]}."""
    rows = {m: [{"method": m, "case": case, "seed": seed, "packed": packed, "objective": objective,
                 "compactness": 0.3, "pyramidality": 0.4, "stability": 0.5, "latency_s": 0.1}
                for case, (packed, objective) in enumerate(values)] for m, values in methods.items()}
    config = {"set": "hard", "seed": seed, "items": 50, "split": "test", "machines": ["m"], "shard_key": "k"}
    path.write_text(json.dumps({"methods": {m: {"cases": r} for m, r in rows.items()}, "config": config}))
    return path


def test_merging_benchmarks_pairs_runs_of_the_same_cases_and_renames_methods(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("merge", ROOT / "scripts" / "merge_benchmarks.py")
    merge = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(merge)
    old = _run_json(tmp_path / "old.json", 0, {"sp-pp": [(30, 0.5), (32, 0.6)], "random+hm": [(29, 0.4), (30, 0.5)]})
    new = _run_json(tmp_path / "new.json", 0, {"sp-pp": [(33, 0.55), (35, 0.6)]})
    result = merge.merge([f"{new}:sp-pp", f"{old}:sp-pp=sp-pp@old", f"{old}:random+hm"], "random+hm")
    assert list(result["methods"]) == ["sp-pp", "sp-pp@old", "random+hm"]
    assert result["paired"]["sp-pp"]["packed"]["mean"] == pytest.approx(4.5)
    assert result["paired"]["sp-pp@old"]["objective"]["mean"] == pytest.approx(0.1)
    assert [s["file"] for s in result["config"]["merged_from"]] == [str(new), str(old), str(old)]
    other_cases = _run_json(tmp_path / "seed1.json", 1, {"sp-pp": [(33, 0.55), (35, 0.6)]})
    with pytest.raises(SystemExit, match="not the same cases"):
        merge.merge([f"{old}:random+hm", f"{other_cases}:sp-pp"], "random+hm")
    with pytest.raises(SystemExit, match="same method name"):
        merge.merge([f"{old}:sp-pp", f"{new}:sp-pp"], "sp-pp")
