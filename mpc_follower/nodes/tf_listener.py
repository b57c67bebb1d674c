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
The controller's TF listener: ``/tf`` and ``/tf_static`` into a ``core.TransformBuffer``.

Two subscriptions with tf2_ros' QoS (``/tf``: reliable, volatile, depth 100;
``/tf_static``: reliable, transient local, depth 100, so static transforms published before
the node started arrive too) feed every transform to the buffer (``conversions.add_tf_cdr``,
from the serialized bytes: a ``/tf`` message as rclpy's objects took 0.2-0.4 ms to make);
the buffer does the rest (history, interpolation, chaining, staleness). No tf2 copy: the
buffer is ``mpc_follower.core.transforms``. Both are taken by the controller's tick
(``take``, ``nodes/polled.py``): static transforms first, then ``/tf``, oldest first.

``tf2_msgs`` comes with a ROS install (and is built into this project's venv by
``scripts/setup.sh``), not with the PyPI wheels: ``TF_MISSING`` is '' when it imports, else the
sentence saying what is missing, and ``TfListener`` cannot be made.
"""

from __future__ import annotations


from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from mpc_follower.conversions import add_tf_cdr
from mpc_follower.core.transforms import TransformBuffer
from mpc_follower.nodes.polled import PolledSubscription, QosWatch, TakenByTheTick

try:  # tf2_msgs comes with a ROS install, not with the PyPI wheels.
    from tf2_msgs.msg import TFMessage
    TF_MISSING = ''
except ImportError as exc:   # pragma: no cover - depends on the install
    TFMessage = None
    TF_MISSING = (f'no TF: the tf2_msgs package is not installed ({exc}); to have it, '
                  'source a ROS 2 install, or install cmake and a C++ compiler and run '
                  'bash scripts/setup.sh again (it builds tf2_msgs into the venv)')

TF_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
TF_STATIC_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
REFUSAL_LOG_PERIOD = 5.0   # s: refused transforms are logged at most this often


class TfListener:
    """Subscribe ``/tf`` and ``/tf_static`` on ``node``; ``take`` feeds the buffer."""

    def __init__(self, node: Node, buffer: TransformBuffer, group: TakenByTheTick,
                 watch: QosWatch) -> None:
        if TFMessage is None:
            raise RuntimeError(TF_MISSING)
        self.buffer = buffer
        self.messages = 0          # TFMessages taken in (both topics)
        self._log = node.get_logger()
        # Raw: the bytes are read as they are (``cdr``), with no message objects made.
        self._static = watch.add(PolledSubscription(node, TFMessage, '/tf_static',
                                                    TF_STATIC_QOS, group, raw=True))
        self._dynamic = watch.add(PolledSubscription(node, TFMessage, '/tf', TF_QOS, group,
                                                     raw=True))

    def take(self) -> None:
        """Feed every transform that came since the last call to the buffer."""
        for static, sub in ((True, self._static), (False, self._dynamic)):
            taken, error = sub.take()
            for msg, _ in taken:
                self._take(msg, static)
            if error is not None:
                self._log.error(f"'{sub.topic}': ignoring a message that cannot be taken: "
                                f'{type(error).__name__}: {error}',
                                throttle_duration_sec=REFUSAL_LOG_PERIOD)

    def _take(self, data: bytes, static: bool) -> None:
        self.messages += 1
        try:
            errors = add_tf_cdr(self.buffer, data, static)
        except ValueError as exc:   # not a TFMessage in plain CDR
            errors = [str(exc)]
        if errors:
            self._log.warning(f"ignoring transforms on {'/tf_static' if static else '/tf'}: "
                              + '; '.join(errors), throttle_duration_sec=REFUSAL_LOG_PERIOD)
