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

"""The one CDR reader of odometry and paths: both byte orders, errors naming the message."""

import struct

import numpy as np
import pytest

from mpc_follower.cdr import odometry_from_cdr
from mpc_follower.cdr_reader import CdrReader
from mpc_follower.pathcdr import path_array_from_cdr, path_array_to_cdr


def encapsulated(order: str, payload: bytes) -> bytes:
    return bytes([0, 1 if order == '<' else 0, 0, 0]) + payload


@pytest.mark.parametrize('order', ['<', '>'])
def test_integers_and_strings_in_both_byte_orders(order):
    payload = struct.pack(order + 'iII', -5, 7, 6) + b'odom\xc3\xa9'[:5] + b'\0'
    reader = CdrReader(encapsulated(order, payload), 'pkg/Msg')
    assert reader.order == order and reader.size == len(payload)
    assert reader.int32(0, 'sec') == -5 and reader.uint32(4, 'nanosec') == 7
    assert reader.string(8, 'frame') == (b'odom\xc3', 18)
    with pytest.raises(ValueError, match=r'^pkg/Msg CDR: frame is not UTF-8'):
        reader.text(8, 'frame')


def test_errors_name_the_message():
    with pytest.raises(ValueError, match=r'^pkg/Msg CDR truncated: 3 bytes, no encapsulation'):
        CdrReader(b'\0\1\0', 'pkg/Msg')
    with pytest.raises(ValueError, match=r'^pkg/Msg CDR: encapsulation 0x0007 \(CDR2_LE\) is '
                                         r'not supported: not plain CDR'):
        CdrReader(b'\0\7\0\0', 'pkg/Msg')
    reader = CdrReader(encapsulated('<', struct.pack('<I', 9) + b'abc'), 'pkg/Msg')
    with pytest.raises(ValueError, match=r'^pkg/Msg CDR truncated: name needs bytes 4..13 of '
                                         r'a 7-byte payload'):
        reader.string(0, 'name')
    with pytest.raises(ValueError, match=r'^pkg/Msg CDR truncated: name length needs bytes'):
        reader.string(4, 'name')


def test_odometry_and_path_errors_say_which_message():
    path = path_array_to_cdr(np.tile([1.0, 2.0, 0.0, 0.0, 0.0, 0.0, 1.0], (3, 1)), 'map',
                             big_endian=True)
    assert path_array_from_cdr(path).poses.shape == (3, 7)
    with pytest.raises(ValueError, match=r'^nav_msgs/Path CDR truncated'):
        path_array_from_cdr(path[:30])
    odom = encapsulated('>', struct.pack('>iII', 1, 2, 5) + b'odom\0')
    with pytest.raises(ValueError, match=r'^nav_msgs/Odometry CDR truncated: child_frame_id '
                                         'length needs bytes'):
        odometry_from_cdr(odom)
