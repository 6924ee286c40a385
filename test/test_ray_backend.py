"""`packing benchmark --backend ray` on a local Ray instance (2 CPUs): the same JSON and shards as
local worker processes, and a sweep that survives a killed Ray worker."""
from __future__ import annotations

import os
import signal
import subprocess
import threading
import time

import pytest
import trimesh

ray = pytest.importorskip("ray")

from packing_planner.evaluation.benchmark import run_benchmark  # noqa: E402
from packing_planner.evaluation.cases import load_set  # noqa: E402
from packing_planner.settings import PackingConfig  # noqa: E402

TIMINGS = {"latency_s", "episode_s", "heightmap_s"}
METHODS = ["bbox-hm", "random"]


@pytest.fixture(scope="module")
def ray_instance():
    """The local Ray instance the first ray benchmark starts (on this machine's 2 CPUs), shut down at the end."""
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ray-objects")
    for i, extents in enumerate([(0.10, 0.08, 0.05), (0.06, 0.06, 0.06), (0.14, 0.07, 0.04), (0.09, 0.09, 0.03)]):
        trimesh.creation.box(extents=extents).export(folder / f"box{i}.stl")
    return load_set(PackingConfig(), "all", folder, progress=False)[1]


def without_timings(result: dict) -> dict:
    return {method: [{k: v for k, v in case.items() if k not in TIMINGS} for case in row["cases"]]
            for method, row in result["methods"].items()}


def benchmark(models, backend: str, out, items: int = 8) -> dict:
    return run_benchmark(PackingConfig(), models, "all", cases=2, items=items, methods=METHODS, seed=3, workers=2,
                         progress=False, baseline="bbox-hm", out=out, backend=backend)


def test_a_ray_benchmark_gives_the_json_and_the_shards_of_local_processes(ray_instance, models, tmp_path):
    local = benchmark(models, "local", tmp_path / "local")
    on_ray = benchmark(models, "ray", tmp_path / "ray")
    assert without_timings(on_ray) == without_timings(local)
    local_shards = sorted(p.relative_to(tmp_path / "local") for p in (tmp_path / "local").rglob("*.json"))
    ray_shards = sorted(p.relative_to(tmp_path / "ray") for p in (tmp_path / "ray").rglob("*.json"))
    assert local_shards == ray_shards and len(ray_shards) == 4 + 1  # a shard per unit and the key
    # a sweep started on one backend finishes on the other: nothing is left to run
    assert without_timings(benchmark(models, "local", tmp_path / "ray")) == without_timings(on_ray)


def test_a_sweep_completes_when_a_ray_worker_is_killed(ray_instance, models, tmp_path):
    expected = without_timings(benchmark(models, "local", tmp_path / "local", items=16))
    killed: list[int] = []

    def kill_a_worker() -> None:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and not killed:
            listing = subprocess.run(["ps", "-eo", "pid,args"], capture_output=True, text=True).stdout
            busy = [int(line.split()[0]) for line in listing.splitlines() if "ray::_unit_task" in line]
            if busy:
                os.kill(busy[0], signal.SIGKILL)
                killed.append(busy[0])
            time.sleep(0.05)

    killer = threading.Thread(target=kill_a_worker)
    killer.start()
    result = benchmark(models, "ray", tmp_path / "ray", items=16)
    killer.join()
    assert killed, "no Ray worker was seen running a unit"
    assert without_timings(result) == expected


@pytest.mark.parametrize("teacher, visit", [("bbox+hm-check", None), ("bestfit+hm", "random")],
                         ids=["worker-labels", "visited-manager-labels"])
def test_ray_labelling_writes_the_shards_of_local_processes(ray_instance, models, tmp_path, teacher, visit):
    import numpy as np

    from packing_planner.learning.labelling import Visitor, run_labelling

    config = PackingConfig()
    visitor = Visitor.resolve(visit) if visit else None
    local = run_labelling(config, models, "all", cases=2, items=5, seed=1, teacher=teacher,
                          out=tmp_path / "local", workers=1, progress=False, visitor=visitor)
    on_ray = run_labelling(config, models, "all", cases=2, items=5, seed=1, teacher=teacher,
                           out=tmp_path / "ray", progress=False, backend="ray", visitor=visitor)
    assert on_ray["states"] == local["states"] > 0
    for case in range(2):
        name = f"case{case:04d}.npz"
        first = np.load(next((tmp_path / "local").rglob(name)))
        second = np.load(next((tmp_path / "ray").rglob(name)))
        assert sorted(first.files) == sorted(second.files)
        for key in first.files:
            assert np.array_equal(first[key], second[key]), key


def test_ray_stability_labelling_writes_the_shards_of_local_processes(ray_instance, models, tmp_path):
    import numpy as np

    from packing_planner.learning.stability_labels import run_stability_labelling

    kwargs = dict(set_name="all", cases=2, items=5, seed=1, method="bbox+hm", checks=2, factor=4, progress=False)
    local = run_stability_labelling(PackingConfig(), models, out=tmp_path / "local", **kwargs)
    on_ray = run_stability_labelling(PackingConfig(), models, out=tmp_path / "ray", backend="ray", **kwargs)
    assert {k: v for k, v in on_ray.items() if k != "folder"} == {k: v for k, v in local.items() if k != "folder"}
    assert local["labels"] > 0
    for case in range(2):
        name = f"case{case:04d}.npz"
        first, second = np.load(next((tmp_path / "local").rglob(name))), np.load(next((tmp_path / "ray").rglob(name)))
        assert sorted(first.files) == sorted(second.files)
        assert all(np.array_equal(first[key], second[key]) for key in first.files)
