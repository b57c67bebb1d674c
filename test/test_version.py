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

"""One version: package.xml's, which setup.py reads and the installed package reports."""

from __future__ import annotations

from importlib import metadata
from pathlib import Path
import re
import subprocess
import sys
from xml.etree import ElementTree

import mpc_follower
from mpc_follower.bagio import constants

ROOT = Path(__file__).resolve().parents[1]


def package_xml_version() -> str:
    return ElementTree.parse(ROOT / 'package.xml').getroot().findtext('version')


def test_package_xml_has_a_semantic_version():
    assert re.fullmatch(r'\d+\.\d+\.\d+', package_xml_version())


def test_setup_py_reads_package_xml():
    assert not re.search(r"version\s*=\s*['\"]", (ROOT / 'setup.py').read_text())
    result = subprocess.run([sys.executable, 'setup.py', '--version'], cwd=ROOT,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == package_xml_version()


def test_the_installed_package_reports_it():
    assert metadata.version('mpc_follower') == package_xml_version()
    assert mpc_follower.__version__ == package_xml_version()
    assert f'mpc_follower/{package_xml_version()};' in constants.LIBRARY
