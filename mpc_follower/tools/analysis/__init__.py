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
The analysis of a bag behind ``analyze``, one module a job.

``load`` (which topics, decoding, every time on one clock: ``BagData``), ``metrics`` (the
tracking window and the metrics document, ``metrics.json``), ``plots`` (the PNG figures,
the only module that imports matplotlib) and ``table`` (the metrics as a text table).
``mpc_follower.tools.analyze`` runs them and is the command line.
"""
