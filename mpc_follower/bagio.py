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
Write, read and recover rosbag2 bags in MCAP storage, without rclpy.

A bag is a directory ``<bag>/`` holding ``metadata.yaml`` (rosbag2 metadata version 9, as
Jazzy's ``ros2 bag record -s mcap`` writes it) and ``<bag>_0.mcap`` (profile ``ros2``,
schema encoding ``ros2msg``, message encoding ``cdr``). Messages are written as the
serialized CDR bytes taken from the middleware, so nothing here decodes a message.

Message definitions come from the ``share/<pkg>/msg/<Type>.msg`` files of the installed
interface packages, with their nested types appended the way rosbag2 does it (a line of 80
``=``, then ``MSG: pkg/Type``, then that type's text). Type hashes (``RIHS01_...``) come
from the ``share/<pkg>/msg/<Type>.json`` type descriptions that the interface packages ship.

``recover_bag`` rewrites a bag whose recorder was killed (no summary or footer, maybe a
partial last chunk) into a valid one holding every complete record.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import importlib
from io import BytesIO
import json
import os
from pathlib import Path
import re
import shutil
import struct
import sys
from typing import Any, BinaryIO, Mapping, Sequence

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (Attachment, Channel, Chunk, Header, Message, Metadata,
                          Schema)
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, LIBRARY_IDENTIFIER, Writer
import yaml

from mpc_follower import __version__

ROS_DISTRO = 'jazzy'
METADATA_VERSION = 9
STORAGE_IDENTIFIER = 'mcap'
PROFILE = 'ros2'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
SERIALIZATION_FORMAT = 'cdr'
METADATA_FILE = 'metadata.yaml'
LIBRARY = f'mpc_follower/{__version__}; {LIBRARY_IDENTIFIER}'
# Small chunks bound what a SIGKILL can lose (the chunk being filled) and what a reader must
# decompress at once; 64 KiB holds ~90 Odometry messages.
DEFAULT_CHUNK_SIZE = 64 * 1024
# rosbag2 writes an infinite QoS duration as this (sec, nsec) pair.
INFINITE_DURATION_NS = 9223372036854775807

_MAGIC = b'\x89MCAP0\r\n'
_RECORD_HEAD = struct.Struct('<BQ')
_DELIMITER = '=' * 80
_PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})
# A field's type at the start of a line: 'pkg/Type', 'Type', with an optional array suffix.
_FIELD_TYPE = re.compile(r'^\s*([A-Za-z][A-Za-z0-9_/]*)(?:\[[^\]]*\])?\s+', re.MULTILINE)
_TYPE_NAME = re.compile(r'^([A-Za-z][A-Za-z0-9_]*)/(?:([A-Za-z][A-Za-z0-9_]*)/)?'
                        r'([A-Za-z][A-Za-z0-9_]*)$')
_MAX_DEPTH = 50


class DefinitionNotFoundError(LookupError):
    """No ``.msg`` file could be found for a message type."""


class RecoveryError(RuntimeError):
    """A bag could not be recovered (no MCAP file, or nothing readable in it)."""


# --------------------------------------------------------------------------- definitions


def find_share_directory(package: str) -> Path:
    """
    Return ``share/<package>`` of an installed ROS package.

    Uses the ament index (``AMENT_PREFIX_PATH``) when it is set, and otherwise the prefix of
    this Python environment, where the ros-jazzy wheels install their ``share/`` folders.
    Raises DefinitionNotFoundError if the package is nowhere.
    """
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(package))
    except (ImportError, LookupError, OSError, ValueError):
        pass
    for prefix in [*prefixes, sys.prefix]:
        candidate = Path(prefix) / 'share' / package
        if candidate.is_dir():
            return candidate
    raise DefinitionNotFoundError(f'package {package!r} not found (AMENT_PREFIX_PATH, '
                                  f'{sys.prefix}/share)')


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """
    Split ``pkg/msg/Type`` or ``pkg/Type`` into ``(pkg, 'msg', Type)``.

    Raises ValueError for anything else.
    """
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise ValueError(f'not a ROS type name: {type_name!r}')
    package, namespace, name = match.groups()
    return package, namespace or 'msg', name


