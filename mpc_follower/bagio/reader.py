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
Read the messages of a rosbag2 MCAP bag (ours or not), also one whose recorder was killed.

Messages are read with the ``mcap`` stream reader, so a file with no summary or footer is
read as far as it goes, and decoded with rclpy's ``deserialize_message`` into the installed
message classes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple, Sequence

from mcap.reader import NonSeekingReader

from mpc_follower.bagio.definitions import message_class
from mpc_follower.bagio.metadata import bag_storage_files


class BagError(RuntimeError):
    """A bag cannot be read or used (no file, nothing readable, a topic it lacks)."""


class Record(NamedTuple):
    """One message of a bag: where it is, its two times (ns since the epoch) and its data."""

    order: int          # index in the bag (files in turn, each in file order): receive order
    log_time: int
    publish_time: int
    data: Any           # serialized CDR bytes, or the decoded message


@dataclass
class RawBag:
    """Undecoded messages of a bag: ``topics`` topic -> type, ``messages`` topic -> records."""

    topics: dict[str, str] = field(default_factory=dict)
    messages: dict[str, list[Record]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    truncated: bool = False


def storage_files(bag: Path) -> list[Path]:
    """
    Return the MCAP files of a bag directory, or the file itself for a ``.mcap`` path.

    Raises BagError if ``bag`` is neither.
    """
    bag = Path(bag)
    if bag.is_file():
        return [bag]
    if bag.is_dir():
        files = bag_storage_files(bag)
        if files:
            return files
    raise BagError(f'no MCAP bag at {bag} (a bag directory with *.mcap, or a .mcap file)')


def read_raw(bag: Path) -> RawBag:
    """
    Read every message of a bag (directory or ``.mcap`` file), in file order.

    File order is the order a recorder received the messages in; log times are not used to
    reorder them (a recorder's log clock may jump, e.g. when /clock starts). A file that
    ends without its footer (a killed recorder) or breaks off inside a record is read up to
    there: ``truncated`` is set and ``warnings`` says where it stopped. Raises BagError if
    there is no MCAP file.
    """
    raw = RawBag()
    order = 0
    for path in storage_files(bag):
        with open(path, 'rb') as stream:
            reader = NonSeekingReader(stream, validate_crcs=False)
            count = 0
            try:
                for schema, channel, message in reader.iter_messages(log_time_order=False):
                    raw.topics.setdefault(channel.topic, schema.name if schema else '')
                    raw.messages.setdefault(channel.topic, []).append(Record(
                        order, message.log_time, message.publish_time, message.data))
                    count += 1
                    order += 1
            except Exception as exc:  # noqa: B902 - any decode error of a cut file ends it
                raw.truncated = True
                what = type(exc).__name__ + (f': {exc}' if str(exc) else '')
                raw.warnings.append(
                    f'{path.name} is truncated or damaged ({what}); read {count} messages '
                    'up to there')
    return raw


def decode(type_name: str, records: Sequence[Record]) -> list[Record]:
    """Deserialize CDR messages of one type (``pkg/msg/Type``): the data become messages."""
    from rclpy.serialization import deserialize_message
    cls = message_class(type_name)
    return [r._replace(data=deserialize_message(r.data, cls)) for r in records]
