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

This module holds what ``--help`` and the bag's name need, and imports no rclpy: the node
(``Recorder``, ``subscription_qos``, ``offered_qos``) is ``recorder_node``, imported when
the node starts (or one of those names is asked of this module).
"""

from __future__ import annotations

import datetime
from pathlib import Path
import sys
from typing import Any

from mpc_follower import bagio
from mpc_follower.nodes.runner import NodeInfo, run_node, Topic

# The sim's scan, obstacles (its diagnostics come on /diagnostics) and the laser's mounting
# transform are recorded too, so that ``analyze`` can report the clearance.
DEFAULT_TOPICS = ['odom', 'path', 'cmd_vel', '/mpc_follower/predicted_path',
                  '/mpc_follower/reference_path', '/diagnostics', 'scan',
                  '/unicycle_sim/obstacles', '/tf_static']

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


_NODE_NAMES = ('Recorder', 'offered_qos', 'subscription_qos')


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


INFO = NodeInfo(
    prog='recorder',
    summary='Records topics to a rosbag2 MCAP bag (output_dir/bag_name), as ros2 bag record '
            '-s mcap would: raw messages, QoS following the publishers, flushed every '
            'flush_period s; SIGINT/SIGTERM finish the bag and exit 0.',
    topics=tuple(Topic('in', t, 'any (learnt from the graph)', 'recorded raw')
                 for t in DEFAULT_TOPICS),
    parameters=PARAMETERS)


def _make_recorder() -> Any:
    from mpc_follower.nodes.recorder_node import Recorder
    return Recorder()


def __getattr__(name: str) -> Any:
    """Return the node's names (``Recorder``, its QoS rules) from ``recorder_node``."""
    if name in _NODE_NAMES:
        from mpc_follower.nodes import recorder_node
        return getattr(recorder_node, name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')


def main(args: list[str] | None = None) -> int:
    """Run the recorder until SIGINT or SIGTERM, then finish the bag and return 0."""
    # The signals only set a flag (run_node): the bag is finished between two callbacks,
    # never in the middle of writing a record.
    return run_node(_make_recorder, args, info=INFO, errors=(ValueError, OSError),
                    on_stop=lambda recorder, _signum: recorder.close())


if __name__ == '__main__':
    sys.exit(main())