def _interface_file(type_name: str, suffix: str) -> Path:
    package, namespace, name = split_type_name(type_name)
    path = find_share_directory(package) / namespace / f'{name}{suffix}'
    if not path.is_file():
        raise DefinitionNotFoundError(f'no {path.name} for {type_name} in {path.parent}')
    return path


def msg_dependencies(text: str, package: str) -> list[str]:
    """
    Return the nested message types a ``.msg`` text uses, as sorted ``pkg/Type`` names.

    Primitive types are skipped, a type without package is in ``package`` (except a bare
    ``Header``, which is ``std_msgs/Header``), and comment lines are ignored.
    """
    dependencies = set()
    for match in _FIELD_TYPE.finditer(text):
        base = match.group(1)
        if base in _PRIMITIVE_TYPES:
            continue
        if '/' in base:
            parts = base.split('/')
            dependencies.add(f'{parts[0]}/{parts[-1]}')
        elif base == 'Header':
            dependencies.add('std_msgs/Header')
        else:
            dependencies.add(f'{package}/{base}')
    return sorted(dependencies)


def message_definition(type_name: str) -> str:
    """
    Return the full ``ros2msg`` definition text of a message type, as rosbag2 stores it.

    The type's own ``.msg`` text, then for each nested type (depth first, each once) a
    newline, a line of 80 ``=``, a line ``MSG: pkg/Type`` and that type's ``.msg`` text.
    Raises DefinitionNotFoundError if a ``.msg`` file is missing.
    """
    seen: set[str] = set()

    def expand(name: str, depth: int) -> str:
        if depth <= 0:
            raise DefinitionNotFoundError(f'message definition of {type_name} nests too deep')
        package = split_type_name(name)[0]
        text = _interface_file(name, '.msg').read_text(encoding='utf-8')
        result = text
        for dependency in msg_dependencies(text, package):
            if dependency not in seen:
                seen.add(dependency)
                result += f'\n{_DELIMITER}\nMSG: {dependency}\n' + expand(dependency, depth - 1)
        return result

    return expand(type_name, _MAX_DEPTH)


def type_description_hash(type_name: str) -> str:
    """Return the ``RIHS01_<hex>`` type hash of a type from its shipped ``.json``, or ''."""
    package, namespace, name = split_type_name(type_name)
    full_name = f'{package}/{namespace}/{name}'
    try:
        description = json.loads(_interface_file(type_name, '.json').read_text('utf-8'))
    except (DefinitionNotFoundError, OSError, ValueError):
        return ''
    for entry in description.get('type_hashes', []):
        if entry.get('type_name') == full_name:
            return str(entry.get('hash_string', ''))
    return ''


# --------------------------------------------------------------------------- QoS


def duration_dict(nanoseconds: int) -> dict[str, int]:
    """Return a QoS duration as rosbag2's ``{'sec', 'nsec'}`` mapping."""
    sec, nsec = divmod(int(nanoseconds), 1_000_000_000)
    if nanoseconds >= INFINITE_DURATION_NS:
        sec, nsec = divmod(INFINITE_DURATION_NS, 1_000_000_000)
    return {'sec': sec, 'nsec': nsec}


def qos_dict(*, history: str, depth: int, reliability: str, durability: str,
             deadline_ns: int = INFINITE_DURATION_NS, lifespan_ns: int = INFINITE_DURATION_NS,
             liveliness: str = 'automatic',
             liveliness_lease_duration_ns: int = INFINITE_DURATION_NS,
             avoid_ros_namespace_conventions: bool = False) -> dict[str, Any]:
    """
    Return one offered QoS profile as rosbag2 (metadata version 9) serializes it.

    Policy names are the lower-case rmw names ('keep_last', 'reliable', 'best_effort',
    'transient_local', 'volatile', 'automatic', 'unknown', ...).
    """
    return {
        'history': history.lower(),
        'depth': int(depth),
        'reliability': reliability.lower(),
        'durability': durability.lower(),
        'deadline': duration_dict(deadline_ns),
        'lifespan': duration_dict(lifespan_ns),
        'liveliness': liveliness.lower(),
        'liveliness_lease_duration': duration_dict(liveliness_lease_duration_ns),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }


