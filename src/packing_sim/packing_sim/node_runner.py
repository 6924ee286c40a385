"""The `main` every node of the suite shares: init, spin, clean shutdown."""
from __future__ import annotations

import faulthandler
import logging
import sys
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
