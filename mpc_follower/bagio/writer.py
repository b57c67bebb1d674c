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

"""``BagWriter``: write a rosbag2 MCAP bag directory from serialized messages."""

from __future__ import annotations

from pathlib import Path
from typing import Any, BinaryIO, Mapping, Sequence

from mcap.writer import CompressionType, Writer

from mpc_follower.bagio.constants import (DEFAULT_CHUNK_SIZE, LIBRARY, MESSAGE_ENCODING, PROFILE,
                                          SCHEMA_ENCODING)
from mpc_follower.bagio.definitions import message_definition, type_description_hash
from mpc_follower.bagio.metadata import (add_rosbag2_record, build_metadata, FileInfo, TopicInfo,
                                         write_metadata)
from mpc_follower.bagio.qos import qos_profiles_yaml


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
