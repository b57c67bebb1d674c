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
The controller node with Nav2's local costmap as its obstacle source, over DDS.

The probe plays the robot in lockstep with the controller (``ProbeSim`` of
test_controller_node.py) and a costmap: every second step (10 Hz at 20 Hz ticks) it
publishes a nav_msgs/OccupancyGrid of its own world (circles) on ``local_costmap/costmap``,
as Nav2's costmap_2d publishes one: 5 cm cells, 100 (lethal) where a cell's square meets a
circle, 99 (inscribed) in a band about it and 50 beyond, stamped with the step's time. The
grid is in its own frame 'local_map', placed in 'odom' by ``/tf_static`` with an offset and
a turn, so the controller must place it through TF. The clearance is the probe's: from the
robot's disc to the circles at every step. Figures in simulated time; ``pytest -s`` prints.
"""

from __future__ import annotations

import math
from typing import Any, Iterator

from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import OccupancyGrid
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import domain_id_fixture, node_processes_fixture, TestNode  # noqa: F401
from test_controller_node import (cmd, commands_after, controller_params, diagnostics_of,
                                  EPS, is_moving, is_zero, report, Rig, stamp_ns, TICK,
                                  TICK_NS, WAIT, wait_reaction, wait_steady)

from mpc_follower.conversions import yaw_to_quaternion
from mpc_follower.core.collision import reaction_time, stopping_distance
from mpc_follower.core.costmap import half_diagonal
from mpc_follower.core.paths import straight_line
from mpc_follower.core.scan import inverse_transform_points, transform_points
from mpc_follower.grid_conversions import grid_to_occupancy_grid, occupancy_grid_to_grid

tf2_msgs = pytest.importorskip('tf2_msgs.msg')

RADIUS = 0.2            # m, the controller's default disc
MARGIN = 0.05           # m, its default collision_margin
RES = 0.05              # m, Nav2's default cell
EVERY = 2               # steps between costmaps: 10 Hz at 20 Hz ticks
PERIOD = EVERY * TICK
TIMEOUT = 0.5           # s, costmap_timeout in these tests
SPEED = 0.5             # m/s
GRID_POSE = (-1.0, -1.5, 0.3)    # odom -> local_map
SHAPE = (80, 140)                # rows (y), columns (x): 4 m x 7 m
NATIVE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL)   # as costmap_2d publishes


def rasterize(circles: np.ndarray) -> np.ndarray:
    """Return the grid's values (SHAPE) for circles (K, 3) in odom, as Nav2 would mark them."""
    rows, cols = np.mgrid[0:SHAPE[0], 0:SHAPE[1]]
    local = np.column_stack([(cols.ravel() + 0.5) * RES, (rows.ravel() + 0.5) * RES])
    values = np.zeros(len(local), dtype=np.int8)
    for x, y, r in circles:
        c = inverse_transform_points([[x, y]], GRID_POSE)[0]    # the circle in the grid frame
        # Distance from the circle's centre to each cell's square (axes of the grid).
        dx = np.maximum(np.abs(local[:, 0] - c[0]) - 0.5 * RES, 0.0)
        dy = np.maximum(np.abs(local[:, 1] - c[1]) - 0.5 * RES, 0.0)
        d = np.hypot(dx, dy) - r
        values = np.maximum(values, np.where(d < 0.0, 100, np.where(d < 0.1, 99, np.where(
            d < 0.3, 50, 0))).astype(np.int8))
    return values.reshape(SHAPE)


