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

"""Every source file carries the Apache-2.0 header (what ament_copyright checks)."""

import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
SKIP = {'.venv', 'build', 'install', 'log', 'bags', '.git', 'third_party'}   # upstream's own files


def _sources():
    for path in sorted(ROOT.rglob('*.py')):
        parts = path.relative_to(ROOT).parts
        if not SKIP.intersection(parts) and not any(p.startswith('.venv') for p in parts):
            yield path


@pytest.mark.copyright
@pytest.mark.linter
def test_copyright():
    missing = [str(p.relative_to(ROOT)) for p in _sources()
               if 'Licensed under the Apache License, Version 2.0' not in p.read_text()[:1200]
               or 'Copyright' not in p.read_text()[:200]]
    assert not missing, 'no Apache-2.0 copyright header: ' + ', '.join(missing)
    assert 'Apache License' in (ROOT / 'LICENSE').read_text()
