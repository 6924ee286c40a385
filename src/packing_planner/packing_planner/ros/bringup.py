"""`packing bringup`: start sim_node, worker_node and manager_node as supervised processes.

Each node runs as `python -m <module> --ros-args ...` with this interpreter, so
the nodes import the same packages as the caller. The environment gets
AMENT_PREFIX_PATH=<this prefix> and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
unless they are set. `Bringup.wait_ready` waits until every node's services
answer discovery; a node that exits is reported with its exit code and last
stderr lines, and then the others are stopped. Stopping escalates SIGINT ->
SIGTERM -> SIGKILL, waiting `stop_timeout` seconds between steps. Children
are started in their own session (a terminal's Ctrl-C reaches only the
supervisor, which stops them in order) and get SIGTERM if the supervisor dies.
"""
from __future__ import annotations

import collections
import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence, TextIO

STDERR_TAIL_LINES = 30
PR_SET_PDEATHSIG = 1  # prctl option: signal the child when its parent thread dies (Linux)


@dataclass(frozen=True)
class NodeSpec:
    """One node of the suite: its name, module and the services that show it is up."""

    name: str
    module: str
    services: tuple[str, ...]


NODES = (
    NodeSpec("sim_node", "packing_sim.sim_node", ("/packing/reset_scene", "/packing/apply_placement")),
    NodeSpec("worker_node", "packing_planner.ros.worker_node", ("/packing/plan_placement",)),
    NodeSpec("manager_node", "packing_planner.ros.manager_node", ("/plan_packing", "/packing/select_object")),
)
SERVICE_TYPES = {
    "/packing/reset_scene": "ResetScene",
    "/packing/apply_placement": "ApplyPlacement",
    "/packing/plan_placement": "PlanPlacement",
    "/plan_packing": "PlanPacking",
    "/packing/select_object": "SelectObject",
}


class BringupError(RuntimeError):
    """A node did not start, or died; the text names it and quotes its last stderr lines."""


@dataclass
class NodeProcess:
    """A running node and the tail of its stderr."""

    spec: NodeSpec
    process: subprocess.Popen
    stderr_tail: collections.deque = field(default_factory=lambda: collections.deque(maxlen=STDERR_TAIL_LINES))

    @property
    def pid(self) -> int:
        return self.process.pid

    def exit_report(self) -> str:
        tail = "\n".join(f"    {line}" for line in self.stderr_tail) or "    (no stderr output)"
        code = self.process.returncode
        return f"{self.spec.name} (pid {self.pid}) exited with code {code}; last stderr lines:\n{tail}"


