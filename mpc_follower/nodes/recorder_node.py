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
The recorder node: raw subscriptions following the graph, written to a rosbag2 MCAP bag.

What it does and its parameters: ``recorder`` (the console script's module, which imports
no rclpy; this one does).
"""

from __future__ import annotations

from collections import deque
from functools import partial
from pathlib import Path
import time
from typing import Any

from rclpy.clock import Clock, ClockType, JumpThreshold
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                       ReliabilityPolicy)

from mpc_follower import bagio
from mpc_follower.nodes.parameters import declare_parameters
from mpc_follower.nodes.recorder import bag_folder, PARAMETERS

# Depth of the recorder's subscriptions: room for a burst between two executor turns.
SUBSCRIPTION_DEPTH = 100
# With use_sim_time, what is held until the clock starts (see the module docstring).
PENDING_MAX_MESSAGES = 5000
PENDING_MAX_BYTES = 16 * 1024 * 1024


def offered_qos(profile: QoSProfile) -> dict[str, Any]:
    """Return a publisher's QoS profile as rosbag2 writes it in a bag's metadata."""
    return bagio.qos_dict(
        history=profile.history.name, depth=profile.depth,
        reliability=profile.reliability.name, durability=profile.durability.name,
        deadline_ns=profile.deadline.nanoseconds, lifespan_ns=profile.lifespan.nanoseconds,
        liveliness=profile.liveliness.name,
        liveliness_lease_duration_ns=profile.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions)


def subscription_qos(publishers: list[QoSProfile]) -> QoSProfile:
    """
    Return a subscription QoS that matches every given publisher QoS.

    Best-effort if any publisher is best-effort (else reliable); transient-local if every
    publisher is transient-local (so their latched messages reach a late recorder), else
    volatile.
    """
    best_effort = any(p.reliability == ReliabilityPolicy.BEST_EFFORT for p in publishers)
    latched = bool(publishers) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=SUBSCRIPTION_DEPTH,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class Recorder(Node):
    """Subscribe raw to a list of topics and write what arrives to a rosbag2 MCAP bag."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('recorder', **kwargs)
        p = declare_parameters(self, PARAMETERS)
        topics, output_dir = p['topics'], p['output_dir']
        bag_name = str(p['bag_name'])
        flush_period, chunk_size = float(p['flush_period']), int(p['chunk_size'])
        discovery_period = float(p['discovery_period'])
        if not topics or not all(isinstance(t, str) and t for t in topics):
            raise ValueError(f'topics: must be a non-empty list of names, got {topics!r}')
        if not 0.0 < flush_period <= 10.0:
            raise ValueError(f'flush_period: must be in (0, 10] s, got {flush_period}')
        if not 0.0 < discovery_period <= 10.0:
            raise ValueError(f'discovery_period: must be in (0, 10] s, got {discovery_period}')
        if '/' in bag_name or bag_name in ('.', '..'):
            raise ValueError(f'bag_name: must be a plain folder name, got {bag_name!r}')
        folder = bag_folder(Path(output_dir), bag_name)
        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        self._wanted = sorted({self.resolve_topic_name(t) for t in topics})
        self._recording: dict[str, Any] = {}
        self._unrecordable: set[str] = set()
        # (topic, data, receive time ns, publish time ns or 0) held until the clock starts.
        self._pending: deque[tuple[str, bytes, int, int]] = deque()
        self._pending_bytes = 0
        self._pending_dropped = 0
        self.writer = bagio.BagWriter(folder, chunk_size=chunk_size)
        if self._sim_time:
            # Called on the /clock message that starts the clock (a jump forward from 0): the
            # held messages get that time, not a later one.
            self._clock_jump = self.get_clock().create_jump_callback(
                JumpThreshold(min_forward=Duration(nanoseconds=1), min_backward=None),
                post_callback=lambda _jump: self._write_pending())
        self.get_logger().info(
            f'recording {", ".join(self._wanted)} to {self.writer.bag_dir} '
            f'(flush every {flush_period} s, chunks <= {chunk_size} B)')
        self._discover()
        # Wall-clock timers: with use_sim_time the flushes must not stop when the simulated
        # clock pauses (or has not started), nor speed up with it.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(discovery_period, self._discover, clock=steady)
        self.create_timer(flush_period, self._flush, clock=steady)

    @property
    def recorded_topics(self) -> list[str]:
        """Return the topics subscribed so far."""
        return sorted(self._recording)

    def _discover(self) -> None:
        """Subscribe to every wanted topic that now has a publisher in the graph."""
        if self.writer.closed:
            return
        graph = dict(self.get_topic_names_and_types())
        for topic in self._wanted:
            if topic in self._recording or topic in self._unrecordable or topic not in graph:
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # only subscribers so far: wait for a publisher to learn its QoS
            type_name = publishers[0].topic_type
            others = {p.topic_type for p in publishers} - {type_name}
            if others:
                self.get_logger().warning(
                    f'{topic} is published with several types; recording {type_name}, '
                    f'not {", ".join(sorted(others))}')
            same_type = [p for p in publishers if p.topic_type == type_name]
            type_hash = str(same_type[0].topic_type_hash)
            try:
                msg_type = bagio.message_class(type_name)
                self.writer.add_topic(
                    topic, type_name, [offered_qos(p.qos_profile) for p in same_type],
                    type_hash=type_hash if type_hash.startswith('RIHS') else None)
            except (ImportError, AttributeError, LookupError, ValueError, OSError) as exc:
                self._unrecordable.add(topic)
                self.get_logger().error(f'cannot record {topic} ({type_name}): {exc}')
                continue
            qos = subscription_qos([p.qos_profile for p in same_type])
            self._recording[topic] = self.create_subscription(
                msg_type, topic, partial(self._on_message, topic), qos, raw=True)
            self.get_logger().info(
                f'recording {topic} ({type_name}, {qos.reliability.name.lower()}, '
                f'{qos.durability.name.lower()})')

    def _on_message(self, topic: str, data: bytes, info: dict[str, Any]) -> None:
        """Write one serialized message, stamped with its receive and publish times."""
        if self.writer.closed:
            return
        received = info.get('received_timestamp') or time.time_ns()
        publish_time = info.get('source_timestamp') or 0
        if not self._sim_time:
            self.writer.write(topic, data, received, publish_time or received)
            return
        # As rosbag2 does with use_sim_time: log times on the node's (simulated) clock.
        now = self.get_clock().now().nanoseconds
        if now > 0:
            self._write_pending(now)
            self.writer.write(topic, data, now, publish_time or now)
        else:
            self._hold(topic, data, received, publish_time)

    def _hold(self, topic: str, data: bytes, received: int, publish_time: int) -> None:
        """Keep a message until the clock starts, dropping the oldest beyond the bounds."""
        if not self._pending and not self._pending_dropped:
            self.get_logger().info('holding messages until the first /clock message '
                                   '(use_sim_time): they get its time as log time')
        self._pending.append((topic, data, received, publish_time))
        self._pending_bytes += len(data)
        while len(self._pending) > PENDING_MAX_MESSAGES or \
                self._pending_bytes > PENDING_MAX_BYTES:
            self._pending_bytes -= len(self._pending.popleft()[1])
            self._pending_dropped += 1
            self.get_logger().warning(
                f'no /clock message yet: dropped {self._pending_dropped} held messages so far '
                f'(at most {PENDING_MAX_MESSAGES} messages, {PENDING_MAX_BYTES} bytes are '
                'held)', throttle_duration_sec=5.0)

    def _write_pending(self, log_time: int | None = None) -> None:
        """
        Write the held messages with ``log_time`` (default: the clock now, if it started).

        With ``log_time`` 0 (no clock time at all) each is written with its receive time.
        """
        if not self._pending or self.writer.closed:
            return
        if log_time is None:
            log_time = self.get_clock().now().nanoseconds
            if log_time <= 0:
                return
        count = len(self._pending)
        while self._pending:
            topic, data, received, publish_time = self._pending.popleft()
            stamp = log_time or received
            self.writer.write(topic, data, stamp, publish_time or stamp)
        self._pending_bytes = 0
        dropped = f' ({self._pending_dropped} older ones were dropped)' \
            if self._pending_dropped else ''
        if log_time:
            self.get_logger().info(f'wrote {count} messages held until the clock started, '
                                   f'log time {log_time * 1e-9:.3f} s{dropped}')
        else:
            self.get_logger().warning(f'no /clock message came: wrote {count} held messages '
                                      f'with their receive times (wall clock){dropped}')
        self._pending_dropped = 0

    def _flush(self) -> None:
        self._write_pending()
        self.writer.flush()

    def close(self) -> None:
        """Finish the bag (MCAP summary and footer, final metadata.yaml); idempotent."""
        if self.writer.closed:
            return
        for subscription in self._recording.values():
            self.destroy_subscription(subscription)
        # What is still held gets the clock time if the clock started, else receive times.
        self._write_pending(max(0, self.get_clock().now().nanoseconds))
        self.writer.close()
        self.get_logger().info(
            f'bag {self.writer.bag_dir} closed: {self.writer.message_count} messages on '
            f'{len(self.writer.topics)} topics')
