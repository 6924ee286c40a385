"""Start and stop the node suite again and again, idle and with a plan in flight; count clean stops.

A cycle is clean when every node exits 0 within `--limit` seconds of SIGINT, and (with a plan in
flight) the plan is answered "cancelled" before the nodes are gone. Writes a JSON summary.

    .venv/bin/python scripts/shutdown_cycles.py --idle 50 --busy 20 --json docs/results/shutdown_cycles.json
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import trimesh

ROOT = Path(__file__).resolve().parents[1]
SOURCES = [str(ROOT / "src" / package) for package in ("packing_sim", "packing_planner", "packing_msgs_py")]
sys.path[:0] = SOURCES

from packing_msgs.srv import PlanPacking  # noqa: E402

from packing_planner.ros.bringup import Bringup  # noqa: E402
from packing_planner.ros.client_tools import ClientSession, spec_request  # noqa: E402
from packing_sim.case_spec import CaseSpec  # noqa: E402

PARAMETERS = {"pool.sources": "[pybullet]", "pool.pybullet_random_urdfs": "0"}


def meshes(folder: Path) -> list[str]:
    shapes = {"brick.stl": (0.12, 0.08, 0.05), "slab.stl": (0.16, 0.10, 0.03), "cube.obj": (0.07, 0.07, 0.07)}
    for name, extents in shapes.items():
        trimesh.creation.box(extents=extents).export(folder / name)
    return [str(folder / name) for name in shapes]


def cycle(domain: int, mesh_paths: list[str], busy: bool, limit: float) -> dict:
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "PYTHONPATH": os.pathsep.join(SOURCES + [os.environ.get("PYTHONPATH", "")])}
    bringup = Bringup(parameters=PARAMETERS, env=env, stop_timeout=limit)
    bringup.start()
    bringup.wait_ready()
    answer: dict = {}
    with ClientSession(f"cycles_{os.getpid()}", domain_id=domain) as session:
        if busy:
            placed = threading.Event()
            session.subscribe("/packing/planned_placements", lambda _: placed.set())
            request = spec_request(PlanPacking, CaseSpec(mesh_paths=tuple(mesh_paths), items=40, seed=0))
            request.method = "bbox-hm"
            session.wait_for_service(PlanPacking, "/plan_packing", 30.0)
            future = session.client(PlanPacking, "/plan_packing").call_async(request)
            future.add_done_callback(lambda f: answer.update(message=f.result().message))
            placed.wait(120.0)
        start = time.monotonic()
        codes = bringup.stop()
        stop_s = time.monotonic() - start
        time.sleep(0.2)
    clean = set(codes.values()) == {0} and stop_s < limit and (not busy or "cancelled" in answer.get("message", ""))
    return {"busy": busy, "codes": codes, "stop_s": round(stop_s, 3), "answer": answer.get("message", ""),
            "clean": clean}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--idle", type=int, default=50)
    parser.add_argument("--busy", type=int, default=20)
    parser.add_argument("--limit", type=float, default=3.0, help="s a clean stop may take")
    parser.add_argument("--domain", type=int, default=150)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    results = []
    with tempfile.TemporaryDirectory() as folder:
        paths = meshes(Path(folder))
        for index, busy in enumerate([False] * args.idle + [True] * args.busy):
            results.append(cycle(args.domain, paths, busy, args.limit))
            print(f"cycle {index + 1}: {results[-1]}", flush=True)
    summary = {
        kind: {"cycles": len(rows), "clean": sum(r["clean"] for r in rows),
               "max_stop_s": max((r["stop_s"] for r in rows), default=0.0)}
        for kind, rows in (("idle", [r for r in results if not r["busy"]]),
                           ("plan_in_flight", [r for r in results if r["busy"]]))
    }
    print(json.dumps(summary, indent=2))
    if args.json:
        args.json.write_text(json.dumps({"summary": summary, "cycles": results}, indent=1))
    return 0 if all(r["clean"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
