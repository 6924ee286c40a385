"""How packing_planner's modules import each other: one way through the layers, and never torch."""
from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

from conftest import ROOT

PACKAGE = ROOT / "src" / "packing_planner" / "packing_planner"
LAYERS = ("settings", "geometry", "policies", "evaluation", "learning", "ros", "cli")  # each may import only from itself and those before


def _room(parts: tuple[str, ...], where: str) -> int:
    """Layer index of a module path inside packing_planner (parts after the package name)."""
    room = parts[0].removesuffix(".py")
    if room not in LAYERS:
        raise AssertionError(f"{where}: packing_planner.{room} is in no layer; add it to LAYERS in {__file__}")
    return LAYERS.index(room)


def _imported_modules(tree: ast.AST, package: list[str]) -> list[tuple[int, list[str]]]:
    """(line, dotted name split) of every module an AST imports, relative imports resolved."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name.split(".")) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            module = base + (node.module.split(".") if node.module else [])
            if module == ["packing_planner"]:  # from packing_planner import policies, ...
                found += [(node.lineno, module + [alias.name]) for alias in node.names]
            else:
                found.append((node.lineno, module))
    return found


def layer_violations(package_dir: Path) -> list[str]:
    """'file:line imports module' for every import that goes against LAYERS."""
    problems = []
    for path in sorted(package_dir.rglob("*.py")):
        parts = path.relative_to(package_dir).parts
        if parts == ("__init__.py",):
            continue
        where = f"packing_planner/{'/'.join(parts)}"
        own = _room(parts, where)
        package = ["packing_planner", *parts[:-1]]
        for line, module in _imported_modules(ast.parse(path.read_text(), str(path)), package):
            if module[0] == "packing_planner" and len(module) > 1 and _room(tuple(module[1:]), where) > own:
                problems.append(f"{where}:{line} imports {'.'.join(module)}")
    return problems


def test_imports_run_one_way_through_the_layers():
    assert layer_violations(PACKAGE) == []


def test_the_layer_check_finds_an_upward_import(tmp_path):
    (tmp_path / "geometry").mkdir()
    (tmp_path / "geometry" / "bad.py").write_text(
        "def f():\n    from packing_planner.policies.base import PlacementChoice\n"
    )
    (tmp_path / "ros").mkdir()
    (tmp_path / "ros" / "fine.py").write_text("from ..evaluation import episode\nfrom packing_planner import cli\n")
    assert layer_violations(tmp_path) == [
        "packing_planner/geometry/bad.py:2 imports packing_planner.policies.base",
        "packing_planner/ros/fine.py:2 imports packing_planner.cli",
    ]


NO_TORCH_SCRIPT = """
import importlib.abc, json, sys, tempfile

attempts = []


class TorchSpy(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] == "torch":
            attempts.append(name)
        return None


sys.meta_path.insert(0, TorchSpy())
import packing_planner.cli
import packing_planner.evaluation.episode
import packing_planner.evaluation.planning
import packing_planner.policies.methods

from conftest import AnalyticSimulator, RecordingPolicy, shape_case
from packing_msgs_py.plan import PackingPlan
from packing_planner.evaluation.episode import PolicyPlacer, case_heightmaps, run_episode
from packing_planner.policies.methods import make_method
from packing_planner.settings import PackingConfig

config = PackingConfig()
packed = {}
with tempfile.TemporaryDirectory() as folder:
    case = shape_case(folder, items=3)
    heightmaps, _ = case_heightmaps(case, config)
    for method in ("stable-hm", "random"):
        sequence, policy = make_method(method, config, seed=1)
        recorder = RecordingPolicy(policy)
        plan = PackingPlan(method, "shapes", 1, len(case))
        simulator = AnalyticSimulator(recorder, config.box.shape)
        run_episode(case, sequence, PolicyPlacer(recorder, heightmaps, config.box.pixel_size), simulator, config, plan)
        packed[method] = plan.metrics.packed
loaded = sorted(name for name in sys.modules if name.split(".")[0] == "torch")
print(json.dumps({"attempts": attempts, "loaded": loaded, "packed": packed}))
"""


def test_the_engine_and_the_heuristics_never_import_torch(tmp_path):
    source = [str(ROOT / "src" / package) for package in ("packing_sim", "packing_planner", "packing_msgs_py")]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([*source, str(ROOT / "test")]),
           "PACKING_CACHE_DIR": str(tmp_path / "cache")}
    done = subprocess.run([sys.executable, "-c", NO_TORCH_SCRIPT], env=env, capture_output=True, text=True,
                          timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["attempts"] == [] and result["loaded"] == []
    assert result["packed"]["stable-hm"] >= 1 and result["packed"]["random"] >= 1
