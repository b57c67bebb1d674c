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
Repair a rosbag2 MCAP bag whose recorder was killed: ``recover BAG_DIR``.

Every complete record of each MCAP file without a footer is written to a new, valid file
(the original is kept as ``<name>.mcap.truncated``), and ``metadata.yaml`` is rewritten with
the real message counts, so that rosbags, the mcap readers and ``ros2 bag`` read the bag
again. Exits 1 with a message if the bag holds nothing readable.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from mpc_follower import bagio


def report(result: bagio.RecoveryResult) -> str:
    """Return the lines telling what was found in (and done with) one file."""
    lines = []
    if result.was_complete:
        lines.append(f'{result.path.name}: already complete, left as it is')
    else:
        backup = result.backup.name if result.backup else '-'
        lines.append(f'{result.path.name}: recovered (original kept as {backup}); '
                     f'the file ended with: {result.stop_reason}')
        lines.append(f'  {result.dropped_bytes} trailing bytes dropped, '
                     f'{result.chunk_count} chunks read, {result.bad_chunks} bad chunks skipped')
    duration = result.file.duration_ns * 1e-9
    lines.append(f'  {result.file.message_count} messages over {duration:.3f} s')
    for topic in sorted(result.topics, key=lambda t: t.name):
        lines.append(f'  {topic.name} ({topic.type_name}): {topic.message_count}')
    return '\n'.join(lines)


def main(args: list[str] | None = None) -> int:
    """Recover the bag named on the command line; return the exit code."""
    parser = argparse.ArgumentParser(
        prog='recover', description='Make a rosbag2 MCAP bag whose recorder died readable.')
    parser.add_argument('bag_dir', type=Path, help='bag directory (holds metadata.yaml)')
    options = parser.parse_args(args)
    try:
        recovery = bagio.recover_bag(options.bag_dir)
    except (bagio.RecoveryError, OSError) as exc:
        print(f'recover: {exc}', file=sys.stderr)
        return 1
    results = recovery.files
    for result in results:
        print(report(result))
    for path, why in recovery.skipped:
        print(f'{path.name}: SKIPPED, unreadable (left out of {bagio.METADATA_FILE}): {why}')
    total = sum(r.file.message_count for r in results)
    print(f'{options.bag_dir}: {total} messages in {len(results)} file(s); '
          f'{bagio.METADATA_FILE} rewritten')
    return 0


if __name__ == '__main__':
    sys.exit(main())