class Costmap:
    """The probe's costmap on the lockstep sim, and the clearance at every step."""

    def __init__(self, rig: Rig) -> None:
        self.rig = rig
        self.sim = rig.sim
        self.circles = np.zeros((0, 3))
        self._values = rasterize(self.circles)
        self.on = True
        self.malformed = False
        self.last_ns: int | None = None
        self.after: Any = None      # called with the sim time after each costmap
        self.clearances: list[tuple[int, float]] = []
        self.pub = rig.probe.create_publisher(OccupancyGrid, 'local_costmap/costmap', NATIVE)
        self.tf_pub = rig.probe.create_publisher(tf2_msgs.TFMessage, '/tf_static', NATIVE)
        mount = TransformStamped()
        mount.header.frame_id = 'odom'
        mount.child_frame_id = 'local_map'
        mount.transform.translation.x, mount.transform.translation.y = GRID_POSE[:2]
        mount.transform.rotation = yaw_to_quaternion(GRID_POSE[2])
        self.tf_pub.publish(tf2_msgs.TFMessage(transforms=[mount]))
        self.sim.on_step = self._step
        assert rig.probe.wait_for_subscribers(self.pub, timeout=WAIT), rig.proc.describe()
        assert rig.probe.wait_for_subscribers(self.tf_pub, timeout=WAIT), rig.proc.describe()

    def place(self, *circles: tuple[float, float, float]) -> None:
        """Put circles (x, y, r) in odom into the world (the next costmap shows them)."""
        self.circles = np.array(circles, dtype=float).reshape(-1, 3)
        self._values = rasterize(self.circles)

    def clearance(self, pose: np.ndarray) -> float:
        c = self.circles
        if not len(c):
            return math.inf
        return float(np.min(np.hypot(c[:, 0] - pose[0], c[:, 1] - pose[1]) - c[:, 2])) - RADIUS

    def _step(self, t_ns: int) -> None:
        self.clearances.append((t_ns, self.clearance(self.sim.pose)))
        if not self.on or (t_ns // TICK_NS) % EVERY:
            return
        msg = grid_to_occupancy_grid(self._values, RES, (0.0, 0.0, 0.0), 'local_map',
                                     t_ns * 1e-9)
        if self.malformed:
            msg.info.width += 1     # the values no longer fill the grid
            self.malformed = False
        self.pub.publish(msg)
        self.last_ns = t_ns
        if self.after is not None:
            self.after(t_ns)

    def min_clearance(self, after_ns: int = 0) -> float:
        return min((c for t, c in self.clearances if t > after_ns), default=math.inf)


@pytest.fixture(name='probe')
def probe_fixture(domain_id) -> Iterator[TestNode]:
    """Yield the probe node."""
    with TestNode(domain_id) as probe:
        yield probe


def make_rig(node_processes: Any, probe: TestNode, **params: Any) -> Rig:
    """Start a controller checking the costmap; return its lockstep rig."""
    proc = node_processes.start('controller', params=controller_params(
        use_collision_detection=True, desired_linear_vel=SPEED, max_linear_vel=SPEED,
        costmap_timeout=TIMEOUT, **params))
    rig = Rig(proc, probe, 'ok')
    rig.begin()
    return rig


def values(rig: Rig) -> dict[str, str]:
    return diagnostics_of(rig.diag.last)[2]


def test_a_costmap_obstacle_stops_the_robot_before_it_and_a_stale_costmap_stops_it(
        node_processes, probe):
    """
    Costmap only: waits for one, stops before a circle on the path, stops when it goes stale.

    No costmap yet: not moving. A circle on the path: stopped with the margin kept from
    every occupied cell. The costmap stops coming: zero and stale_costmap.
    """
    rig = make_rig(node_processes, probe, observation_sources='costmap')
    costmap = Costmap(rig)
    costmap.on = False
    assert rig.sim.wait_ticks(3), rig.proc.output()
    t0 = rig.publish_path(straight_line(length=4.0, points=200))
    assert rig.wait_diagnostics(lambda v: v['status'] == 'no_costmap'), rig.log()
    assert 'local_costmap/costmap' in diagnostics_of(rig.diag.last)[1]
    assert all(is_zero(m) for m in commands_after(rig.cmds, t0))

    costmap.place((2.0, 0.0, 0.15))
    costmap.on = True
    t_on = rig.sim.t_ns
    assert wait_reaction(probe, rig.cmds, t_on, is_moving) is not None, rig.log()
    assert probe.wait_for(lambda: any(m for m in commands_after(rig.cmds, t_on)
                                      if cmd(m)[0] > SPEED - 0.01),
                          WAIT), rig.log()
    assert rig.wait_diagnostics(lambda v: v['status'] == 'blocked'), rig.log()
    v = values(rig)
    assert v['collision_source'] == 'costmap' and v['collision_status'] == 'blocked', v
    assert wait_steady(probe, rig.cmds, is_zero, count=20), rig.log()
    closest = costmap.min_clearance(t0)
    stopped_x = rig.sim.pose[0]
    # The nearest cell marked 100 (lethal) meets the circle; the margin is kept from it.
    cells = np.argwhere(rasterize(costmap.circles) >= 99)
    centres = transform_points((cells[:, ::-1] + 0.5) * RES, GRID_POSE)
    to_cells = float(np.min(np.hypot(centres[:, 0] - stopped_x, centres[:, 1]))) - RADIUS
    report('costmap: closest approach to the circle', closest, 'm')
    report('costmap: clearance to the nearest occupied cell centre when stopped', to_cells, 'm')
    report('costmap: clearance reported', float(v['clearance']), 'm')
    assert closest > MARGIN, closest
    assert MARGIN + half_diagonal(RES) - 1e-3 <= to_cells, to_cells
    assert stopped_x < 2.0 - 0.15 - RADIUS - MARGIN

    costmap.on = False     # stopped already: the status says why it stays
    assert rig.wait_diagnostics(lambda v: v['status'] == 'stale_costmap'), rig.log()
    assert 'costmap_timeout' in diagnostics_of(rig.diag.last)[1]
    assert all(is_zero(m) for m in commands_after(rig.cmds, costmap.last_ns))
    assert rig.proc.running()


def test_a_dead_costmap_stops_within_costmap_timeout_and_a_malformed_one_is_refused(
        node_processes, probe):
    """The scan and the costmap: no obstacle; the costmap stops: zero; a bad one: refused."""
    from test_obstacles_node import Laser
    rig = make_rig(node_processes, probe, observation_sources='scan costmap')
    laser = Laser(rig)
    step = rig.sim.on_step
    costmap = Costmap(rig)
    costmap_step = rig.sim.on_step

    def both(t_ns: int) -> None:
        step(t_ns)
        costmap_step(t_ns)
    rig.sim.on_step = both
    assert rig.sim.wait_ticks(3), rig.proc.output()
    rig.publish_path(straight_line(length=40.0, points=400))
    assert wait_steady(probe, rig.cmds, is_moving), rig.log()
    assert values(rig)['collision_status'] == 'clear', values(rig)

    costmap.on = False
    last = costmap.last_ns
    stale = wait_reaction(probe, rig.cmds, last, is_zero)
    report(f'dead costmap -> zero (costmap_timeout {TIMEOUT} s), sim time from the last',
           stale)
    assert stale is not None and TIMEOUT - EPS <= stale <= TIMEOUT + TICK + EPS, stale
    assert all(is_moving(m) for m in commands_after(rig.cmds, last)
               if stamp_ns(m) < last + stale * 1e9 - TICK_NS / 2)
    assert rig.wait_diagnostics(lambda v: v['status'] == 'stale_costmap'), rig.log()
    assert laser.last_ns is not None and laser.last_ns > last   # the scan lives on
    # The costmap binds, and the scan's age is still reported (a scan comes every PERIOD).
    v = values(rig)
    assert v['collision_source'] == 'costmap', v
    assert 0.0 <= float(v['scan_age']) <= PERIOD + TICK + EPS, v
    assert float(v['costmap_age']) > TIMEOUT, v
    t_back = rig.sim.t_ns
    costmap.on = True
    resume = wait_reaction(probe, rig.cmds, t_back, is_moving)
    report('costmap back -> moving, sim time', resume)
    assert resume is not None and resume <= PERIOD + 2 * TICK + EPS, resume

    costmap.malformed = True
    assert probe.wait_for(lambda: not costmap.malformed, WAIT)
    t_bad = costmap.last_ns
    stop = wait_reaction(probe, rig.cmds, t_bad - 1, is_zero)
    assert stop is not None and stop <= TICK + EPS, stop
    assert rig.wait_log('malformed costmap refused'), rig.log()
    resume = wait_reaction(probe, rig.cmds, t_bad, is_moving)
    assert resume is not None and resume <= PERIOD + 2 * TICK + EPS, resume
    assert rig.proc.running()


def test_a_costmap_obstacle_appearing_at_the_stopping_distance_is_not_touched(
        node_processes, probe):
    """
    At full speed a lethal circle appears just after a costmap, as close as braking allows.

    Its nearest lethal cell's square comes at least stopping distance + margin + half a
    diagonal ahead of the disc (the reaction time with the costmap's 0.1 s period): no
    contact.
    """
    # Lethal cells only (100): the inscribed band (99) in front of the circle is free.
    rig = make_rig(node_processes, probe, observation_sources='costmap',
                   lethal_cost_threshold=100)
    costmap = Costmap(rig)
    assert rig.sim.wait_ticks(3), rig.proc.output()
    rig.publish_path(straight_line(length=12.0, points=600))
    assert probe.wait_for(lambda: rig.cmds.last is not None and
                          cmd(rig.cmds.last)[0] >= SPEED - 0.01, WAIT), rig.log()
    brake = stopping_distance(SPEED + 1.0 * TICK, reaction_time(PERIOD, TICK), 1.0)
    placed: list[int] = []

    def appear(t_ns: int) -> None:
        if not placed:
            ahead = RADIUS + MARGIN + half_diagonal(RES) + brake + RES + 1e-3
            costmap.place((rig.sim.pose[0] + ahead + 0.1, 0.0, 0.1))
            placed.append(t_ns)
    costmap.after = appear
    assert probe.wait_for(lambda: bool(placed), WAIT)
    assert wait_steady(probe, rig.cmds, is_zero, count=20), rig.log()
    closest = costmap.min_clearance(placed[0])
    report(f'costmap obstacle appeared {brake + MARGIN:.3f} m (+ a cell) ahead of the disc '
           f'at {SPEED} m/s: closest approach', closest, 'm')
    assert closest > 0.0, closest
    assert rig.wait_diagnostics(lambda v: v['status'] == 'blocked'), rig.log()
    assert rig.proc.running()


def test_an_occupancy_grid_message_reads_back_and_a_malformed_one_is_refused():
    """grid_conversions: values, cell size, origin with its yaw; a short grid is refused."""
    values = rasterize(np.array([[1.0, 0.5, 0.2]]))
    msg = grid_to_occupancy_grid(values, RES, (1.0, -2.0, 0.4), 'local_map', 3.5)
    grid = occupancy_grid_to_grid(msg)
    assert np.array_equal(grid.data, values) and grid.resolution == pytest.approx(RES)
    assert grid.origin == pytest.approx((1.0, -2.0, 0.4))
    msg.info.height += 1
    with pytest.raises(ValueError, match='values for a grid of'):
        occupancy_grid_to_grid(msg)
