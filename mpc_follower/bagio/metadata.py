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

"""A bag's ``metadata.yaml`` (rosbag2 version 9): topics, files, building, writing, reading."""

from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
from typing import Any, Mapping, Sequence

from mcap.writer import Writer
import yaml

from mpc_follower.bagio.constants import (METADATA_FILE, METADATA_VERSION, ROS_DISTRO,
                                          SERIALIZATION_FORMAT, STORAGE_IDENTIFIER)


@dataclass
class TopicInfo:
    """One recorded topic: what metadata.yaml and the MCAP channel say about it."""

    name: str
    type_name: str
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_description_hash: str = ''
    message_count: int = 0
    serialization_format: str = SERIALIZATION_FORMAT


@dataclass
class FileInfo:
    """One storage file of a bag, with the time range and count of its messages."""

    path: str
    message_count: int = 0
    start_ns: int = 0
    end_ns: int = 0

    def add(self, log_time: int) -> None:
        """Count one message received at ``log_time`` (ns)."""
        if self.message_count == 0:
            self.start_ns = self.end_ns = log_time
        else:
            self.start_ns = min(self.start_ns, log_time)
            self.end_ns = max(self.end_ns, log_time)
        self.message_count += 1

    @property
    def duration_ns(self) -> int:
        """Return the time from the first to the last message (ns)."""
        return max(0, self.end_ns - self.start_ns)


def build_metadata(topics: Sequence[TopicInfo], files: Sequence[FileInfo],
                   custom_data: Mapping[str, str] | None = None) -> dict[str, Any]:
    """Return the ``metadata.yaml`` document (rosbag2 version 9) of a bag."""
    counted = [f for f in files if f.message_count > 0]
    start = min((f.start_ns for f in counted), default=0)
    end = max((f.end_ns for f in counted), default=0)
    return {'rosbag2_bagfile_information': {
        'version': METADATA_VERSION,
        'storage_identifier': STORAGE_IDENTIFIER,
        'duration': {'nanoseconds': max(0, end - start)},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(f.message_count for f in files),
        'topics_with_message_count': [
            {'topic_metadata': {
                'name': t.name,
                'type': t.type_name,
                'serialization_format': t.serialization_format,
                'offered_qos_profiles': [dict(p) for p in t.offered_qos_profiles],
                'type_description_hash': t.type_description_hash,
            }, 'message_count': t.message_count}
            for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f.path for f in files],
        'files': [
            {'path': f.path,
             'starting_time': {'nanoseconds_since_epoch': f.start_ns},
             'duration': {'nanoseconds': f.duration_ns},
             'message_count': f.message_count}
            for f in files],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ROS_DISTRO,
    }}


class _IndentedDumper(yaml.SafeDumper):
    """Indent sequences inside mappings, as yaml-cpp (and so rosbag2) does."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        super().increase_indent(flow, False)


def dump_metadata(metadata: Mapping[str, Any]) -> str:
    """Return a metadata document as YAML text, keys in rosbag2's order."""
    return yaml.dump(dict(metadata), Dumper=_IndentedDumper, default_flow_style=False,
                     sort_keys=False)


def write_metadata(bag_dir: Path, metadata: Mapping[str, Any]) -> None:
    """Write ``metadata.yaml`` atomically (a kill never leaves half a file)."""
    path = Path(bag_dir) / METADATA_FILE
    tmp = path.with_name(f'.{METADATA_FILE}.tmp')
    with open(tmp, 'w', encoding='utf-8') as stream:
        stream.write(dump_metadata(metadata))
        stream.flush()
    os.replace(tmp, path)


def read_metadata(bag_dir: Path) -> dict[str, Any] | None:
    """Return the ``rosbag2_bagfile_information`` mapping of a bag, or None if unreadable."""
    try:
        document = yaml.safe_load((Path(bag_dir) / METADATA_FILE).read_text('utf-8'))
    except (OSError, yaml.YAMLError):
        return None
    if not isinstance(document, Mapping):
        return None
    info = document.get('rosbag2_bagfile_information')
    return dict(info) if isinstance(info, Mapping) else None


def add_rosbag2_record(writer: Writer, metadata: Mapping[str, Any]) -> None:
    """Add the ``rosbag2`` MCAP metadata record (the serialized bag metadata) to a file."""
    writer.add_metadata(name='rosbag2', data={
        'serialized_metadata': dump_metadata(metadata['rosbag2_bagfile_information']),
        'ROS_DISTRO': ROS_DISTRO})


def bag_storage_files(bag_dir: Path) -> list[Path]:
    """Return a bag's MCAP files: those metadata.yaml lists that exist, else every *.mcap."""
    bag_dir = Path(bag_dir)
    old = read_metadata(bag_dir) or {}
    listed = [bag_dir / str(p) for p in old.get('relative_file_paths') or []]
    files = [p for p in listed if p.is_file()]
    return files or sorted(p for p in bag_dir.glob('*.mcap') if p.is_file())
