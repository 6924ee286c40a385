"""`packing bringup`: start sim_node, worker_node and manager_node as supervised processes.

Each node runs as `python -m <module> --ros-args ...` with this interpreter, so
the nodes import the same packages as the caller, in `namespace` when one is
given (every name of the suite is relative, so the namespace moves all of it).
The environment gets AMENT_PREFIX_PATH=<this prefix> and
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless they are set.

Before starting, a bringup looks for a suite already serving in its domain and
namespace and refuses to start a second one. `Bringup.wait_ready` waits until
every node's services answer discovery. Once ready, a node that exits is
reported with its exit code and last stderr lines and restarted (`respawn`,
as launch's respawn: after 1 s, doubling up to 30 s while it keeps crashing;
`crashes` lists them), so the next request is served. Stopping escalates
SIGINT -> SIGTERM -> SIGKILL, waiting `stop_timeout` seconds between steps.
Children are started in their own session (a terminal's Ctrl-C reaches only the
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
    """One node of the suite: its name, module and the services (or actions) that show it is up."""

    name: str
    module: str
    services: tuple[str, ...]
    actions: tuple[str, ...] = ()


NODES = (
    NodeSpec("sim_node", "packing_sim.sim_node",
             ("packing/reset_scene", "packing/apply_placement", "packing/try_placement", "packing/release_scene")),
    NodeSpec("worker_node", "packing_planner.ros.worker_node", ("packing/plan_placement",)),
    NodeSpec("manager_node", "packing_planner.ros.manager_node", ("plan_packing", "packing/select_object")),
)
EXECUTOR_NODE = NodeSpec("executor_node", "packing_sim.executor_node", (), ("execute_plan",))  # `--executor`
ACTION_TYPES = {"execute_plan": "ExecutePlan"}
SERVICE_TYPES = {  # relative names, as the nodes create them
    "packing/reset_scene": "ResetScene",
    "packing/apply_placement": "ApplyPlacement",
    "packing/try_placement": "ApplyPlacement",
    "packing/release_scene": "ReleaseScene",
    "packing/plan_placement": "PlanPlacement",
    "plan_packing": "PlanPacking",
    "packing/select_object": "SelectObject",
}
RUNNING_SUITE_PROBE_S = 5.0  # s a bringup looks for a suite already serving (discovery: 0.3-1.8 s idle, more busy)
RESPAWN_FIRST_S = 1.0  # a crashed node restarts after this, doubling per crash in a row ...
RESPAWN_MAX_S = 30.0  # ... up to this
RESPAWN_RESET_S = 60.0  # a node that ran this long without crashing starts again from RESPAWN_FIRST_S


def qualified(namespace: str, name: str) -> str:
    """The absolute name of a relative one in `namespace` ("" or "/" for the root)."""
    namespace = namespace.strip("/")
    return f"/{namespace}/{name}" if namespace else f"/{name}"


class BringupError(RuntimeError):
    """A node did not start, or died; the text names it and quotes its last stderr lines."""


@dataclass
class NodeProcess:
    """A running node, the tail of its stderr, and when it started."""

    spec: NodeSpec
    process: subprocess.Popen
    stderr_tail: collections.deque = field(default_factory=lambda: collections.deque(maxlen=STDERR_TAIL_LINES))
    started: float = field(default_factory=time.monotonic)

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


def node_arguments(config_file: str | None, parameters: dict[str, str], namespace: str = "") -> list[str]:
    """`--ros-args` of one node: namespace, config_file and `-p name:=value` overrides (undeclared ones ignored)."""
    args = ["--ros-args"]
    if namespace.strip("/"):
        args += ["-r", f"__ns:={qualified(namespace, '').rstrip('/')}"]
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


@dataclass(frozen=True)
class Crash:
    """A node that exited while the suite was up."""

    node: str
    code: int | None
    report: str  # exit code and last stderr lines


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
        namespace: str = "",
        respawn: bool = True,
    ) -> None:
        self.config_file = config_file
        self.parameters = dict(parameters or {})
        self.env = node_environment(env)
        self.echo = echo  # where to copy the nodes' stderr lines (prefixed with the node name)
        self.stop_timeout = stop_timeout
        self.nodes = tuple(nodes)
        self.namespace = namespace
        self.respawn = respawn
        self.processes: dict[str, NodeProcess] = {}
        self.crashes: list[Crash] = []
        self._lock = threading.Lock()  # processes, crashes
        self._stopping = threading.Event()
        self._supervisor: threading.Thread | None = None

    def __enter__(self) -> Bringup:
        self.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    def start(self) -> None:
        """Refuse when a suite already serves here, then start every node (returns at once; see wait_ready)."""
        running = self.running_suite()
        if running:
            raise BringupError(
                f"a packing suite is already running on ROS_DOMAIN_ID {_domain_id(self.env) or 0} in namespace "
                f"{qualified(self.namespace, '')!r}: {', '.join(running)} answered; stop it first, or start this "
                "one in another domain (ROS_DOMAIN_ID) or namespace (--namespace)"
            )
        for node in self.nodes:
            self._launch(node)

    def _launch(self, node: NodeSpec) -> NodeProcess:
        command = [sys.executable, "-m", node.module,
                   *node_arguments(self.config_file, self.parameters, self.namespace)]
        process = subprocess.Popen(
            command, env=self.env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            text=True, errors="replace", start_new_session=True, preexec_fn=_parent_death_signal(),
        )
        running = NodeProcess(node, process)
        with self._lock:
            self.processes[node.name] = running
        threading.Thread(target=self._read_stderr, args=(running,), daemon=True).start()
        return running

    def _read_stderr(self, running: NodeProcess) -> None:
        for line in running.process.stderr:
            line = line.rstrip("\n")
            running.stderr_tail.append(line)
            if self.echo is not None:
                print(f"[{running.spec.name}] {line}", file=self.echo, flush=True)

    def pids(self) -> dict[str, int]:
        with self._lock:
            return {name: running.pid for name, running in self.processes.items()}

    def exited(self) -> NodeProcess | None:
        """The first node that has exited (and not been restarted yet), if any."""
        with self._lock:
            for running in self.processes.values():
                if running.process.poll() is not None:
                    return running
        return None

    def running_suite(self, probe_s: float = RUNNING_SUITE_PROBE_S) -> list[str]:
        """The suite's services that already answer discovery in this domain and namespace."""
        with _probe_node(self.env) as node:
            clients = self._clients(node)
            deadline = time.monotonic() + probe_s
            while time.monotonic() < deadline:
                found = [name for name, client in clients.items() if client.service_is_ready()]
                if found:
                    return found
                time.sleep(0.05)
        return []

    def _clients(self, node) -> dict[str, object]:
        """A client per service and action of the nodes (both have service_is_ready-like readiness)."""
        from packing_msgs import action, srv
        from rclpy.action import ActionClient

        clients = {
            qualified(self.namespace, name): node.create_client(getattr(srv, SERVICE_TYPES[name]),
                                                                 qualified(self.namespace, name))
            for spec in self.nodes for name in spec.services
        }
        for spec in self.nodes:
            for name in spec.actions:
                client = ActionClient(node, getattr(action, ACTION_TYPES[name]), qualified(self.namespace, name))
                client.service_is_ready = client.server_is_ready
                clients[qualified(self.namespace, name)] = client
        return clients

    def wait_ready(self, timeout: float = 120.0) -> dict[str, float]:
        """Seconds from now until each service was discovered; BringupError if a node dies or times out.

        Once ready, the supervisor (respawn) takes over: a node that exits from then on is restarted.
        """
        start = time.monotonic()
        with _probe_node(self.env) as node:
            clients = self._clients(node)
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
        if self.respawn and self._supervisor is None:
            self._supervisor = threading.Thread(target=self._supervise, daemon=True)
            self._supervisor.start()
        return ready

    def _supervise(self) -> None:
        """Restart nodes that exit (with backoff) until stop()."""
        backoff = {spec.name: RESPAWN_FIRST_S for spec in self.nodes}
        restart_at: dict[str, float] = {}
        while not self._stopping.wait(0.1):
            now = time.monotonic()
            with self._lock:
                items = list(self.processes.items())
            for name, running in items:
                if running.process.poll() is None:
                    if now - running.started > RESPAWN_RESET_S:
                        backoff[name] = RESPAWN_FIRST_S
                    continue
                if name not in restart_at:
                    time.sleep(0.2)  # let the stderr reader catch the last lines
                    crash = Crash(name, running.process.returncode, running.exit_report())
                    with self._lock:
                        self.crashes.append(crash)
                    restart_at[name] = now + backoff[name]
                    self._say(f"{crash.report}\nrestarting {name} in {backoff[name]:g} s")
                    backoff[name] = min(RESPAWN_MAX_S, 2 * backoff[name])
                elif now >= restart_at[name] and not self._stopping.is_set():
                    del restart_at[name]
                    restarted = self._launch(running.spec)
                    self._say(f"restarted {name} (pid {restarted.pid})")

    def _say(self, text: str) -> None:
        print(f"packing bringup: {text}", file=self.echo or sys.stderr, flush=True)

    def stop(self) -> dict[str, int | None]:
        """Stop all nodes: SIGINT, then SIGTERM, then SIGKILL; their exit codes."""
        self._stopping.set()
        if self._supervisor is not None:
            self._supervisor.join(timeout=5.0)
        with self._lock:
            processes = dict(self.processes)
        running = [p.process for p in processes.values() if p.process.poll() is None]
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
        return {name: p.process.returncode for name, p in processes.items()}


