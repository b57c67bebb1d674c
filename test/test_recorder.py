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
What the recorder's bags hold, read back by rosbags and the mcap / mcap_ros2 readers.

A probe node publishes (in this process, on its own Context and ROS domain) a transient-local
Path before the recorder starts, then Odometry at 50 Hz, best-effort Twist and
DiagnosticArray, and a topic that only appears once the recorder runs. Every message carries
its sequence number, so the tests compare exactly what was published with what each reader
decodes.
"""

from __future__ import annotations

import datetime
from pathlib import Path
import re
import signal
import time
from typing import Any

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Twist
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from nav_msgs.msg import Odometry, Path as PathMsg
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import TestNode
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores
import yaml

from mpc_follower import bagio
from mpc_follower.nodes.recorder import bag_folder, default_bag_name, subscription_qos

NS = '/robot'
TOPICS = ['odom', 'path', 'cmd_vel', '/diagnostics', '/mpc_follower/predicted_path']
ODOM, PATH, CMD, DIAG, LATE = ('/robot/odom', '/robot/path', '/robot/cmd_vel', '/diagnostics',
                               '/mpc_follower/predicted_path')
TYPES = {ODOM: 'nav_msgs/msg/Odometry', PATH: 'nav_msgs/msg/Path',
         CMD: 'geometry_msgs/msg/Twist', DIAG: 'diagnostic_msgs/msg/DiagnosticArray',
         LATE: 'nav_msgs/msg/Path'}
WAIT = 20.0
WARN_LEVEL = DiagnosticStatus.WARN[0]  # a 'byte' constant is bytes in rclpy


# --------------------------------------------------------------------------- messages


def odom_msg(seq: int) -> Odometry:
    msg = Odometry()
    msg.header.frame_id = 'odom'
    msg.child_frame_id = f'base_link/{seq}'
    msg.pose.pose.position.x = 0.5 * seq
    msg.twist.twist.angular.z = -float(seq)
    return msg


def path_msg(seq: int, poses: int) -> PathMsg:
    msg = PathMsg()
    msg.header.frame_id = f'map/{seq}'
    for k in range(poses):
        pose = PoseStamped()
        pose.header.frame_id = 'map'
        pose.pose.position.x = float(k)
        pose.pose.position.y = float(seq)
        msg.poses.append(pose)
    return msg


def twist_msg(seq: int) -> Twist:
    msg = Twist()
    msg.linear.x = float(seq)
    msg.angular.z = 0.25 * seq
    return msg


def diag_msg(seq: int) -> DiagnosticArray:
    msg = DiagnosticArray()
    status = DiagnosticStatus(level=DiagnosticStatus.WARN, name=f'diag/{seq}',
                              message='recorder test', hardware_id='test')
    status.values.append(KeyValue(key='seq', value=str(seq)))
    msg.status.append(status)
    return msg


def seq_of(topic: str, msg: Any) -> int:
    """Return the sequence number encoded in a decoded message (any reader's classes)."""
    if topic == ODOM:
        seq = int(msg.child_frame_id.split('/')[1])
        assert msg.pose.pose.position.x == 0.5 * seq and msg.twist.twist.angular.z == -seq
        assert msg.header.frame_id == 'odom'
        return seq
    if topic in (PATH, LATE):
        seq = int(msg.header.frame_id.split('/')[1])
        assert [p.pose.position.x for p in msg.poses] == [float(k) for k in range(len(msg.poses))]
        assert all(p.pose.position.y == seq and p.header.frame_id == 'map' for p in msg.poses)
        return seq
    if topic == CMD:
        seq = int(msg.linear.x)
        assert msg.linear.x == seq and msg.angular.z == 0.25 * seq
        return seq
    status = msg.status[0]
    seq = int(status.name.split('/')[1])
    level = status.level[0] if isinstance(status.level, bytes) else status.level
    assert level == WARN_LEVEL and status.values[0].key == 'seq'
    assert status.values[0].value == str(seq) and status.message == 'recorder test'
    return seq


# --------------------------------------------------------------------------- readers


def read_rosbags(bag: Path) -> dict[str, list[int]]:
    """Return the sequence numbers per topic, decoded by rosbags from the bag's own defs."""
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    seqs: dict[str, list[int]] = {}
    with AnyReader([bag], default_typestore=jazzy) as reader:
        for connection in reader.connections:
            assert connection.msgtype == TYPES[connection.topic]
            # The hash of the recorded type equals the one rosbags computes for Jazzy.
            assert connection.digest == jazzy.hash_rihs01(connection.msgtype)
            assert connection.digest.startswith('RIHS01_')
        for connection, _, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            seqs.setdefault(connection.topic, []).append(seq_of(connection.topic, msg))
    return seqs


def read_mcap(path: Path) -> tuple[dict[str, list[int]], Any, dict[str, dict[str, str]]]:
    """Return seqs per topic (mcap_ros2 decoding), the summary and each channel's metadata."""
    seqs: dict[str, list[int]] = {}
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == 'ros2' and header.library
        summary = reader.get_summary()
        assert summary is not None, 'no summary: the file was not finished'
        for schema in summary.schemas.values():
            assert schema.encoding == 'ros2msg'
            assert ('\n' + '=' * 80 + '\nMSG: ') in schema.data.decode()
        channels = {}
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            assert summary.schemas[channel.schema_id].name == TYPES[channel.topic]
            channels[channel.topic] = dict(channel.metadata)
        last_log: dict[str, int] = {}
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            # Each topic's messages are written in the order they were received, and were
            # published (source timestamp) before they were received.
            assert message.log_time >= last_log.get(channel.topic, 0)
            assert 0 < message.publish_time <= message.log_time
            last_log[channel.topic] = message.log_time
            seqs.setdefault(channel.topic, []).append(seq_of(channel.topic, decoded))
    return seqs, summary, channels


def metadata_counts(bag: Path) -> dict[str, int]:
    info = bagio.read_metadata(bag) or {}
    return {t['topic_metadata']['name']: t['message_count']
            for t in info.get('topics_with_message_count') or []}


# --------------------------------------------------------------------------- tests


def test_a_second_run_gets_a_stamped_name_and_a_taken_name_is_refused(tmp_path: Path) -> None:
    now = datetime.datetime(2026, 12, 11, 23, 59, 59)
    first = bag_folder(tmp_path, '', now)
    assert first == tmp_path / 'rosbag2_2026_12_11-23_59_59'
    first.mkdir()
    second = bag_folder(tmp_path, '', now)   # the same second: a suffix, not a failure
    assert second == tmp_path / 'rosbag2_2026_12_11-23_59_59_1'
    second.mkdir()
    assert bag_folder(tmp_path, '', now).name == 'rosbag2_2026_12_11-23_59_59_2'
    assert bag_folder(tmp_path, 'run', now) == tmp_path / 'run'
    (tmp_path / 'run').mkdir()
    with pytest.raises(FileExistsError, match=r'already exists: .*run \(take another '
                       r'bag_name, e.g. bag_name:=run_2026_12_11-23_59_59, or leave it empty'):
        bag_folder(tmp_path, 'run', now)
    (tmp_path / 'run_2026_12_11-23_59_59').mkdir()
    with pytest.raises(FileExistsError, match=r'bag_name:=run_2026_12_11-23_59_59_1,'):
        bag_folder(tmp_path, 'run', now)


def test_default_bag_name_is_rosbag2_timestamp() -> None:
    assert default_bag_name(datetime.datetime(2026, 12, 11, 23, 59, 59)) == \
        'rosbag2_2026_12_11-23_59_59'


def test_subscription_qos_follows_publishers() -> None:
    reliable_latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                  durability=DurabilityPolicy.TRANSIENT_LOCAL)
    best_effort = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.VOLATILE)
    qos = subscription_qos([reliable_latched])
    assert qos.reliability == ReliabilityPolicy.RELIABLE
    assert qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
    qos = subscription_qos([reliable_latched, best_effort])
    assert qos.reliability == ReliabilityPolicy.BEST_EFFORT
    assert qos.durability == DurabilityPolicy.VOLATILE