def node_environment(base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment for the nodes: AMENT_PREFIX_PATH and loopback discovery unless set."""
    env = dict(os.environ if base is None else base)
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def node_arguments(config_file: str | None, parameters: dict[str, str]) -> list[str]:
    """`--ros-args` of one node: config_file and `-p name:=value` overrides (undeclared ones are ignored)."""
    args = ["--ros-args"]
    if config_file:
        args += ["-p", f"config_file:={Path(config_file).resolve()}"]
    for name, value in parameters.items():
        args += ["-p", f"{name}:={value}"]
    return args


def _parent_death_signal():
    """A preexec_fn that makes the child get SIGTERM when the supervisor's thread dies (Linux), or None.

    The libc lookup happens here, in the parent: the forked child only makes the call.
    """
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    return lambda: prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


class Bringup:
    """The three nodes as child processes (a context manager: stops them on exit)."""

    def __init__(
        self,
        config_file: str | None = None,
        parameters: dict[str, str] | None = None,
        env: dict[str, str] | None = None,
        echo: TextIO | None = None,
        stop_timeout: float = 5.0,
        nodes: Sequence[NodeSpec] = NODES,
    ) -> None:
        self.config_file = config_file
        self.parameters = dict(parameters or {})
        self.env = node_environment(env)
        self.echo = echo  # where to copy the nodes' stderr lines (prefixed with the node name)
        self.stop_timeout = stop_timeout
        self.nodes = tuple(nodes)
        self.processes: dict[str, NodeProcess] = {}

    def __enter__(self) -> Bringup:
        self.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    def start(self) -> None:
        """Start every node (returns at once; see wait_ready)."""
        preexec_fn = _parent_death_signal()
        for node in self.nodes:
            command = [sys.executable, "-m", node.module, *node_arguments(self.config_file, self.parameters)]
            process = subprocess.Popen(
                command, env=self.env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                text=True, errors="replace", start_new_session=True, preexec_fn=preexec_fn,
            )
            running = NodeProcess(node, process)
            self.processes[node.name] = running
            threading.Thread(target=self._read_stderr, args=(running,), daemon=True).start()

    def _read_stderr(self, running: NodeProcess) -> None:
        for line in running.process.stderr:
            line = line.rstrip("\n")
            running.stderr_tail.append(line)
            if self.echo is not None:
                print(f"[{running.spec.name}] {line}", file=self.echo, flush=True)

    def pids(self) -> dict[str, int]:
        return {name: running.pid for name, running in self.processes.items()}

    def exited(self) -> NodeProcess | None:
        """The first node that has exited, if any."""
        for running in self.processes.values():
            if running.process.poll() is not None:
                return running
        return None

    def wait_ready(self, timeout: float = 120.0) -> dict[str, float]:
        """Seconds from now until each service was discovered; BringupError if a node dies or times out."""
        import rclpy
        from packing_msgs import srv

        context = rclpy.Context()
        rclpy.init(context=context, domain_id=_domain_id(self.env))  # not the default context: no signal handlers
        node = rclpy.create_node(f"bringup_probe_{os.getpid()}", context=context)
        start = time.monotonic()
        try:
            clients = {
                name: node.create_client(getattr(srv, SERVICE_TYPES[name]), name)
                for spec in self.nodes for name in spec.services
            }
            ready: dict[str, float] = {}
            while len(ready) < len(clients):
                dead = self.exited()
                if dead is not None:
                    time.sleep(0.2)  # let the stderr reader catch the last lines
                    raise BringupError(dead.exit_report())
                for name, client in clients.items():
                    if name not in ready and client.service_is_ready():
                        ready[name] = time.monotonic() - start
                if time.monotonic() - start > timeout:
                    missing = sorted(set(clients) - set(ready))
                    raise BringupError(f"services {missing} did not come up within {timeout:g} s")
                time.sleep(0.05)
            return ready
        finally:
            node.destroy_node()
            rclpy.try_shutdown(context=context)

    def stop(self) -> dict[str, int | None]:
        """Stop all nodes: SIGINT, then SIGTERM, then SIGKILL; their exit codes."""
        running = [p.process for p in self.processes.values() if p.process.poll() is None]
        for step in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            for process in running:
                if process.poll() is None:
                    process.send_signal(step)
            deadline = time.monotonic() + self.stop_timeout
            for process in running:
                try:
                    process.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
            running = [process for process in running if process.poll() is None]
            if not running:
                break
        return {name: p.process.returncode for name, p in self.processes.items()}


def _domain_id(env: dict[str, str]) -> int | None:
    value = env.get("ROS_DOMAIN_ID")
    return int(value) if value else None


def run_bringup(config_file: str | None, parameters: dict[str, str], ready_timeout: float = 120.0) -> int:
    """`packing bringup`: start the nodes, print a ready line, supervise until a signal or a death."""
    stop_requested = threading.Event()

    def request_stop(signum: int, _frame: object) -> None:
        stop_requested.set()

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    bringup = Bringup(config_file, parameters, echo=sys.stderr)
    try:
        bringup.start()
        ready = bringup.wait_ready(ready_timeout)
        pids = ", ".join(f"{name} pid {pid}" for name, pid in bringup.pids().items())
        print(f"packing bringup: ready in {max(ready.values()):.1f} s ({pids}); Ctrl-C stops all", flush=True)
        while not stop_requested.wait(0.5):
            dead = bringup.exited()
            if dead is not None:
                time.sleep(0.2)
                print(f"packing bringup: {dead.exit_report()}\nstopping the other nodes", file=sys.stderr, flush=True)
                return 1
        print("packing bringup: stopping", flush=True)
        return 0
    except BringupError as err:
        print(f"packing bringup: error: {err}", file=sys.stderr, flush=True)
        return 1
    finally:
        codes = bringup.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        print(f"packing bringup: stopped ({', '.join(f'{n} {c}' for n, c in codes.items())})", flush=True)
