"""Common ``main`` of the nodes: init, spin, clean exit on SIGINT / SIGTERM, one-line fatal errors."""
from __future__ import annotations

from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException

from l2b_nav.ros.params import ParameterError


def run_node(name: str, make_node: Callable, args: list[str] | None = None, fatal: tuple = (),
             farewell: Callable | None = None) -> int:
    """Spin ``make_node()`` until shutdown. Exit status: 0 on SIGINT / SIGTERM / Ctrl-C, 2 for a bad
    parameter, 1 for an exception of ``fatal`` (each logged as one line, without a traceback).
    ``farewell(node)`` may return a last line to log once the node is gone."""
    rclpy.init(args=args)
    node = None
    rc = 0
    line = None
    log = rclpy.logging.get_logger(name)
    try:
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParameterError as exc:
        log.error(str(exc))
        rc = 2
    except fatal as exc:
        log.error(str(exc))
        rc = 1
    except Exception:
        if rclpy.ok():
            raise
        # The signal handler shut the context down while the executor was between waits: rclpy then
        # raises RCLError ("the given context is not valid") instead of ExternalShutdownException.
    finally:
        if node is not None:
            line = farewell(node) if farewell is not None else None
            node.destroy_node()
        rclpy.try_shutdown()
    if line:  # after the node is gone: its rosout publisher may already be invalid
        log.info(line)
    return rc