def test_recorded_bag_matches_what_was_published(domain_id: int, node_processes: Any,
                                                 tmp_path: Path) -> None:
    bag = tmp_path / 'bags' / 'run1'
    published: dict[str, list[int]] = {t: [] for t in TYPES}
    with TestNode(domain_id, name='recorder_probe') as probe:
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        path_pub = probe.create_publisher(PathMsg, PATH, latched)
        odom_pub = probe.create_publisher(Odometry, ODOM, 10)
        cmd_pub = probe.create_publisher(
            Twist, CMD, QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        diag_pub = probe.create_publisher(DiagnosticArray, DIAG, 10)
        # The path is published before the recorder exists: only transient-local delivers it.
        path_pub.publish(path_msg(7, poses=12))
        published[PATH].append(7)
        probe.spin_once(0.0)

        recorder = node_processes.start(
            'recorder', params={'topics': TOPICS, 'output_dir': str(bag.parent),
                                'bag_name': bag.name},
            ros_args=['-r', f'__ns:={NS}'])
        for pub in (path_pub, odom_pub, cmd_pub, diag_pub):
            assert probe.wait_for_subscribers(pub, timeout=WAIT), recorder.describe()
        assert (bag / 'metadata.yaml').is_file()  # written at start, before any message

        start = time.monotonic()
        for seq in range(100):  # 2 s of odometry at 50 Hz
            odom_pub.publish(odom_msg(seq))
            published[ODOM].append(seq)
            if seq % 5 == 0:
                cmd_pub.publish(twist_msg(seq // 5))
                published[CMD].append(seq // 5)
            if seq % 20 == 0:
                diag_pub.publish(diag_msg(seq // 20))
                published[DIAG].append(seq // 20)
            probe.wait_for(lambda: time.monotonic() >= start + 0.02 * (seq + 1), timeout=1.0)

        # A topic that appears only now, while the recorder runs, is recorded too.
        late_pub = probe.create_publisher(PathMsg, LATE, 10)
        assert probe.wait_for_subscribers(late_pub, timeout=WAIT), recorder.describe()
        for seq in range(5):
            late_pub.publish(path_msg(seq, poses=3))
            published[LATE].append(seq)

        expected = {t: len(s) for t, s in published.items()}
        # metadata.yaml is rewritten after every flush: wait until it counts everything.
        assert probe.wait_for(lambda: metadata_counts(bag) == expected, timeout=WAIT), \
            (metadata_counts(bag), expected, recorder.output())
        assert recorder.stop(sig=signal.SIGINT) == 0, recorder.describe()

    # metadata.yaml, as rosbag2 (version 9) writes it.
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert info['relative_file_paths'] == ['run1_0.mcap']
    assert info['message_count'] == sum(expected.values())
    assert info['files'][0]['message_count'] == sum(expected.values())
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    assert 1.9e9 < info['duration']['nanoseconds'] < 30e9
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert set(topics) == set(TYPES)
    for name, entry in topics.items():
        meta = entry['topic_metadata']
        assert meta['type'] == TYPES[name] and meta['serialization_format'] == 'cdr'
        assert meta['type_description_hash'] == jazzy.hash_rihs01(TYPES[name])
        assert entry['message_count'] == expected[name]
        assert len(meta['offered_qos_profiles']) == 1
    assert topics[PATH]['topic_metadata']['offered_qos_profiles'][0]['durability'] == \
        'transient_local'
    assert topics[CMD]['topic_metadata']['offered_qos_profiles'][0]['reliability'] == \
        'best_effort'
    assert topics[ODOM]['topic_metadata']['offered_qos_profiles'][0]['reliability'] == \
        'reliable'

    # rosbags decodes every message, with the definitions stored in the bag.
    assert read_rosbags(bag) == published

    # mcap + mcap_ros2 decode the same, and the summary counts agree.
    seqs, summary, channels = read_mcap(bag / 'run1_0.mcap')
    assert seqs == published
    by_id = {c.id: c.topic for c in summary.channels.values()}
    assert {by_id[i]: n for i, n in summary.statistics.channel_message_counts.items()} == \
        expected
    for name, metadata in channels.items():
        assert metadata['topic_type_hash'] == jazzy.hash_rihs01(TYPES[name])
        profiles = yaml.safe_load(metadata['offered_qos_profiles'])
        assert profiles == topics[name]['topic_metadata']['offered_qos_profiles']


def test_sigterm_finishes_bag_and_existing_bag_is_refused(domain_id: int, node_processes: Any,
                                                          tmp_path: Path) -> None:
    bag = tmp_path / 'term'
    params = {'topics': ['/diagnostics'], 'output_dir': str(tmp_path), 'bag_name': 'term'}
    with TestNode(domain_id, name='sigterm_probe') as probe:
        pub = probe.create_publisher(DiagnosticArray, DIAG, 10)
        recorder = node_processes.start('recorder', params=params)
        assert probe.wait_for_subscribers(pub, timeout=WAIT), recorder.describe()
        for seq in range(10):
            pub.publish(diag_msg(seq))
        assert probe.wait_for(lambda: metadata_counts(bag) == {DIAG: 10}, timeout=WAIT), \
            recorder.output()
        assert recorder.stop(sig=signal.SIGTERM) == 0, recorder.describe()
    seqs, summary, _ = read_mcap(bag / 'term_0.mcap')
    assert seqs == {DIAG: list(range(10))} and summary.statistics.message_count == 10
    assert read_rosbags(bag) == {DIAG: list(range(10))}

    # A second recorder must not overwrite the bag: it exits 1, says why and offers a name.
    again = node_processes.start('recorder', params=params)
    assert again.wait(timeout=WAIT) == 1, again.describe()
    assert 'already exists' in again.output()
    offer = re.search(r'bag_name:=(term_\d{4}_\d\d_\d\d-\d\d_\d\d_\d\d)\b', again.output())
    assert offer and not (tmp_path / offer.group(1)).exists(), again.output()
    assert read_mcap(bag / 'term_0.mcap')[0] == {DIAG: list(range(10))}


@pytest.mark.parametrize('type_name', sorted(set(TYPES.values())))
def test_message_definition_parses_like_rosbag2(type_name: str) -> None:
    """Rosbags rebuilds each type from our definition text with the same hash as Jazzy's."""
    from rosbags.typesys import get_types_from_msg

    text = bagio.message_definition(type_name)
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(text, type_name))
    assert store.hash_rihs01(type_name) == get_typestore(Stores.ROS2_JAZZY).hash_rihs01(
        type_name)
    assert bagio.type_description_hash(type_name) == store.hash_rihs01(type_name)


def start_sim_time_recorder(node_processes: Any, bag: Path) -> Any:
    """Start a recorder of the diagnostics into ``bag`` with use_sim_time."""
    return node_processes.start('recorder', params={
        'topics': [DIAG], 'output_dir': str(bag.parent), 'bag_name': bag.name,
        'use_sim_time': True})


def decoded_log_times(path: Path) -> dict[int, int]:
    """Return each message's log time by its sequence number (one topic, mcap_ros2)."""
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        return {seq_of(channel.topic, decoded): message.log_time
                for _, channel, message, decoded in reader.iter_decoded_messages()}


def test_sim_time_log_times_are_all_on_the_clock(domain_id: int, node_processes: Any,
                                                 tmp_path: Path) -> None:
    """
    With use_sim_time every log time is on the simulated clock, also before it starts.

    Messages received before the first /clock message are held and written with the first
    clock time (they used to keep their wall-clock receive time: a bag 1.8e18 ns long).
    """
    from rosgraph_msgs.msg import Clock

    bag = tmp_path / 'sim'
    clock_ns = 1_000_000_000_000  # simulated t = 1000 s, far from the wall clock
    early, late = 10, 20
    with TestNode(domain_id, name='sim_time_probe') as probe:
        clock_pub = probe.create_publisher(Clock, '/clock', 10)
        pub = probe.create_publisher(DiagnosticArray, DIAG, 10)
        recorder = start_sim_time_recorder(node_processes, bag)
        assert probe.wait_for_subscribers(clock_pub, timeout=WAIT), recorder.describe()
        assert probe.wait_for_subscribers(pub, timeout=WAIT), recorder.describe()

        for seq in range(early):  # no /clock yet: the recorder's clock reads 0
            pub.publish(diag_msg(seq))
        assert recorder.wait_for_output('holding messages until the first /clock',
                                        timeout=WAIT), recorder.describe()

        def tick(ticks: int, then: Any = None) -> None:
            nonlocal clock_ns
            for k in range(ticks):
                clock_ns += 10_000_000
                clock_pub.publish(Clock(clock=Time(sec=clock_ns // 10**9,
                                                   nanosec=clock_ns % 10**9)))
                if then is not None:
                    then(k)
                probe.spin_once(0.01)

        first = clock_ns + 10_000_000
        tick(30)  # the clock starts and runs before the next messages
        tick(late, lambda k: pub.publish(diag_msg(early + k)))
        last = clock_ns
        assert probe.wait_for(lambda: metadata_counts(bag) == {DIAG: early + late},
                              timeout=WAIT), (metadata_counts(bag), recorder.output())
        assert recorder.stop() == 0, recorder.describe()
    assert 'messages held until the clock started' in recorder.output(), recorder.output()

    log_times = decoded_log_times(bag / 'sim_0.mcap')
    assert sorted(log_times) == list(range(early + late))
    assert all(first <= t <= last for t in log_times.values()), log_times
    # The held messages come first, at the time the clock started.
    assert max(log_times[s] for s in range(early)) <= \
        min(log_times[s] for s in range(early, early + late)), log_times
    info = bagio.read_metadata(bag)
    start = info['starting_time']['nanoseconds_since_epoch']
    duration = info['duration']['nanoseconds']
    assert start == min(log_times.values()) and first <= start <= last, (start, first, last)
    assert duration == max(log_times.values()) - start
    assert 0 < duration <= last - first < 60 * 10**9, duration
    assert info['message_count'] == early + late


def test_sim_time_without_clock_keeps_receive_times(domain_id: int, node_processes: Any,
                                                    tmp_path: Path) -> None:
    """Messages held for a clock that never comes are written on shutdown, on the wall clock."""
    bag = tmp_path / 'noclock'
    with TestNode(domain_id, name='no_clock_probe') as probe:
        pub = probe.create_publisher(DiagnosticArray, DIAG, 10)
        recorder = start_sim_time_recorder(node_processes, bag)
        assert probe.wait_for_subscribers(pub, timeout=WAIT), recorder.describe()
        before = time.time_ns()
        for seq in range(5):
            pub.publish(diag_msg(seq))
        assert recorder.wait_for_output('holding messages until the first /clock',
                                        timeout=WAIT), recorder.describe()
        assert recorder.stop(sig=signal.SIGTERM) == 0, recorder.describe()
        after = time.time_ns()
    # The stop may come before the last messages were received (the probe cannot see what
    # the recorder holds): what was held is written, and every count agrees.
    written = re.search(r'no /clock message came: wrote (\d+) held messages', recorder.output())
    assert written, recorder.output()
    held = int(written.group(1))
    assert 1 <= held <= 5, recorder.output()
    log_times = decoded_log_times(bag / 'noclock_0.mcap')
    assert sorted(log_times) == list(range(held))
    assert all(before <= t <= after for t in log_times.values()), (before, log_times, after)
    assert metadata_counts(bag) == {DIAG: held}


def test_held_messages_are_bounded_oldest_dropped(domain_id: int, tmp_path: Path,
                                                  monkeypatch: Any) -> None:
    """Beyond the bound the oldest held message is dropped (in process, no /clock)."""
    from rclpy.parameter import Parameter
    from rclpy.serialization import serialize_message

    from mpc_follower.nodes import recorder_node as recorder_module

    monkeypatch.setattr(recorder_module, 'PENDING_MAX_MESSAGES', 3)
    bag = tmp_path / 'bounded'
    with TestNode(domain_id, name='bounded_probe') as probe:
        node = recorder_module.Recorder(context=probe.context, parameter_overrides=[
            Parameter('use_sim_time', value=True), Parameter('topics', value=[DIAG]),
            Parameter('output_dir', value=str(tmp_path)),
            Parameter('bag_name', value=bag.name)])
        try:
            node.writer.add_topic(DIAG, TYPES[DIAG], [])
            for seq in range(5):
                stamp = 1_000_000_000 * (seq + 1)
                node._on_message(DIAG, serialize_message(diag_msg(seq)),
                                 {'received_timestamp': stamp, 'source_timestamp': stamp})
            assert node.writer.message_count == 0   # nothing written before the clock
            node.close()
        finally:
            node.destroy_node()
    log_times = decoded_log_times(bag / 'bounded_0.mcap')
    assert log_times == {seq: 1_000_000_000 * (seq + 1) for seq in (2, 3, 4)}
    assert metadata_counts(bag) == {DIAG: 3}
