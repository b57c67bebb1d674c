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
Named blocks laid end to end in one vector: where each entry of a QP's vectors lives.

A ``Layout`` is a table of (name, shape) rows; each block starts where the one before it
ends, so an entry's index is found by name (``layout['du'].index()[k, j]``), never by
arithmetic on the sizes of other blocks. Adding a block (more states per step, another
constraint row block) moves the offsets of those after it and nothing else.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Iterable, Iterator

import numpy as np
from numpy.typing import NDArray

IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class Block:
    """A named block of a vector: ``shape`` entries in row-major order from ``start``."""

    name: str
    start: int
    shape: tuple[int, ...]

    @property
    def size(self) -> int:
        """Return the number of entries."""
        return math.prod(self.shape)

    @property
    def stop(self) -> int:
        """Return the index after the last entry."""
        return self.start + self.size

    @property
    def span(self) -> slice:
        """Return the block's entries as a slice of the vector."""
        return slice(self.start, self.stop)

    def index(self) -> IntArray:
        """Return the vector index of each entry, shaped as the block."""
        return self.start + np.arange(self.size).reshape(self.shape)

    def view(self, vector: NDArray) -> NDArray:
        """Return the block's entries of ``vector`` as a view shaped as the block."""
        return vector[self.span].reshape(self.shape)


class Layout:
    """Blocks laid end to end in one vector, in the order given."""

    def __init__(self, blocks: Iterable[tuple[str, int | tuple[int, ...]]]) -> None:
        """
        Lay out ``blocks``, each (name, shape); a block of shape () or 0 entries is allowed.

        Raises ``ValueError`` for a name given twice.
        """
        self._blocks: dict[str, Block] = {}
        start = 0
        for name, shape in blocks:
            if name in self._blocks:
                raise ValueError(f'layout: block {name!r} given twice')
            block = Block(name, start, (shape,) if isinstance(shape, int) else tuple(shape))
            self._blocks[name] = block
            start = block.stop
        self.size = start

    def __getitem__(self, name: str) -> Block:
        """Return the block called ``name`` (``KeyError`` if there is none)."""
        return self._blocks[name]

    def __contains__(self, name: object) -> bool:
        """Whether there is a block called ``name``."""
        return name in self._blocks

    def __iter__(self) -> Iterator[Block]:
        """Iterate over the blocks in vector order."""
        return iter(self._blocks.values())
