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
Record topics to a rosbag2 MCAP bag, as ``ros2 bag record -s mcap`` would.

Messages are taken raw (serialized CDR) and written unchanged. Each topic's type is learnt
from the ROS graph, polled on a timer, so topics that appear late are recorded too; the
subscription QoS follows the publishers' (transient-local when every publisher is, so a
latched path published before the recorder started is still recorded; best-effort when any
publisher is). The MCAP file is flushed every ``flush_period`` seconds (default 0.25 s) in
chunks of at most ``chunk_size`` bytes, so a SIGKILL loses at most that much; ``recover``
repairs such a bag. SIGINT and SIGTERM finish the file and metadata.yaml, and exit 0.

Parameters: ``topics`` (names relative to the node namespace unless absolute),
``output_dir`` (folder of the bag, default ``bags``), ``bag_name`` (default a timestamp
``rosbag2_YYYY_MM_DD-HH_MM_SS``, with ``_1``, ``_2``... when a bag of that second exists; a
name given that exists is refused, with a stamped name offered instead: ``bag_folder``),
``flush_period`` (s), ``chunk_size`` (bytes),
``discovery_period`` (s). With ``use_sim_time`` the log times are on the simulated clock
(as rosbag2's ``--use-sim-time``); the publish times stay the publishers' source stamps.

Sim time before the clock starts: until the node's clock reads a time > 0 (no ``/clock``
message yet, or only time 0), a log time on the simulated clock does not exist. rosbag2
records nothing until then; this recorder holds what arrives (in arrival order, at most
``PENDING_MAX_MESSAGES`` messages or ``PENDING_MAX_BYTES`` bytes: beyond that the oldest are
dropped, with a throttled warning) and writes it with the first clock time once the clock
starts, so a latched path or the first odometry is not lost and every log time in the bag
is on the one (simulated) clock. If the recorder stops before any clock time came, the held
messages are written with their receive times (the wall clock, the only time there is; the
bag then holds wall-clock times only), with a warning.
"""

from __future__ import annotations

from collections import deque
import datetime
from functools import partial
from pathlib import Path
import sys
import time
from typing import Any

from rclpy.clock import Clock, ClockType, JumpThreshold
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                       ReliabilityPolicy)

from mpc_follower import bagio
from mpc_follower.nodes.parameters import declare_parameters
from mpc_follower.nodes.runner import NodeInfo, run_node, Topic

# The sim's scan, obstacles (its diagnostics come on /diagnostics) and the laser's mounting
# transform are recorded too, so that ``analyze`` can report the clearance.
DEFAULT_TOPICS = ['odom', 'path', 'cmd_vel', '/mpc_follower/predicted_path',
                  '/mpc_follower/reference_path', '/diagnostics', 'scan',
                  '/unicycle_sim/obstacles', '/tf_static']
# Depth of the recorder's subscriptions: room for a burst between two executor turns.
SUBSCRIPTION_DEPTH = 100
# With use_sim_time, what is held until the clock starts (see the module docstring).
PENDING_MAX_MESSAGES = 5000
PENDING_MAX_BYTES = 16 * 1024 * 1024

PARAMETERS: tuple[tuple[str, Any, str], ...] = (
    ('topics', DEFAULT_TOPICS, 'topics to record (relative to the node namespace unless '
     'absolute); each is subscribed once it has a publisher'),
    ('output_dir', 'bags', 'folder of the bag folder'),
    ('bag_name', '', "name of the bag folder; '' = rosbag2_YYYY_MM_DD-HH_MM_SS (now, _1, "
     '_2... if taken); a name given that exists is refused (a stamped one is offered)'),
    ('flush_period', 0.25, 'write the MCAP file out every this many seconds (wall clock), '
     'in (0, 10]'),
    ('chunk_size', bagio.DEFAULT_CHUNK_SIZE, 'largest MCAP chunk (bytes)'),
    ('discovery_period', 0.2, 'look for new topics in the ROS graph every this many seconds '
     '(wall clock), in (0, 10]'),
)


def default_bag_name(now: datetime.datetime | None = None) -> str:
    """Return rosbag2's default bag name for a time: ``rosbag2_YYYY_MM_DD-HH_MM_SS``."""
    return (now or datetime.datetime.now()).strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


def _first_free(output_dir: Path, base: str) -> Path:
    """Return ``output_dir / base``, else the first of ``base_1``, ``base_2``... not taken."""
    folder, k = output_dir / base, 1
    while folder.exists():
        folder, k = output_dir / f'{base}_{k}', k + 1
    return folder


def bag_folder(output_dir: Path, bag_name: str,
               now: datetime.datetime | None = None) -> Path:
    """
    Return the folder of the bag to write: ``output_dir / bag_name``, or a stamped one.

    Without ``bag_name``: ``default_bag_name(now)``, or with ``_1``, ``_2``... appended when a
    bag of the same second exists (a second run never stops on the first one's bag). A
    ``bag_name`` given that exists is a FileExistsError that offers ``<bag_name>_<stamp>``:
    a bag is never overwritten, and a name asked for is not silently changed.
    """
    now = now or datetime.datetime.now()
    if not bag_name:
        return _first_free(output_dir, default_bag_name(now))
    folder = output_dir / bag_name
    if folder.exists():
        offer = _first_free(output_dir, f'{bag_name}_{now:%Y_%m_%d-%H_%M_%S}').name
        raise FileExistsError(f'bag directory already exists: {folder} (take another '
                              f'bag_name, e.g. bag_name:={offer}, or leave it empty for a '
                              'stamped one)')
    return folder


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


INFO = NodeInfo(
    prog='recorder',
    summary='Records topics to a rosbag2 MCAP bag (output_dir/bag_name), as ros2 bag record '
            '-s mcap would: raw messages, QoS following the publishers, flushed every '
            'flush_period s; SIGINT/SIGTERM finish the bag and exit 0.',
    topics=tuple(Topic('in', t, 'any (learnt from the graph)', 'recorded raw')
                 for t in DEFAULT_TOPICS),
    parameters=PARAMETERS)


def main(args: list[str] | None = None) -> int:
    """Run the recorder until SIGINT or SIGTERM, then finish the bag and return 0."""
    # The signals only set a flag (run_node): the bag is finished between two callbacks,
    # never in the middle of writing a record.
    return run_node(Recorder, args, info=INFO, errors=(ValueError, OSError),
                    on_stop=lambda recorder, _signum: recorder.close())


if __name__ == '__main__':
    sys.exit(main())