def qos_profiles_yaml(profiles: Sequence[Mapping[str, Any]]) -> str:
    """Return offered QoS profiles as the YAML string of the MCAP channel metadata."""
    if not profiles:
        return ''
    return yaml.safe_dump([dict(p) for p in profiles], default_flow_style=False,
                          sort_keys=False).strip()


def parse_qos_profiles(value: Any) -> list[dict[str, Any]]:
    """Return offered QoS profiles from a YAML string or a list (either metadata style)."""
    if isinstance(value, str):
        if not value.strip():
            return []
        try:
            value = yaml.safe_load(value)
        except yaml.YAMLError:
            return []
    if not isinstance(value, list):
        return []
    return [dict(p) for p in value if isinstance(p, Mapping)]


# --------------------------------------------------------------------------- metadata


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


def message_class(type_name: str) -> Any:
    """Return the installed Python class of a ROS message type (``pkg/msg/Type``, ``pkg/Type``)."""
    package, namespace, name = split_type_name(type_name)
    return getattr(importlib.import_module(f'{package}.{namespace}'), name)


# --------------------------------------------------------------------------- writing


class BagWriter:
    """
    Write a rosbag2 MCAP bag directory from serialized messages.

    The bag directory must not exist yet. ``metadata.yaml`` is written at once (no topics,
    zero counts) and again on every ``flush``, so that a bag whose writer is killed still
    describes what it holds up to the last flush; ``close`` finishes the MCAP file (summary,
    footer) and writes the final metadata.
    """

    def __init__(self, bag_dir: Path, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 compression: CompressionType = CompressionType.ZSTD) -> None:
        self.bag_dir = Path(bag_dir)
        if self.bag_dir.exists():
            raise FileExistsError(f'bag directory already exists: {self.bag_dir}')
        if chunk_size <= 0:
            raise ValueError(f'chunk_size: must be > 0, got {chunk_size}')
        self.bag_dir.mkdir(parents=True)
        self._file_info = FileInfo(f'{self.bag_dir.name}_0.mcap')
        self.mcap_path = self.bag_dir / self._file_info.path
        self._stream: BinaryIO = open(self.mcap_path, 'wb')
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=compression)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._topics: dict[str, TopicInfo] = {}
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        self._closed = False
        self._stream.flush()
        self.write_metadata()

    @property
    def closed(self) -> bool:
        """Return True once ``close`` has run."""
        return self._closed

    @property
    def message_count(self) -> int:
        """Return the number of messages written so far."""
        return self._file_info.message_count

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Return the topics added so far, by name (a copy)."""
        return dict(self._topics)

    def add_topic(self, name: str, type_name: str,
                  offered_qos_profiles: Sequence[Mapping[str, Any]] = (),
                  type_hash: str | None = None, definition: str | None = None) -> None:
        """
        Add a topic (a channel, and its type's schema unless already there).

        ``definition`` and ``type_hash`` default to what the installed interface packages
        give (``message_definition``, ``type_description_hash``). Raises
        DefinitionNotFoundError if the definition cannot be found, ValueError if the topic
        is already there.
        """
        if self._closed:
            raise ValueError('bag is closed')
        if name in self._topics:
            raise ValueError(f'topic already in the bag: {name}')
        if definition is None:
            definition = message_definition(type_name)
        if not type_hash:
            type_hash = type_description_hash(type_name)
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            schema_id = self._writer.register_schema(
                name=type_name, encoding=SCHEMA_ENCODING, data=definition.encode('utf-8'))
            self._schemas[type_name] = schema_id
        profiles = [dict(p) for p in offered_qos_profiles]
        self._channels[name] = self._writer.register_channel(
            topic=name, message_encoding=MESSAGE_ENCODING, schema_id=schema_id,
            metadata={'offered_qos_profiles': qos_profiles_yaml(profiles),
                      'topic_type_hash': type_hash})
        self._topics[name] = TopicInfo(name=name, type_name=type_name,
                                       offered_qos_profiles=profiles,
                                       type_description_hash=type_hash)
        self._sequence[name] = 0

    def write(self, topic: str, data: bytes, log_time: int, publish_time: int) -> None:
        """Write one serialized message of an added topic (times in ns since the epoch)."""
        if self._closed:
            raise ValueError('bag is closed')
        channel_id = self._channels[topic]
        self._sequence[topic] += 1
        self._writer.add_message(channel_id=channel_id, log_time=int(log_time), data=data,
                                 publish_time=int(publish_time),
                                 sequence=self._sequence[topic] & 0xFFFFFFFF)
        self._topics[topic].message_count += 1
        self._file_info.add(int(log_time))

    def metadata(self) -> dict[str, Any]:
        """Return the metadata document for what has been written so far."""
        return build_metadata(list(self._topics.values()), [self._file_info])

    def write_metadata(self) -> None:
        """Write ``metadata.yaml`` for what has been written so far."""
        write_metadata(self.bag_dir, self.metadata())

    def flush(self) -> None:
        """Write out the chunk in progress, flush the file, then rewrite metadata.yaml."""
        if self._closed:
            return
        self._writer.flush()
        self.write_metadata()

    def close(self) -> None:
        """Finish the MCAP file (summary and footer), close it and write metadata.yaml."""
        if self._closed:
            return
        self._closed = True
        metadata = self.metadata()
        add_rosbag2_record(self._writer, metadata)
        self._writer.finish()
        self._stream.close()
        write_metadata(self.bag_dir, metadata)


# --------------------------------------------------------------------------- recovery


@dataclass
class ScanResult:
    """The complete records of one MCAP file, in file order, and how the file ended."""

    header: Header | None = None
    records: list[Schema | Channel | Message | Metadata | Attachment] = field(
        default_factory=list)
    complete: bool = False
    chunk_count: int = 0
    bad_chunks: int = 0
    valid_bytes: int = 0
    file_size: int = 0
    stop_reason: str = ''


@dataclass(frozen=True)
class RecoveryResult:
    """What ``recover_bag`` found in (and did with) one MCAP file of a bag."""

    path: Path
    backup: Path | None
    was_complete: bool
    file: FileInfo
    topics: tuple[TopicInfo, ...]
    chunk_count: int
    bad_chunks: int
    dropped_bytes: int
    stop_reason: str


def _opcode_name(opcode: int) -> str:
    try:
        return Opcode(opcode).name
    except ValueError:
        return f'opcode 0x{opcode:02x}'


def _parse_record(opcode: int, body: bytes, result: ScanResult, offset: int) -> None:
    stream = ReadDataStream(BytesIO(body))
    if opcode == Opcode.HEADER:
        result.header = Header.read(stream)
    elif opcode == Opcode.SCHEMA:
        result.records.append(Schema.read(stream))
    elif opcode == Opcode.CHANNEL:
        result.records.append(Channel.read(stream))
    elif opcode == Opcode.MESSAGE:
        result.records.append(Message.read(stream, len(body)))
    elif opcode == Opcode.METADATA:
        result.records.append(Metadata.read(stream))
    elif opcode == Opcode.ATTACHMENT:
        result.records.append(Attachment.read(stream))
    elif opcode == Opcode.CHUNK:
        result.chunk_count += 1
        try:
            records = breakup_chunk(Chunk.read(stream), validate_crc=True)
        except (McapError, ValueError, struct.error, RuntimeError) as exc:
            result.bad_chunks += 1
            result.stop_reason = f'chunk at byte {offset} skipped: {exc}'
            return
        result.records.extend(r for r in records if isinstance(r, (Schema, Channel, Message)))
    # Indexes, statistics and summary records only repeat what the data section holds.


def scan_mcap(path: Path) -> ScanResult:
    """
    Read every complete record of a possibly truncated MCAP file.

    Reads record by record up to the footer, or up to the first record that the file cuts
    short. The records of each chunk whose CRC checks are kept; a chunk that does not check
    or decompress is counted in ``bad_chunks`` and skipped. Raises RecoveryError if the file
    does not start with the MCAP magic.
    """
    result = ScanResult()
    path = Path(path)
    result.file_size = path.stat().st_size
    with open(path, 'rb') as stream:
        if stream.read(len(_MAGIC)) != _MAGIC:
            raise RecoveryError(f'{path} is not an MCAP file (no MCAP magic at its start)')
        offset = result.valid_bytes = len(_MAGIC)
        in_summary = False
        while True:
            head = stream.read(_RECORD_HEAD.size)
            if not head:
                result.stop_reason = f'file ends at byte {offset} without a footer'
                return result
            if len(head) < _RECORD_HEAD.size:
                result.stop_reason = f'record header cut at byte {offset}'
                return result
            opcode, length = _RECORD_HEAD.unpack(head)
            left = result.file_size - offset - _RECORD_HEAD.size
            if opcode == 0:
                result.stop_reason = f'invalid record (opcode 0) at byte {offset}'
                return result
            if length > left:
                result.stop_reason = (f'{_opcode_name(opcode)} record at byte {offset} cut '
                                      f'short ({left} of {length} bytes)')
                return result
            body = stream.read(length)
            if opcode == Opcode.FOOTER:
                if stream.read(len(_MAGIC)) == _MAGIC:
                    result.complete = True
                    result.valid_bytes = result.file_size
                    result.stop_reason = 'footer'
                else:
                    result.stop_reason = f'no MCAP magic after the footer at byte {offset}'
                return result
            if opcode == Opcode.DATA_END:
                in_summary = True
            elif not in_summary:
                try:
                    _parse_record(opcode, body, result, offset)
                except (McapError, ValueError, struct.error) as exc:
                    result.stop_reason = (f'unreadable {_opcode_name(opcode)} record at byte '
                                          f'{offset}: {exc}')
                    return result
            offset += _RECORD_HEAD.size + length
            result.valid_bytes = offset


def _backup_path(path: Path) -> Path:
    """Return a free backup name, or an existing backup that already is ``path``'s file."""
    candidate = path.with_name(f'{path.name}.truncated')
    index = 1
    while candidate.exists():
        if os.path.samefile(candidate, path):    # linked by an interrupted recovery
            return candidate
        candidate = path.with_name(f'{path.name}.truncated.{index}')
        index += 1
    return candidate


def _summarize(scan: ScanResult, path: Path) -> tuple[FileInfo, dict[int, TopicInfo]]:
    """Return the file's message counts and times, and its topics by channel id."""
    schemas: dict[int, Schema] = {}
    topics: dict[int, TopicInfo] = {}
    info = FileInfo(path.name)
    for record in scan.records:
        if isinstance(record, Schema):
            schemas.setdefault(record.id, record)
        elif isinstance(record, Channel) and record.id not in topics:
            schema = schemas.get(record.schema_id)
            topics[record.id] = TopicInfo(
                name=record.topic,
                type_name=schema.name if schema is not None else '',
                offered_qos_profiles=parse_qos_profiles(
                    record.metadata.get('offered_qos_profiles', '')),
                type_description_hash=record.metadata.get('topic_type_hash', ''),
                serialization_format=record.message_encoding)
        elif isinstance(record, Message) and record.channel_id in topics:
            topics[record.channel_id].message_count += 1
            info.add(record.log_time)
    return info, topics


def _rewrite_mcap(scan: ScanResult, target: Path, metadata: Mapping[str, Any],
                  chunk_size: int) -> None:
    """Write the scanned records as a complete MCAP file at ``target``."""
    with open(target, 'wb') as stream:
        writer = Writer(stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        header = scan.header
        writer.start(profile=header.profile if header else PROFILE,
                     library=header.library if header and header.library else LIBRARY)
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for record in scan.records:
            if isinstance(record, Schema):
                if record.id not in schema_ids:
                    schema_ids[record.id] = writer.register_schema(
                        name=record.name, encoding=record.encoding, data=record.data)
            elif isinstance(record, Channel):
                if record.id not in channel_ids:
                    channel_ids[record.id] = writer.register_channel(
                        topic=record.topic, message_encoding=record.message_encoding,
                        schema_id=schema_ids.get(record.schema_id, 0),
                        metadata=dict(record.metadata))
            elif isinstance(record, Message):
                channel_id = channel_ids.get(record.channel_id)
                if channel_id is not None:
                    writer.add_message(channel_id=channel_id, log_time=record.log_time,
                                       data=record.data, publish_time=record.publish_time,
                                       sequence=record.sequence)
            elif isinstance(record, Metadata):
                if record.name != 'rosbag2':
                    writer.add_metadata(name=record.name, data=dict(record.metadata))
            elif isinstance(record, Attachment):
                writer.add_attachment(create_time=record.create_time,
                                      log_time=record.log_time, name=record.name,
                                      media_type=record.media_type, data=record.data)
        add_rosbag2_record(writer, metadata)
        writer.finish()
        stream.flush()
        os.fsync(stream.fileno())


def _merge_topics(results: Sequence[RecoveryResult],
                  old: Mapping[str, Any] | None) -> list[TopicInfo]:
    """Return the bag's topics summed over its files, completed from the old metadata."""
    previous: dict[str, Mapping[str, Any]] = {}
    for entry in (old or {}).get('topics_with_message_count') or []:
        topic = entry.get('topic_metadata') if isinstance(entry, Mapping) else None
        if isinstance(topic, Mapping) and 'name' in topic:
            previous[str(topic['name'])] = topic
    merged: dict[str, TopicInfo] = {}
    for result in results:
        for topic in result.topics:
            if topic.name in merged:
                merged[topic.name].message_count += topic.message_count
                continue
            known = previous.get(topic.name, {})
            merged[topic.name] = TopicInfo(
                name=topic.name,
                type_name=topic.type_name or str(known.get('type', '')),
                offered_qos_profiles=(topic.offered_qos_profiles or parse_qos_profiles(
                    known.get('offered_qos_profiles', []))),
                type_description_hash=(topic.type_description_hash
                                       or str(known.get('type_description_hash') or '')),
                message_count=topic.message_count,
                serialization_format=topic.serialization_format or SERIALIZATION_FORMAT)
    return list(merged.values())


def bag_storage_files(bag_dir: Path) -> list[Path]:
    """Return a bag's MCAP files: those metadata.yaml lists that exist, else every *.mcap."""
    bag_dir = Path(bag_dir)
    old = read_metadata(bag_dir) or {}
    listed = [bag_dir / str(p) for p in old.get('relative_file_paths') or []]
    files = [p for p in listed if p.is_file()]
    return files or sorted(p for p in bag_dir.glob('*.mcap') if p.is_file())


@dataclass(frozen=True)
class BagRecovery:
    """What ``recover_bag`` did: one result per file kept, and the files left out, why."""

    files: tuple[RecoveryResult, ...]
    skipped: tuple[tuple[Path, str], ...] = ()


_LEFTOVER_SUFFIXES = ('.truncated', '.recovering')


def _leftover_sort_key(path: Path) -> tuple[int, int]:
    """Order backups oldest first: ``.truncated``, ``.truncated.1``, ..."""
    suffix = path.name.rsplit('.mcap', 1)[-1]
    index = suffix.rsplit('.', 1)[-1]
    return (0 if suffix.startswith('.truncated') else 1, int(index) if index.isdigit() else 0)


def restore_leftovers(bag_dir: Path) -> list[Path]:
    """
    Put back the MCAP files that an interrupted recovery left only as leftovers.

    A recovery killed between renaming the original away and putting the rewritten file in
    its place (as older versions did it) leaves ``<name>.mcap.truncated`` (the original)
    and maybe ``<name>.mcap.recovering`` (the rewrite, maybe half written) but no
    ``<name>.mcap``. The newest ``.truncated`` backup is linked (or copied) back to
    ``<name>.mcap``, or without one a ``.recovering`` file is moved there (it is scanned
    like any other file then). Return the files restored.
    """
    bag_dir = Path(bag_dir)
    candidates: dict[Path, list[Path]] = {}
    for leftover in bag_dir.iterdir():
        base, sep, rest = leftover.name.rpartition('.mcap')
        if sep and base and rest.startswith(_LEFTOVER_SUFFIXES) and leftover.is_file():
            candidates.setdefault(bag_dir / f'{base}.mcap', []).append(leftover)
    restored = []
    for target, leftovers in sorted(candidates.items()):
        if target.exists():
            continue
        backups = sorted((p for p in leftovers if '.truncated' in p.name),
                         key=_leftover_sort_key)
        if backups:
            _keep_copy(backups[-1], target)
        else:
            os.replace(leftovers[0], target)
        restored.append(target)
    return restored


def _keep_copy(source: Path, target: Path) -> None:
    """Make ``target`` a hard link to ``source`` (a copy where links are not possible)."""
    try:
        os.link(source, target)
    except OSError:
        tmp = target.with_name(f'{target.name}.copying')
        shutil.copy2(source, tmp)
        os.replace(tmp, target)


def recover_bag(bag_dir: Path, chunk_size: int = 1024 * 1024) -> BagRecovery:
    """
    Make a bag whose recorder died readable again; return what each file held.

    Each MCAP file without a footer is rewritten as a complete file of all its complete
    records (the original is kept beside it as ``<name>.mcap.truncated``); a complete file
    is left as it is. ``metadata.yaml`` is then rewritten with the real message counts and
    times. Files that cannot be read at all are left out of it and listed in ``skipped``.
    Raises RecoveryError if the bag has no MCAP file or no complete message at all.

    Crash-safe: the rewrite goes to ``<name>.mcap.recovering``, the original is hard-linked
    (or copied) to the backup name, and one atomic ``os.replace`` puts the rewrite in place,
    so ``<name>.mcap`` always exists; leftovers of an older, interrupted recovery are put
    back first (``restore_leftovers``), and running it again is always possible.
    """
    bag_dir = Path(bag_dir)
    if not bag_dir.is_dir():
        raise RecoveryError(f'not a bag directory: {bag_dir}')
    restore_leftovers(bag_dir)
    files = bag_storage_files(bag_dir)
    if not files:
        raise RecoveryError(f'no .mcap file in {bag_dir}')
    old = read_metadata(bag_dir)
    results: list[RecoveryResult] = []
    scans: list[ScanResult] = []
    skipped: list[tuple[Path, str]] = []
    for path in files:
        try:
            scan = scan_mcap(path)
        except (OSError, RecoveryError) as exc:
            skipped.append((path, str(exc)))
            continue
        info, topics = _summarize(scan, path)
        if info.message_count == 0 and not scan.complete:
            skipped.append((path, f'{path.name}: no complete message ({scan.stop_reason})'))
            continue
        scans.append(scan)
        results.append(RecoveryResult(
            path=path, backup=None, was_complete=scan.complete, file=info,
            topics=tuple(topics.values()), chunk_count=scan.chunk_count,
            bad_chunks=scan.bad_chunks, dropped_bytes=scan.file_size - scan.valid_bytes,
            stop_reason=scan.stop_reason))
    if not results:
        raise RecoveryError(f'nothing readable in {bag_dir}: '
                            + '; '.join(why for _, why in skipped))
    custom_data = (old or {}).get('custom_data')
    metadata = build_metadata(_merge_topics(results, old), [r.file for r in results],
                              custom_data if isinstance(custom_data, Mapping) else None)
    final: list[RecoveryResult] = []
    for scan, result in zip(scans, results):
        if result.was_complete:
            final.append(result)
            continue
        tmp = result.path.with_name(f'{result.path.name}.recovering')
        _rewrite_mcap(scan, tmp, metadata, chunk_size)
        backup = _backup_path(result.path)
        if not backup.exists():
            _keep_copy(result.path, backup)
        os.replace(tmp, result.path)
        final.append(RecoveryResult(
            path=result.path, backup=backup, was_complete=False, file=result.file,
            topics=result.topics, chunk_count=result.chunk_count,
            bad_chunks=result.bad_chunks, dropped_bytes=result.dropped_bytes,
            stop_reason=result.stop_reason))
    write_metadata(bag_dir, metadata)
    return BagRecovery(files=tuple(final), skipped=tuple(skipped))
