"""Common ``main`` of the nodes: init, spin, clean exit on SIGINT / SIGTERM, one-line fatal errors."""
from __future__ import annotations

import signal
from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from l2b_nav.ros.params import ParameterError

SPIN_SLICE_S = 0.1  # the executor returns at least this often to look at the stop flag


def run_node(name: str, make_node: Callable, args: list[str] | None = None, fatal: tuple = (),
             farewell: Callable | None = None) -> int:
    """Spin ``make_node()`` until shutdown. Exit status: 0 on SIGINT / SIGTERM / Ctrl-C, 2 for a bad
    parameter, 1 for an exception of ``fatal`` (each logged as one line, without a traceback).
    ``farewell(node)`` may return a last line to log once the node is gone.

    SIGINT and SIGTERM only set a flag that the spin loop checks between callbacks: a signal never
    interrupts a callback (or rclpy's own bookkeeping) halfway, so shutdown prints no traceback."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop: list[int] = []
    previous = {sig: signal.signal(sig, lambda signum, _frame: stop.append(signum))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    node = None
    rc = 0
    line = None
    log = rclpy.logging.get_logger(name)
    try:
        node = make_node()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_SLICE_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParameterError as exc:
        log.error(str(exc))
        rc = 2
    except fatal as exc:
        log.error(str(exc))
        rc = 1
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if node is not None:
            line = farewell(node) if farewell is not None else None
            node.destroy_node()
        rclpy.try_shutdown()
    if line:  # after the node is gone: its rosout publisher may already be invalid
        log.info(line)
    return rc
