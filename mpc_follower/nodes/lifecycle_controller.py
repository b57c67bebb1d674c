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
The lifecycle controller's console script (``lifecycle_controller``): ``--help`` and ``main``.

The node (``LifecycleControllerNode``: the controller as a managed lifecycle node with Nav2's
bond; its states are described in ``lifecycle_controller_node``) is imported when the node
starts, as ``controller`` does; the names of that module are also answered here.
"""

from __future__ import annotations

from dataclasses import replace
import sys
from typing import Any

from mpc_follower.nodes.controller import INFO as CONTROLLER_INFO
from mpc_follower.nodes.runner import NodeModule, run_node

INFO = replace(
    CONTROLLER_INFO, prog='lifecycle_controller',
    summary='The mpc_follower controller node as a managed lifecycle node (node name '
            'mpc_follower; Nav2 names it controller_server: -r __node:=controller_server), '
            'driven by nav2_lifecycle_manager through change_state / get_state: '
            'unconfigured at the start (nothing but its parameters), inactive after '
            'configure (follow_path goals rejected, nothing on cmd_vel), active after '
            'activate (as the controller node, and a bond on `bond` with the lifecycle '
            'manager, every bond_heartbeat_period s, default 0.1, 0 for none); '
            'deactivate aborts the goal and publishes a zero. See docs/nav2.md.')


NODE = NodeModule('mpc_follower.nodes.lifecycle_controller_node', 'LifecycleControllerNode')


def __getattr__(name: str) -> Any:
    """Return a name of ``lifecycle_controller_node`` (importing it, rclpy with it)."""
    return NODE.attribute(__name__, name)


def main(args: list[str] | None = None) -> int:
    """Run the lifecycle controller until SIGINT/SIGTERM (deactivated and cleaned up then)."""
    def stop(node: Any, signum: int | None) -> None:
        if not node.context.ok():
            return
        from lifecycle_msgs.msg import State

        active = node.lifecycle_state == State.PRIMARY_STATE_ACTIVE
        acked = node.stop()
        node.get_logger().info(
            'shutting down' + (f' on signal {signum}' if signum is not None else '')
            + (': deactivated, published zero velocity' if active else '')
            + (' (acknowledged by every subscriber)' if active and acked else ''))

    return run_node(NODE.build, args, info=INFO, errors=(ValueError, TypeError),
                    on_stop=stop, before_init=NODE.load)


if __name__ == '__main__':
    sys.exit(main())
