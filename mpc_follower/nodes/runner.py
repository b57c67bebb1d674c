# Copyright 2026 mpc_follower developers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
The ``main`` of every node here: init, construct, spin until SIGINT/SIGTERM, shut down.

Signals are handled by ``mpc_follower.nodes.StopSignals`` (a flag, checked between two
callbacks) from before ``rclpy.init`` on, rclpy's own handlers are not installed; see the
``mpc_follower.nodes`` docstring for the start-up.
"""

from __future__ import annotations

from typing import Any, Callable, Mapping

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from mpc_follower.nodes import StopSignals

SPIN_PERIOD = 0.1   # s: longest wait for work, so a stop signal is acted on within it


def float_overrides(node: Node, defaults: Mapping[str, Any]) -> None:
    """
    Turn integer start-up overrides of float parameters into doubles; call before declaring.

    ``-p max_linear_vel:=1`` arrives as an INTEGER, and ``declare_parameter`` with a float
    default then raises "expecting type DOUBLE" (set-parameters callbacks do not run for
    overrides). ``defaults`` maps parameter names to their defaults: a float default turns an
    integer override into a double, a list/tuple of floats an integer array into a double
    array. Relies on ``Node._parameter_overrides`` (what rclpy's declare consults); without
    it nothing changes.
    """
    overrides = getattr(node, '_parameter_overrides', None)
    if not isinstance(overrides, dict):
        return
    for name, default in defaults.items():
        given = overrides.get(name)
        if given is None:
            continue
        if isinstance(default, float) and given.type_ == Parameter.Type.INTEGER:
            overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(given.value))
        elif isinstance(default, (list, tuple)) and default and \
                all(isinstance(v, float) for v in default) and \
                given.type_ == Parameter.Type.INTEGER_ARRAY:
            overrides[name] = Parameter(name, Parameter.Type.DOUBLE_ARRAY,
                                        [float(v) for v in given.value])


def spin_until_stopped(executor: SingleThreadedExecutor, stop: StopSignals,
                       period: float = SPIN_PERIOD) -> None:
    """Spin ``executor`` until ``stop`` records a signal or its context shuts down."""
    try:
        while executor.context.ok() and stop.requested is None:
            executor.spin_once(timeout_sec=period)
    except ExternalShutdownException:
        pass


def run_node(make_node: Callable[[], Node], args: list[str] | None = None, *,
             errors: tuple[type[BaseException], ...] = (),
             on_error: Callable[[BaseException], None] | None = None,
             on_stop: Callable[[Any, int | None], None] | None = None) -> int:
    """
    Run the node ``make_node()`` builds until SIGINT or SIGTERM; return the exit code.

    An exception of ``errors`` while building it (bad parameters, a bag that exists) is
    passed to ``on_error`` and gives 1. Otherwise the node spins until a stop signal; then
    ``on_stop(node, signal number or None)`` runs (zero command, finish the bag), the node
    is destroyed, rclpy shut down, and the code is 0. A signal during the module imports
    returns 0 before ``rclpy.init``.
    """
    with StopSignals() as stop:
        if stop.requested is not None:
            return 0    # stopped while the module was imported: nothing started yet
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        try:
            node = make_node()
        except errors as exc:
            if on_error is not None:
                on_error(exc)
            rclpy.try_shutdown()
            return 1
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        try:
            spin_until_stopped(executor, stop)
        finally:
            if on_stop is not None:
                on_stop(node, stop.requested)
            executor.shutdown()
            node.destroy_node()
            rclpy.try_shutdown()
    return 0
