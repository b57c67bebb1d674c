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
``recover_bag``: rewrite a bag whose recorder was killed into a valid one.

A killed recorder leaves MCAP files with no summary or footer, maybe with a partial last
chunk; each is rewritten as a complete file holding every complete record, and
``metadata.yaml`` is rewritten with the real message counts and times.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from io import BytesIO
import os
from pathlib import Path
import shutil
import struct
from typing import Any, Mapping, Sequence

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (Attachment, Channel, Chunk, Header, Message, Metadata,
                          Schema)
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, Writer

from mpc_follower.bagio.constants import LIBRARY, PROFILE, SERIALIZATION_FORMAT
from mpc_follower.bagio.metadata import (add_rosbag2_record, bag_storage_files, build_metadata,
                                         FileInfo, read_metadata, TopicInfo, write_metadata)
from mpc_follower.bagio.qos import parse_qos_profiles

_MAGIC = b'\x89MCAP0\r\n'
_RECORD_HEAD = struct.Struct('<BQ')


class RecoveryError(RuntimeError):
    """A bag could not be recovered (no MCAP file, or nothing readable in it)."""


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
