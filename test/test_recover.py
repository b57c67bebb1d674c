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
Recovery of bags whose recorder was killed, checked with readers we did not write.

The live test SIGKILLs a recorder that records 50 Hz Odometry and runs the ``recover``
console script on the bag; the offline tests cut a finished bag at many byte offsets and
check that exactly the messages of the chunks before the cut come back (the chunk bounds
are read from the complete file's index by the mcap library).
"""

from __future__ import annotations

from pathlib import Path
import shutil
import signal
import subprocess
import time
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from nav_msgs.msg import Odometry
import pytest
from rclpy.serialization import serialize_message
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import find_executable, ros_env, TestNode
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.typesys import get_typestore, Stores

from mpc_follower import bagio
from mpc_follower.bagio import recovery as bag_recovery

ODOM = '/odom'
RATE = 50.0
WAIT = 20.0


def odom_msg(seq: int) -> Odometry:
    msg = Odometry()
    msg.header.frame_id = 'odom'
    msg.child_frame_id = f'base_link/{seq}'
    msg.pose.pose.position.x = 0.5 * seq
    msg.pose.covariance[35] = float(seq)
    return msg


def odom_seq(msg: Any) -> int:
    """Return the sequence number of a decoded Odometry, checking every encoded field."""
    seq = int(msg.child_frame_id.split('/')[1])
    assert msg.header.frame_id == 'odom'
    assert msg.pose.pose.position.x == 0.5 * seq and msg.pose.covariance[35] == seq
    return seq


def rosbags_seqs(bag: Path) -> list[int]:
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([bag], default_typestore=jazzy) as reader:
        assert [c.topic for c in reader.connections] == [ODOM]
        assert reader.connections[0].digest == jazzy.hash_rihs01('nav_msgs/msg/Odometry')
        seqs = [odom_seq(reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages()]
        assert reader.connections[0].msgcount == len(seqs)  # from metadata.yaml
        return seqs


def mcap_seqs(path: Path) -> list[int]:
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        seqs = [odom_seq(m) for _, _, _, m in reader.iter_decoded_messages()]
        assert summary.statistics.message_count == len(seqs)
    return seqs


def metadata_count(bag: Path) -> int:
    info = bagio.read_metadata(bag) or {}
    return int(info.get('message_count') or 0)


def run_recover(bag: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([find_executable('recover'), str(bag)], env=env, timeout=60,
                          stdin=subprocess.DEVNULL, capture_output=True, text=True)


# --------------------------------------------------------------------------- live


def test_sigkilled_recorder_bag_is_recovered(domain_id: int, node_processes: Any,
                                             tmp_path: Path) -> None:
    bag = tmp_path / 'killed'
    with TestNode(domain_id, name='recover_probe') as probe:
        pub = probe.create_publisher(Odometry, ODOM, 10)
        recorder = node_processes.start(
            'recorder', params={'topics': [ODOM], 'output_dir': str(tmp_path),
                                'bag_name': bag.name})
        assert probe.wait_for_subscribers(pub, timeout=WAIT), recorder.describe()
        # 3 s of odometry at 50 Hz, then a kill at a moment unrelated to the recorder's
        # flush timer.
        start = time.monotonic()
        for published in range(1, 151):
            pub.publish(odom_msg(published - 1))
            while time.monotonic() < start + published / RATE:
                probe.spin_once(0.002)
        recorder.send_signal(signal.SIGKILL)
        assert recorder.wait(timeout=WAIT) == -signal.SIGKILL
    published_before_kill = published

    mcap_path = bag / 'killed_0.mcap'
    original = mcap_path.read_bytes()
    # The killed file has no summary and footer: neither reader can open it as it is.
    with pytest.raises(McapError):
        mcap_seqs(mcap_path)
    with pytest.raises(AnyReaderError):
        rosbags_seqs(bag)
    # metadata.yaml is there (written periodically) and counts what was flushed.
    assert RATE <= metadata_count(bag) <= published_before_kill

    result = run_recover(bag, ros_env(domain_id))
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'recovered' in result.stdout
    backup = bag / 'killed_0.mcap.truncated'
    assert backup.read_bytes() == original

    seqs = rosbags_seqs(bag)
    # Everything up to about the last flush is back, in order, without gaps.
    assert seqs == list(range(len(seqs)))
    assert len(seqs) >= published_before_kill - RATE * 1.0, (len(seqs), published_before_kill)
    assert mcap_seqs(mcap_path) == seqs
    info = bagio.read_metadata(bag)
    assert info['message_count'] == len(seqs)
    assert info['topics_with_message_count'][0]['message_count'] == len(seqs)
    assert f'{len(seqs)} messages' in result.stdout
    print(f'published {published_before_kill}, recovered {len(seqs)} '
          f'({published_before_kill - len(seqs)} lost)')


# --------------------------------------------------------------------------- offline


def write_bag(bag: Path, count: int, flush_every: int) -> None:
    """Write ``count`` Odometry messages 20 ms apart, flushing like the recorder's timer."""
    writer = bagio.BagWriter(bag)
    qos = bagio.qos_dict(history='unknown', depth=0, reliability='reliable',
                         durability='volatile')
    writer.add_topic(ODOM, 'nav_msgs/msg/Odometry', [qos])
    t0 = 1_700_000_000_000_000_000
    for seq in range(count):
        stamp = t0 + seq * 20_000_000
        writer.write(ODOM, serialize_message(odom_msg(seq)), stamp, stamp - 1000)
        if (seq + 1) % flush_every == 0:
            writer.flush()
    writer.close()


def complete_chunk_messages(path: Path, cut: int) -> int:
    """Return how many messages lie in chunks (and records) wholly before byte ``cut``."""
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    ends = [c.message_end_time for c in summary.chunk_indexes
            if c.chunk_start_offset + c.chunk_length <= cut]
    if not ends:
        return 0
    return (max(ends) - 1_700_000_000_000_000_000) // 20_000_000 + 1


@pytest.fixture(name='finished_bag', scope='module')
def finished_bag_fixture(tmp_path_factory: Any) -> Path:
    bag = tmp_path_factory.mktemp('finished') / 'full'
    write_bag(bag, count=300, flush_every=12)
    return bag


def test_cut_bags_recover_every_complete_chunk(finished_bag: Path, tmp_path: Path) -> None:
    data = (finished_bag / 'full_0.mcap').read_bytes()
    with open(finished_bag / 'full_0.mcap', 'rb') as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    assert len(chunks) == 25
    # Cut right at, just before and just after chunk ends, inside chunks, in the summary.
    cuts = set()
    for chunk in chunks[::3]:
        end = chunk.chunk_start_offset + chunk.chunk_length
        cuts.update({end - 1, end, end + 5, chunk.chunk_start_offset + 20})
    cuts.update({len(data) - 8, len(data) - 40, len(data) - 400})
    for cut in sorted(cuts):
        bag = tmp_path / f'cut{cut}'
        bag.mkdir()
        shutil.copy(finished_bag / 'metadata.yaml', bag / 'metadata.yaml')
        (bag / 'full_0.mcap').write_bytes(data[:cut])
        expected = complete_chunk_messages(finished_bag / 'full_0.mcap', cut)
        if expected == 0:
            with pytest.raises(bagio.RecoveryError, match='no complete message'):
                bagio.recover_bag(bag)
            assert (bag / 'full_0.mcap').read_bytes() == data[:cut]  # left untouched
            continue
        results = bagio.recover_bag(bag).files
        assert [r.file.message_count for r in results] == [expected], cut
        seqs = rosbags_seqs(bag)
        assert seqs == list(range(expected)), cut
        assert mcap_seqs(bag / 'full_0.mcap') == seqs
        assert metadata_count(bag) == expected
        assert (bag / 'full_0.mcap.truncated').read_bytes() == data[:cut]


def test_recover_leaves_complete_bag_alone(finished_bag: Path, tmp_path: Path) -> None:
    bag = tmp_path / 'full'
    shutil.copytree(finished_bag, bag)
    (bag / 'metadata.yaml').unlink()  # e.g. killed after the footer, before the metadata
    before = (bag / 'full_0.mcap').read_bytes()
    result = run_recover(bag, ros_env(0))
    assert result.returncode == 0, result.stderr
    assert 'already complete' in result.stdout
    assert (bag / 'full_0.mcap').read_bytes() == before
    assert not (bag / 'full_0.mcap.truncated').exists()
    assert metadata_count(bag) == 300 and rosbags_seqs(bag) == list(range(300))


def test_recover_fails_clearly_when_nothing_is_readable(tmp_path: Path) -> None:
    empty = tmp_path / 'empty'
    empty.mkdir()
    result = run_recover(empty, ros_env(0))
    assert result.returncode == 1 and 'no .mcap file' in result.stderr

    garbage = tmp_path / 'garbage'
    garbage.mkdir()
    (garbage / 'garbage_0.mcap').write_bytes(b'not an mcap file at all')
    result = run_recover(garbage, ros_env(0))
    assert result.returncode == 1 and 'not an MCAP file' in result.stderr

    result = run_recover(tmp_path / 'missing', ros_env(0))
    assert result.returncode == 1 and 'not a bag directory' in result.stderr


def cut_bag(finished_bag: Path, bag: Path, keep: float = 0.6) -> bytes:
    """Copy the finished bag to ``bag`` with its MCAP file cut (a killed recorder)."""
    bag.mkdir()
    shutil.copy(finished_bag / 'metadata.yaml', bag / 'metadata.yaml')
    data = (finished_bag / 'full_0.mcap').read_bytes()[:int(
        (finished_bag / 'full_0.mcap').stat().st_size * keep)]
    (bag / 'full_0.mcap').write_bytes(data)
    return data


def test_recovery_interrupted_before_its_replace_can_be_run_again(
        finished_bag: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bag = tmp_path / 'cut'
    data = cut_bag(finished_bag, bag)
    expected = complete_chunk_messages(finished_bag / 'full_0.mcap', len(data))
    real_replace = bag_recovery.os.replace

    def killed(src: Any, dst: Any) -> None:
        if str(src).endswith('.recovering'):
            raise KeyboardInterrupt('killed before the rewrite was put in place')
        real_replace(src, dst)

    monkeypatch.setattr(bag_recovery.os, 'replace', killed)
    with pytest.raises(KeyboardInterrupt):
        bagio.recover_bag(bag)
    monkeypatch.setattr(bag_recovery.os, 'replace', real_replace)
    # The original is still in place (and linked to the backup name).
    assert (bag / 'full_0.mcap').read_bytes() == data
    assert (bag / 'full_0.mcap.truncated').read_bytes() == data
    result = run_recover(bag, ros_env(0))
    assert result.returncode == 0, result.stdout + result.stderr
    assert rosbags_seqs(bag) == list(range(expected))
    assert (bag / 'full_0.mcap.truncated').read_bytes() == data
    assert not (bag / 'full_0.mcap.truncated.1').exists()     # no second, equal backup
    assert not (bag / 'full_0.mcap.recovering').exists()


def test_leftovers_of_an_older_interrupted_recovery_are_put_back(
        finished_bag: Path, tmp_path: Path) -> None:
    # Killed between the two renames of the old order: only the backup and the rewrite.
    bag = tmp_path / 'cut'
    data = cut_bag(finished_bag, bag)
    expected = complete_chunk_messages(finished_bag / 'full_0.mcap', len(data))
    (bag / 'full_0.mcap').rename(bag / 'full_0.mcap.truncated')
    (bag / 'full_0.mcap.recovering').write_bytes(data[:len(data) // 3])   # half written
    result = run_recover(bag, ros_env(0))
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'recovered' in result.stdout
    assert rosbags_seqs(bag) == list(range(expected))
    assert (bag / 'full_0.mcap.truncated').read_bytes() == data
    assert metadata_count(bag) == expected


def test_unreadable_file_of_a_multi_file_bag_is_reported(finished_bag: Path,
                                                         tmp_path: Path) -> None:
    bag = tmp_path / 'multi'
    shutil.copytree(finished_bag, bag)
    (bag / 'full_1.mcap').write_bytes(b'not an mcap file at all')
    info = bagio.read_metadata(bag)
    info['relative_file_paths'] = ['full_0.mcap', 'full_1.mcap']
    bagio.write_metadata(bag, {'rosbag2_bagfile_information': info})
    recovery = bagio.recover_bag(bag)
    assert [r.path.name for r in recovery.files] == ['full_0.mcap']
    assert [(p.name, 'not an MCAP file' in why) for p, why in recovery.skipped] == [
        ('full_1.mcap', True)]
    assert bagio.read_metadata(bag)['relative_file_paths'] == ['full_0.mcap']
    bagio.write_metadata(bag, {'rosbag2_bagfile_information': info})
    result = run_recover(bag, ros_env(0))
    assert result.returncode == 0, result.stderr
    assert 'full_1.mcap: SKIPPED' in result.stdout and 'not an MCAP file' in result.stdout
