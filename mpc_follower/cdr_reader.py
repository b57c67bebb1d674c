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
Bounds-checked reads of a serialized message in plain CDR (XCDR1).

The one reader of the encapsulation header, the integers and the strings that ``cdr``
(odometry) and ``pathcdr`` (paths) share.

The data is a 4-byte encapsulation header (``00 01``: little endian, ``00 00``: big endian,
then two option bytes) and the payload; every primitive is aligned to its size from the
payload's start, and a ``string`` is a ``uint32`` length counting the NUL, the bytes and the
NUL. Every error is a ValueError that names the message type (``nav_msgs/Odometry CDR
truncated: child_frame_id needs bytes 24..40 of a 32-byte payload``). Imports no ROS package.
"""

from __future__ import annotations

import struct

# Encapsulation identifiers (the first two bytes, big endian): plain CDR, and the others by
# name for the error.
PLAIN_CDR_ORDERS = {0x0000: '>', 0x0001: '<'}
_KNOWN_OTHERS = {0x0002: 'PL_CDR_BE', 0x0003: 'PL_CDR_LE', 0x0006: 'CDR2_BE',
                 0x0007: 'CDR2_LE', 0x0008: 'D_CDR2_BE', 0x0009: 'D_CDR2_LE',
                 0x000a: 'PL_CDR2_BE', 0x000b: 'PL_CDR2_LE'}
_U32 = {o: struct.Struct(o + 'I') for o in PLAIN_CDR_ORDERS.values()}
_I32 = {o: struct.Struct(o + 'i') for o in PLAIN_CDR_ORDERS.values()}


def align(pos: int, size: int) -> int:
    """Return ``pos`` rounded up to a multiple of ``size`` (a power of two)."""
    return (pos + size - 1) & ~(size - 1)


class CdrReader:
    """
    The payload of one serialized ``message`` (e.g. 'nav_msgs/Path'), read with checks.

    ``order`` is the struct byte order ('<' or '>') that the encapsulation header gives,
    ``payload`` the bytes after it (offsets count from its start), ``size`` their number.
    """

    def __init__(self, data: bytes | bytearray | memoryview, message: str) -> None:
        view = memoryview(data).cast('B')
        self.message = message
        if len(view) < 4:
            raise ValueError(f'{message} CDR truncated: {len(view)} bytes, no encapsulation '
                             'header')
        kind = (view[0] << 8) | view[1]
        order = PLAIN_CDR_ORDERS.get(kind)
        if order is None:
            name = _KNOWN_OTHERS.get(kind, 'unknown')
            raise ValueError(f'{message} CDR: encapsulation 0x{kind:04x} ({name}) is not '
                             'supported: not plain CDR (XCDR1) 0x0000 / 0x0001')
        self.order = order
        self.payload = view[4:]
        self.size = len(self.payload)
        self._u32 = _U32[order]
        self._i32 = _I32[order]

    def need(self, pos: int, count: int, what: str) -> None:
        """Raise the ValueError of truncated data unless bytes ``pos..pos+count`` exist."""
        if pos + count > self.size:
            raise ValueError(f'{self.message} CDR truncated: {what} needs bytes '
                             f'{pos}..{pos + count} of a {self.size}-byte payload')

    def uint32(self, pos: int, what: str) -> int:
        """Return the ``uint32`` at ``pos``."""
        self.need(pos, 4, what)
        return self._u32.unpack_from(self.payload, pos)[0]

    def int32(self, pos: int, what: str) -> int:
        """Return the ``int32`` at ``pos``."""
        self.need(pos, 4, what)
        return self._i32.unpack_from(self.payload, pos)[0]

    def string(self, pos: int, what: str) -> tuple[bytes, int]:
        """Return the bytes (without the NUL) of the string at 4-aligned ``pos``, and its end."""
        length = self.uint32(pos, what + ' length')
        self.need(pos + 4, length, what)
        raw = bytes(self.payload[pos + 4:pos + 4 + length])
        return raw[:-1] if raw.endswith(b'\0') else raw, pos + 4 + length

    def text(self, pos: int, what: str) -> tuple[str, int]:
        """Return the string at 4-aligned ``pos`` decoded (UTF-8), and its end."""
        raw, end = self.string(pos, what)
        return self.decode(raw, what), end

    def decode(self, raw: bytes, what: str) -> str:
        """Return ``raw`` decoded as UTF-8; a ValueError names ``what`` if it is not."""
        try:
            return raw.decode('utf-8')
        except UnicodeDecodeError as exc:
            raise ValueError(f'{self.message} CDR: {what} is not UTF-8: {exc}') from None