class _probe_node:
    """A short-lived rclpy node in its own context (no signal handlers) on the nodes' domain."""

    def __init__(self, env: dict[str, str]) -> None:
        self.env = env

    def __enter__(self):
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=_domain_id(self.env),
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(f"bringup_probe_{os.getpid()}", context=self.context)
        return self.node

    def __exit__(self, *exc_info: object) -> None:
        import rclpy

        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _domain_id(env: dict[str, str]) -> int | None:
    value = env.get("ROS_DOMAIN_ID")
    return int(value) if value else None


def run_bringup(
    config_file: str | None, parameters: dict[str, str], ready_timeout: float = 120.0, namespace: str = "",
    executor: bool = False,
) -> int:
    """`packing bringup`: start the nodes, print a ready line, supervise (restarting crashed nodes)
    until SIGINT/SIGTERM; exit code 1 when a node failed to start or crashed meanwhile."""
    stop_requested = threading.Event()

    def request_stop(signum: int, _frame: object) -> None:
        stop_requested.set()

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    nodes = NODES + ((EXECUTOR_NODE,) if executor else ())
    bringup = Bringup(config_file, parameters, echo=sys.stderr, namespace=namespace, nodes=nodes)
    codes: dict[str, int | None] = {}
    try:
        bringup.start()
        ready = bringup.wait_ready(ready_timeout)
        pids = ", ".join(f"{name} pid {pid}" for name, pid in bringup.pids().items())
        print(f"packing bringup: ready in {max(ready.values()):.1f} s ({pids}); Ctrl-C stops all", flush=True)
        stop_requested.wait()
        print("packing bringup: stopping", flush=True)
    except BringupError as err:
        print(f"packing bringup: error: {err}", file=sys.stderr, flush=True)
        return 1
    finally:
        codes = bringup.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if codes:
            print(f"packing bringup: stopped ({', '.join(f'{n} {c}' for n, c in codes.items())})", flush=True)
    if bringup.crashes:
        crashed = ", ".join(f"{crash.node} (code {crash.code})" for crash in bringup.crashes)
        print(f"packing bringup: {len(bringup.crashes)} node crash(es) while up: {crashed}", file=sys.stderr,
              flush=True)
        return 1
    return 0
