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
nav2_msgs and bond built here (interfaces/, scripts/build_interfaces.sh) are upstream's types.

The type hashes (RIHS01, REP 2011: the SHA-256 of the type description without default
values) must be those of the packages built upstream. ``UPSTREAM`` holds the values
generated from Nav2 Jazzy's nav2_msgs (tag 1.3.13) and ROS 2's bond (bond_core, ros2): read
from the ``*__description.c`` that rosidl generated in upstream builds of those packages
(FollowPath: ``RIHS01_9d955135...``, as the issue quotes it). Three checks: the hashes the
build wrote (``share/<pkg>/.../*.json``), the same hashes computed here from the type
description in that file (so they follow from the definition, not from a value copied), and
the hash a publisher of each message announces on the ROS graph (what a robot's
``ros-jazzy-nav2-msgs`` compares over DDS).
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
import xml.etree.ElementTree as ElementTree

import pytest
from ros_helpers import domain_id_fixture  # noqa: F401
from ros_helpers import TestNode

nav2_action = pytest.importorskip('nav2_msgs.action')
nav2_msg = pytest.importorskip('nav2_msgs.msg')
bond_msg = pytest.importorskip('bond.msg')

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

# Upstream's type hashes (rosidl_generator_c output of upstream builds).
UPSTREAM = {
    'nav2_msgs/action/FollowPath':
        'RIHS01_9d95513552fb578cfb933d7e0160273911269cbdf4b348f1acb87d8a903b13cf',
    'nav2_msgs/action/FollowPath_Goal':
        'RIHS01_7ec8732a3a001bf92b87db3989ef6984b1a4b9b9e62e166543ffa72344ecd194',
    'nav2_msgs/action/FollowPath_Result':
        'RIHS01_432bc8fc1c0de59f8181d00bf8dcc7d58e76cebcfd2de471361e62f468ad4428',
    'nav2_msgs/action/FollowPath_Feedback':
        'RIHS01_496acbe672234cdb70be4f93d28a22aabbf441958e2e1ff443a44a96e9f3185b',
    'nav2_msgs/action/FollowPath_SendGoal':
        'RIHS01_5b662aee1159e1d7e7b5f8fef21f556b8bc67c818c730a68e18bb29b85f66946',
    'nav2_msgs/action/FollowPath_GetResult':
        'RIHS01_8ab4c588c878f0e997316ec559f172bb56fc210b484c2f6b280d391d3bd6890f',
    'nav2_msgs/action/FollowPath_FeedbackMessage':
        'RIHS01_3f4008700ba56ac4c82b01ef2b7fdd3fc18dc194399c48e5c43ebf8008b891d5',
    'nav2_msgs/msg/SpeedLimit':
        'RIHS01_83d8e4e842559f4d9a988b19d31b162216ec738536389f98438d1a166f91845a',
    'bond/msg/Status':
        'RIHS01_87eaccffa254ffffadc0b61600452e8251740f06c25659a2dbda4927fdb1f70a',
}


def rihs01(type_description_msg: dict) -> str:
    """Return the RIHS01 hash of a type description (REP 2011, as rosidl computes it)."""
    hashable = copy.deepcopy(type_description_msg)
    for description in [hashable['type_description']] + \
            hashable['referenced_type_descriptions']:
        for field in description['fields']:
            del field['default_value']
    text = json.dumps(hashable, skipkeys=False, ensure_ascii=True, check_circular=True,
                      allow_nan=False, indent=None, separators=(', ', ': '), sort_keys=False)
    return 'RIHS01_' + hashlib.sha256(text.encode('utf-8')).hexdigest()


def installed_description(package: str, kind: str, name: str) -> dict:
    """Return the type description json the build installed for ``package/kind/name``."""
    module = {'nav2_msgs': nav2_msg, 'bond': bond_msg}[package]
    prefix = os.path.dirname(os.path.abspath(module.__file__))
    # <prefix>/lib/python3.X/site-packages/<package>/msg -> <prefix>/share/<package>
    while not os.path.isdir(os.path.join(prefix, 'share', package)):
        parent = os.path.dirname(prefix)
        assert parent != prefix, f'no share/{package} above {module.__file__}'
        prefix = parent
    with open(os.path.join(prefix, 'share', package, kind, f'{name}.json')) as f:
        return json.load(f)


@pytest.mark.parametrize('package, kind, name', [
    ('nav2_msgs', 'action', 'FollowPath'),
    ('nav2_msgs', 'msg', 'SpeedLimit'),
    ('bond', 'msg', 'Status'),
])
def test_type_hashes_are_upstreams(package, kind, name):
    """The hashes of the build, and those computed from its description, are upstream's."""
    described = installed_description(package, kind, name)
    written = {entry['type_name']: entry['hash_string'] for entry in described['type_hashes']}
    expected = {k: v for k, v in UPSTREAM.items() if k.startswith(f'{package}/{kind}/{name}')}
    assert expected
    for type_name, value in expected.items():
        assert written[type_name] == value, type_name
    top = f'{package}/{kind}/{name}'
    assert rihs01(described['type_description_msg']) == UPSTREAM[top]


def test_the_hash_on_the_graph_is_upstreams(domain_id):
    """A publisher of each type announces upstream's hash (what DDS peers compare)."""
    with TestNode(domain_id) as probe:
        topics = {'speed_limit': (nav2_msg.SpeedLimit, 'nav2_msgs/msg/SpeedLimit'),
                  'bond': (bond_msg.Status, 'bond/msg/Status'),
                  'feedback': (nav2_action.FollowPath.Impl.FeedbackMessage,
                               'nav2_msgs/action/FollowPath_FeedbackMessage')}
        for topic, (msg_type, _) in topics.items():
            probe.create_publisher(msg_type, topic)

        def announced(topic: str) -> str:
            infos = probe.node.get_publishers_info_by_topic(topic)
            return str(infos[0].topic_type_hash) if infos else ''

        assert probe.wait_for(lambda: all(announced(t) for t in topics), 10.0)
        for topic, (_, type_name) in topics.items():
            assert announced(topic) == UPSTREAM[type_name], topic


def test_the_definitions_are_declared_for_a_ros_install():
    """package.xml depends on nav2_msgs and bond; the local builds are COLCON_IGNOREd."""
    root = ElementTree.parse(os.path.join(ROOT, 'package.xml')).getroot()
    depends = {e.text for e in root if e.tag in ('depend', 'exec_depend')}
    assert {'nav2_msgs', 'bond'} <= depends
    for package in ('nav2_msgs', 'bond'):
        assert os.path.exists(os.path.join(ROOT, 'interfaces', package, 'COLCON_IGNORE'))
