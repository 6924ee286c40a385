"""What every node of the suite shares: `main` (init, spin, clean shutdown) and service error answers."""
from __future__ import annotations

import contextlib
import faulthandler
import functools
import logging
import os
import signal
import threading
import sys
import time
import traceback
from typing import Any, Callable, Iterator, NoReturn

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions


SPIN_POLL_S = 0.1  # the main loop's wait: how soon a signal is seen
DRAIN_S = 2.0  # after SIGINT/SIGTERM, how long running work gets to answer (cancelled) before shutdown
SHUTDOWN_S = 0.5  # then how long the executor waits for its callbacks
STOP_LIMIT_S = 2.8  # after a signal the process is gone within this, whatever hangs (a stop takes < 3 s)


class StopRequest:
    """Set by SIGINT/SIGTERM (the handlers installed by run_node); the main loop polls it."""

    def __init__(self) -> None:
        self.signal: int | None = None

    def __call__(self, signum: int, _frame: Any) -> None:
        if self.signal is None:
            # a watchdog in C that needs no GIL: should a thread hold it through the stop (native
            # code), it prints every thread's stack and leaves with code 1
            faulthandler.dump_traceback_later(STOP_LIMIT_S + 0.1, exit=True)
        self.signal = signum


def run_node(
    name: str,
    make_node: Callable[[], Node],
    fatal_errors: tuple[type[BaseException], ...],
    args: list[str] | None = None,
    threads: int | None = None,
) -> NoReturn:
    """Spin the node until SIGINT/SIGTERM; a fatal start-up error exits 2 with its message.

    rclpy's own signal handlers are off: on a signal the node's running work is
    cancelled first (`node.cancel_work(reason)` where the node has it) and
    answered while the executor still spins, for up to DRAIN_S (service
    callbacks in flight), then the executor shuts down (the node and rclpy
    too when the stop was not a signal). The process then leaves with
    os._exit, skipping the interpreter's finalization: a hang there (DDS
    threads at teardown) is out of reach of any Python watchdog, and a node
    was SIGKILLed in CI so.
    """
    code = 0
    try:
        _spin_until_stopped(name, make_node, fatal_errors, args, threads)
    except SystemExit as stop:
        code = stop.code if isinstance(stop.code, int) else 1
    except BaseException:  # noqa: BLE001 - reported, then the process leaves like any other
        traceback.print_exc()
        code = 1
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _spin_until_stopped(
    name: str,
    make_node: Callable[[], Node],
    fatal_errors: tuple[type[BaseException], ...],
    args: list[str] | None,
    threads: int | None,
) -> None:
    """run_node's work up to the exit: spin, drain, shut down; SystemExit(2) on a fatal start-up error."""
    faulthandler.enable()  # a crash in native code prints the Python stack to stderr (see packing bringup)
    logging.basicConfig(level=logging.WARNING)
    stop = StopRequest()
    for sig in (signal.SIGINT, signal.SIGTERM):  # kept until the process leaves (run_node)
        signal.signal(sig, stop)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    executor = MultiThreadedExecutor(num_threads=threads)
    node = None
    try:
        node = make_node()
        executor.add_node(node)
        while stop.signal is None and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_POLL_S)
        if stop.signal is not None:
            _exit_watchdog(name).start()
        _drain(name, node, executor, stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except fatal_errors as err:
        print(f"{name}: error: {err}", file=sys.stderr, flush=True)
        raise SystemExit(2) from err
    finally:
        if not executor.shutdown(timeout_sec=SHUTDOWN_S):
            # a callback still runs (a long computation): destroying the node under it can crash
            # in native code, and its thread would hold the exit; leave at once instead
            print(f"{name}: a callback was still running at shutdown; exiting without waiting for it",
                  file=sys.stderr, flush=True)
            os._exit(0)
        if stop.signal is None:
            # a stop by signal skips this teardown: the answers are out and the process leaves with
            # os._exit, taking its entities along. Destroying a service can block in native code
            # with the GIL held (FastDDS waiting on an unacknowledged answer: seen in CI, a restarted
            # worker_node held 2.9 s in destroy_service until the faulthandler watchdog killed it)
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()


def _exit_watchdog(name: str) -> threading.Timer:
    """Leaves the process (code 0) if the stop has not finished within STOP_LIMIT_S: the drain and
    the executor's shutdown are bounded, but rclpy calls can hang in native code (seen in CI)."""

    def leave() -> None:
        print(f"{name}: shutdown did not finish within {STOP_LIMIT_S:g} s; exiting", file=sys.stderr, flush=True)
        os._exit(0)

    timer = threading.Timer(STOP_LIMIT_S, leave)
    timer.daemon = True
    return timer


def _drain(name: str, node: Node, executor: MultiThreadedExecutor, stop: StopRequest) -> None:
    """Cancel the node's running work and keep spinning until it has answered (at most DRAIN_S)."""
    if stop.signal is None:
        return
    cancel = getattr(node, "cancel_work", None)
    if cancel is not None:
        cancel(f"cancelled: {name} is shutting down ({signal.Signals(stop.signal).name})")
    deadline = time.monotonic() + DRAIN_S
    while in_flight(node) and time.monotonic() < deadline and rclpy.ok():
        executor.spin_once(timeout_sec=0.02)
    for _ in range(5):  # let the last answers go out
        executor.spin_once(timeout_sec=0.01)


def failed_response(node: Node, response: Any, message: str) -> Any:
    """A service response marked failed with a message (logged as a warning): nodes answer, never raise."""
    node.get_logger().warning(message)
    response.success = False
    response.message = message
    return response


ServiceCallback = Callable[[Any, Any, Any], Any]  # (node, request, response) -> response
_IN_FLIGHT_LOCK = threading.Lock()


def in_flight(node: Node) -> int:
    """How many service callbacks (decorated with service_callback) of the node are running."""
    return getattr(node, "_callbacks_in_flight", 0)


def _count_in_flight(node: Node, step: int) -> None:
    with _IN_FLIGHT_LOCK:
        node._callbacks_in_flight = in_flight(node) + step


@contextlib.contextmanager
def working(node: Node) -> Iterator[None]:
    """Counts a callback that is not a service_callback (an action's) as in flight while it runs."""
    _count_in_flight(node, +1)
    try:
        yield
    finally:
        _count_in_flight(node, -1)


def service_callback(
    service: str, request_errors: tuple[type[Exception], ...]
) -> Callable[[ServiceCallback], ServiceCallback]:
    """Decorate a node's service callback so that it always answers.

    A request error (one of `request_errors`: the request cannot be served, the
    message says why) becomes a failed response "SERVICE: message"; any other
    exception is logged with its traceback and answered as a failed response
    "SERVICE: internal error (Type: message)".
    """

    def decorate(callback: ServiceCallback) -> ServiceCallback:
        @functools.wraps(callback)
        def answer(node: Node, request: Any, response: Any) -> Any:
            with working(node):
                try:
                    return callback(node, request, response)
                except request_errors as err:
                    return failed_response(node, response, f"{service}: {err}")
                except Exception as err:  # noqa: BLE001 - a service must answer, never die
                    node.get_logger().error(traceback.format_exc())
                    return failed_response(
                        node, response, f"{service}: internal error ({type(err).__name__}: {err})"
                    )

        return answer

    return decorate


def action_callback(
    action: str, request_errors: tuple[type[Exception], ...], result_type: type
) -> Callable[[Callable[[Any, Any, Any], None]], Callable[[Any, Any], Any]]:
    """Decorate an action's execute callback `(node, goal_handle, result)`, which fills `result`.

    The goal always gets a result: a request error becomes success=false with
    "ACTION: message", any other exception a logged "internal error"; then the
    goal is marked canceled (a cancel was requested), succeeded or aborted. The
    callback counts as in flight while it runs (see run_node's drain).
    """

    def decorate(callback: Callable[[Any, Any, Any], None]) -> Callable[[Any, Any], Any]:
        @functools.wraps(callback)
        def execute(node: Node, goal_handle: Any) -> Any:
            result = result_type()
            with working(node):
                try:
                    callback(node, goal_handle, result)
                except request_errors as err:
                    result.success, result.message = False, f"{action}: {err}"
                except Exception as err:  # noqa: BLE001 - a goal must get a result, never kill the node
                    node.get_logger().error(traceback.format_exc())
                    result.success, result.message = False, f"{action}: internal error ({type(err).__name__}: {err})"
                if goal_handle.is_cancel_requested:
                    goal_handle.canceled()
                elif result.success:
                    goal_handle.succeed()
                else:
                    goal_handle.abort()
                return result

        return execute

    return decorate
