"""What every node of the suite shares: `main` (init, spin, clean shutdown) and service error answers."""
from __future__ import annotations

import faulthandler
import functools
import logging
import sys
import traceback
from typing import Any, Callable

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node


def run_node(
    name: str,
    make_node: Callable[[], Node],
    fatal_errors: tuple[type[BaseException], ...],
    args: list[str] | None = None,
    threads: int | None = None,
) -> None:
    """Spin the node until SIGINT/SIGTERM; a fatal start-up error exits 2 with its message."""
    faulthandler.enable()  # a crash in native code prints the Python stack to stderr (see packing bringup)
    logging.basicConfig(level=logging.WARNING)
    rclpy.init(args=args)
    executor = MultiThreadedExecutor(num_threads=threads)
    node = None
    try:
        node = make_node()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except fatal_errors as err:
        print(f"{name}: error: {err}", file=sys.stderr, flush=True)
        raise SystemExit(2) from err
    finally:
        executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def failed_response(node: Node, response: Any, message: str) -> Any:
    """A service response marked failed with a message (logged as a warning): nodes answer, never raise."""
    node.get_logger().warning(message)
    response.success = False
    response.message = message
    return response


ServiceCallback = Callable[[Any, Any, Any], Any]  # (node, request, response) -> response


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
            try:
                return callback(node, request, response)
            except request_errors as err:
                return failed_response(node, response, f"{service}: {err}")
            except Exception as err:  # noqa: BLE001 - a service must answer, never die
                node.get_logger().error(traceback.format_exc())
                return failed_response(node, response, f"{service}: internal error ({type(err).__name__}: {err})")

        return answer

    return decorate
