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
Write, read and recover rosbag2 bags in MCAP storage (writing and recovery without rclpy).

A bag is a directory ``<bag>/`` holding ``metadata.yaml`` (rosbag2 metadata version 9, as
Jazzy's ``ros2 bag record -s mcap`` writes it) and ``<bag>_0.mcap`` (profile ``ros2``,
schema encoding ``ros2msg``, message encoding ``cdr``). Messages are written as the
serialized CDR bytes taken from the middleware, so writing decodes nothing.

One module a job: ``constants`` (the format's names and versions), ``definitions``
(message definitions, type hashes, message classes), ``qos`` (offered QoS profiles),
``metadata`` (``metadata.yaml``), ``writer`` (``BagWriter``), ``reader`` (reading and
decoding messages, also of a cut file) and ``recovery`` (``recover_bag``: rewrite a bag whose
recorder was killed into a valid one holding every complete record). The names below are
re-exported so that ``from mpc_follower import bagio; bagio.BagWriter`` works.
"""

from mpc_follower.bagio.constants import (DEFAULT_CHUNK_SIZE, LIBRARY, MESSAGE_ENCODING,
                                          METADATA_FILE, METADATA_VERSION, PROFILE,
                                          ROS_DISTRO, SCHEMA_ENCODING, SERIALIZATION_FORMAT,
                                          STORAGE_IDENTIFIER)
from mpc_follower.bagio.definitions import (DefinitionNotFoundError, find_share_directory,
                                            message_class, message_definition,
                                            msg_dependencies, split_type_name,
                                            type_description_hash)
from mpc_follower.bagio.metadata import (add_rosbag2_record, bag_storage_files,
                                         build_metadata, dump_metadata, FileInfo,
                                         read_metadata, TopicInfo, write_metadata)
from mpc_follower.bagio.qos import (duration_dict, INFINITE_DURATION_NS, parse_qos_profiles,
                                    qos_dict, qos_profiles_yaml)
from mpc_follower.bagio.reader import BagError, decode, RawBag, read_raw, Record, storage_files
from mpc_follower.bagio.recovery import (BagRecovery, recover_bag, RecoveryError,
                                         RecoveryResult, restore_leftovers, scan_mcap,
                                         ScanResult)
from mpc_follower.bagio.writer import BagWriter

__all__ = [
    'add_rosbag2_record', 'bag_storage_files', 'BagError', 'BagRecovery', 'BagWriter',
    'build_metadata', 'decode', 'DEFAULT_CHUNK_SIZE', 'DefinitionNotFoundError',
    'dump_metadata', 'duration_dict', 'FileInfo', 'find_share_directory',
    'INFINITE_DURATION_NS', 'LIBRARY', 'MESSAGE_ENCODING', 'message_class',
    'message_definition', 'METADATA_FILE', 'METADATA_VERSION', 'msg_dependencies',
    'parse_qos_profiles', 'PROFILE', 'qos_dict', 'qos_profiles_yaml', 'RawBag', 'read_metadata',
    'read_raw', 'Record', 'recover_bag', 'RecoveryError', 'RecoveryResult', 'restore_leftovers',
    'ROS_DISTRO', 'scan_mcap', 'ScanResult', 'SCHEMA_ENCODING', 'SERIALIZATION_FORMAT',
    'split_type_name', 'storage_files', 'STORAGE_IDENTIFIER', 'TopicInfo',
    'type_description_hash', 'write_metadata',
]
