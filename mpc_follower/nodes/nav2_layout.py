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
Nav2 controller_server's parameter layout read onto the controller's own (flat) parameters.

A Nav2 params file's ``controller_server`` section names the controller plugins
(``controller_plugins: ["FollowPath"]``, each plugin's parameters under its name:
``FollowPath.desired_linear_vel``), the goal and progress checkers (``goal_checker_plugins``,
``progress_checker_plugins``, each entry with its ``plugin:`` type and parameters) and a few
parameters of controller_server itself. ``read_nav2_layout`` turns the start-up parameters
(name -> value) into the controller's flat parameters (``Nav2Layout.flat``), the plugin names
a goal may give (``controllers``, ``goal_checkers``, ``progress_checkers``), the names it
read (``taken``: not unknown), the unknown ones with the closest known name, and what it
has to say (``warnings``, ``notes``). No ROS here; ``parameters.apply_nav2_layout`` applies
it to a node before the parameters are declared.

Which value wins (docs/nav2.md, "Using it with Nav2"): a goal checker's (or progress
checker's) parameter, with its plugin's Nav2 defaults, over ``FollowPath.<name>``, over the
top-level ``<name>``; a lower one that was given and differs is a warning. The goal checker
decides a goal's success in Nav2, so its ``xy_goal_tolerance`` (Nav2's default 0.25 m) is
the controller's goal tolerance, not the controller's own default 0.05 m.
"""

from __future__ import annotations

from dataclasses import dataclass
import difflib
from typing import Any, Collection, Mapping

# The plugin type this controller answers to in ``FollowPath.plugin`` (any other is a
# warning: this node is the mpc_follower controller whatever the file names).
PLUGIN_TYPE = 'mpc_follower::MpcFollower'

CONTROLLER_PLUGINS = 'controller_plugins'
GOAL_CHECKER_PLUGINS = 'goal_checker_plugins'
PROGRESS_CHECKER_PLUGINS = 'progress_checker_plugins'
# The entries taken when a list is not given (those of Nav2's nav2_params.yaml).
DEFAULT_IDS = {CONTROLLER_PLUGINS: 'FollowPath', GOAL_CHECKER_PLUGINS: 'general_goal_checker',
               PROGRESS_CHECKER_PLUGINS: 'progress_checker'}

# Checker plugin type -> its parameters with Nav2 Jazzy's defaults (nav2_controller
# plugins), each the flat parameter of the same name unless ``CHECKER_TARGETS`` says
# otherwise. Types are written 'nav2_controller::X' (the older 'nav2_controller/X' is taken
# too).
GOAL_CHECKERS: dict[str, dict[str, Any]] = {
    'nav2_controller::SimpleGoalChecker': {
        'xy_goal_tolerance': 0.25, 'yaw_goal_tolerance': 0.25, 'stateful': True},
    'nav2_controller::StoppedGoalChecker': {
        'xy_goal_tolerance': 0.25, 'yaw_goal_tolerance': 0.25, 'stateful': True,
        'trans_stopped_velocity': 0.25, 'rot_stopped_velocity': 0.25},
}
PROGRESS_CHECKERS: dict[str, dict[str, Any]] = {
    'nav2_controller::SimpleProgressChecker': {
        'required_movement_radius': 0.5, 'movement_time_allowance': 10.0},
}
# A checker parameter without a flat counterpart -> why it is taken without effect.
CHECKER_WITHOUT_EFFECT = {
    'stateful': 'the controller turns in place at the goal position and keeps the position '
                'while it turns, stateful or not',
}

# RPP-style ``FollowPath.latency_compensation.<name>`` -> the flat drive-train parameter.
# A target that is not a parameter of this controller (yet) is a warning, the value unused.
LATENCY_COMPENSATION = {
    'linear.delay': 'linear_delay',
    'angular.delay': 'angular_delay',
    'linear.time_constant': 'linear_time_constant',
    'angular.time_constant': 'angular_time_constant',
    'linear.gain': 'linear_gain',
    'angular.gain': 'angular_gain',
    'linear.deadband': 'linear_deadband',
    'angular.deadband': 'angular_deadband',
}
LATENCY_PREFIX = 'latency_compensation.'
LATENCY_ENABLED = 'enabled'
LATENCY_WITHOUT_EFFECT = {
    'use_lead_compensation': "the MPC plans through the drive-train model: RPP's lead "
                             'compensation has no counterpart',
    'invert_actuation': "the MPC plans through the drive-train model: RPP's inverted "
                        'actuation has no counterpart',
}

# A ``FollowPath.<name>`` of another name than the flat one (RPP's and Nav2's names).
PLUGIN_ALIASES = {'transform_tolerance': 'transform_timeout'}

# controller_server's own parameters that are flat ones here (controller_frequency,
# speed_limit_topic, odom_topic, enable_stamped_cmd_vel: the same name at the top level) need
# nothing; its parameters without a counterpart here -> why.
SERVER_WITHOUT_EFFECT = {
    'min_x_velocity_threshold': 'odometry is not thresholded',
    'min_y_velocity_threshold': 'odometry is not thresholded',
    'min_theta_velocity_threshold': 'odometry is not thresholded',
    'failure_tolerance': 'a failed solve applies the previous plan (max_fallback_steps)',
    'publish_zero_velocity': 'a zero is always published at the end of a goal',
    'use_realtime_priority': 'no real-time priority is taken',
    'costmap_update_timeout': 'no costmap is hosted here',
    'odom_duration': 'the latest odometry is used, not an average',
}


@dataclass(frozen=True)
class Nav2Layout:
    """What a Nav2 controller_server layout says, in this controller's terms."""

    flat: Mapping[str, Any]                 # flat parameter name -> value to start with
    taken: tuple[str, ...]                  # the Nav2 names read (not unknown)
    unknown: tuple[tuple[str, str], ...]    # (Nav2 name, closest known Nav2 name or '')
    controllers: tuple[str, ...]            # the names a goal's controller_id may give
    goal_checkers: tuple[str, ...]
    progress_checkers: tuple[str, ...]
    warnings: tuple[str, ...]
    notes: tuple[str, ...]                  # taken without effect, and why

    @property
    def used(self) -> bool:
        """Whether the start-up parameters had anything of Nav2's layout."""
        return bool(self.taken or self.unknown)


def _type(value: Any) -> str:
    """Return a plugin type with '::' (Nav2 has taken 'pkg/Type' too)."""
    return str(value).replace('/', '::')


def _names(value: Any, default: str) -> list[str]:
    """Return a plugin list parameter's entries (a string is one entry)."""
    if value is None:
        return [default]
    if isinstance(value, str):
        return [value]
    return [str(v) for v in value]


class _Reader:
    """One reading of the start-up parameters (the state ``read_nav2_layout`` builds up)."""

    def __init__(self, given: Mapping[str, Any], flat_names: Collection[str]) -> None:
        self.given = dict(given)
        self.flat_names = set(flat_names)
        self.taken: set[str] = set()
        self.unknown: list[tuple[str, str]] = []
        self.warnings: list[str] = []
        self.notes: list[str] = []
        # flat name -> (value, Nav2 name it came from, rank: 2 checker, 1 plugin)
        self.flat: dict[str, tuple[Any, str, int]] = {}

    def take(self, name: str) -> Any:
        self.taken.add(name)
        return self.given[name]

    def set_flat(self, flat: str, value: Any, source: str, rank: int) -> None:
        if flat not in self.flat_names:
            self.warnings.append(f'{source} = {value!r} ignored: this controller has no '
                                 f"'{flat}' parameter (yet)")
            return
        old = self.flat.get(flat)
        if old is None or rank > old[2]:
            if old is not None and old[0] != value:
                self._overruled(flat, (value, source), old[:2])
            self.flat[flat] = (value, source, rank)
        elif old[0] != value:
            self._overruled(flat, old[:2], (value, source))

    def _overruled(self, flat: str, used: tuple[Any, str], other: tuple[Any, str]) -> None:
        self.warnings.append(f'{flat}: {used[1]} = {used[0]!r} is used, not {other[1]} = '
                             f'{other[0]!r} (see docs/nav2.md, "Using it with Nav2")')

    def entry_names(self, prefix: str) -> list[str]:
        return sorted(n for n in self.given if n.startswith(prefix + '.'))

    def unknown_name(self, name: str, known: Collection[str]) -> None:
        close = difflib.get_close_matches(name, sorted(known), n=1, cutoff=0.6)
        self.taken.discard(name)
        self.unknown.append((name, close[0] if close else ''))


def _read_controllers(r: _Reader) -> tuple[str, ...]:
    """Read ``controller_plugins`` and the first entry's parameters; return the names."""
    given = CONTROLLER_PLUGINS in r.given
    names = _names(r.take(CONTROLLER_PLUGINS) if given else None,
                   DEFAULT_IDS[CONTROLLER_PLUGINS])
    if not names:
        r.warnings.append(f'{CONTROLLER_PLUGINS} is empty: taken as '
                          f"['{DEFAULT_IDS[CONTROLLER_PLUGINS]}']")
        names = [DEFAULT_IDS[CONTROLLER_PLUGINS]]
    ours, others = names[0], names[1:]
    for other in others:
        r.warnings.append(f"controller plugin '{other}' is not offered: this node is one "
                          f"controller, '{ours}'; a goal naming '{other}' ends with code 101")
        for name in r.entry_names(other):
            r.take(name)
    plugin = f'{ours}.plugin'
    if plugin in r.given and _type(r.take(plugin)) != PLUGIN_TYPE:
        r.warnings.append(f'{plugin} is {r.given[plugin]!r}: this node is the mpc_follower '
                          f"controller ('{PLUGIN_TYPE}'); the {ours}.* parameters it knows "
                          'are taken')
    known = {f'{ours}.plugin'} | {f'{ours}.{n}' for n in r.flat_names} \
        | {f'{ours}.{n}' for n in PLUGIN_ALIASES} \
        | {f'{ours}.{LATENCY_PREFIX}{n}' for n in
           (*LATENCY_COMPENSATION, LATENCY_ENABLED, *LATENCY_WITHOUT_EFFECT)}
    latency: dict[str, Any] = {}
    for name in r.entry_names(ours):
        if name == plugin:
            continue
        if name not in known:
            r.unknown_name(name, known)
            continue
        value = r.take(name)
        param = name[len(ours) + 1:]
        if param.startswith(LATENCY_PREFIX):
            latency[param[len(LATENCY_PREFIX):]] = (name, value)
        else:
            r.set_flat(PLUGIN_ALIASES.get(param, param), value, name, 1)
    _read_latency(r, ours, latency)
    return (ours,)


def _read_latency(r: _Reader, ours: str, latency: Mapping[str, tuple[str, Any]]) -> None:
    """Map ``<ours>.latency_compensation.*`` onto the drive-train parameters."""
    enabled = latency.get(LATENCY_ENABLED, ('', False))[1]
    axes = [(latency[k][0], latency[k][1], target) for k, target in LATENCY_COMPENSATION.items()
            if k in latency]
    if axes and not enabled:
        r.warnings.append(f'{ours}.{LATENCY_PREFIX}* given while {ours}.{LATENCY_PREFIX}'
                          f'{LATENCY_ENABLED} is not true: not applied (as RPP)')
        return
    for key, why in LATENCY_WITHOUT_EFFECT.items():
        if key in latency:
            r.notes.append(f'{latency[key][0]}: no effect here ({why})')
    done: dict[str, tuple[str, Any]] = {}
    for name, value, target in axes:
        if target in done:
            if done[target][1] != value:
                r.warnings.append(f'{target}: {done[target][0]} = {done[target][1]!r} is '
                                  f'used, not {name} = {value!r} (one {target} for both axes '
                                  'here)')
            continue
        done[target] = (name, value)
        r.set_flat(target, value, name, 1)


def _read_checkers(r: _Reader, kind: str, plugins: Mapping[str, Mapping[str, Any]]
                   ) -> tuple[str, ...]:
    """Read one checker list and its first entry offered here; return the names offered."""
    label = kind.removesuffix('_plugins').replace('_', ' ')
    given = kind in r.given
    names = _names(r.take(kind) if given else None, DEFAULT_IDS[kind])
    offered = []
    for entry in names:
        plugin = f'{entry}.plugin'
        if not given and not r.entry_names(entry):
            offered.append(entry)        # the default name, nothing configured under it
            continue
        if plugin in r.given:
            kind_type = _type(r.take(plugin))
        else:
            kind_type = next(iter(plugins))
            r.warnings.append(f"{plugin} is not given: taken as '{kind_type}'")
        if kind_type not in plugins:
            r.warnings.append(f"{label} '{entry}': plugin '{r.given.get(plugin)}' is not "
                              f"offered (offered: {', '.join(plugins)}); its parameters are "
                              f"ignored and a goal naming '{entry}' ends with code 100")
            for name in r.entry_names(entry):
                r.take(name)
            continue
        if offered:
            r.warnings.append(f"{label} '{entry}' is not offered: one {label} here, "
                              f"'{offered[0]}'; a goal naming '{entry}' ends with code 100")
            for name in r.entry_names(entry):
                r.take(name)
            continue
        offered.append(entry)
        defaults = plugins[kind_type]
        known = {plugin} | {f'{entry}.{p}' for p in defaults}
        values = dict(defaults)
        for name in r.entry_names(entry):
            if name == plugin:
                continue
            if name not in known:
                r.unknown_name(name, known)
                continue
            values[name[len(entry) + 1:]] = r.take(name)
        for param, value in values.items():
            name = f'{entry}.{param}'
            if param not in CHECKER_WITHOUT_EFFECT:
                source = name if name in r.given else f'{name} ({kind_type} default)'
                r.set_flat(param, value, source, 2)
            elif name in r.given:
                r.notes.append(f'{name} = {value!r}: {CHECKER_WITHOUT_EFFECT[param]}')
    return tuple(offered)


def read_nav2_layout(given: Mapping[str, Any], flat_names: Collection[str]) -> Nav2Layout:
    """
    Read Nav2's controller_server layout out of start-up parameters (name -> value).

    ``flat_names`` are the controller's own parameters. A top-level flat parameter given as
    well stays given (it is the flat parameter); the layout's value wins over it, with a
    warning when they differ. Names outside the layout are left alone (neither taken nor
    unknown): the node's own check of unknown parameters sees them.
    """
    r = _Reader(given, flat_names)
    for name, why in SERVER_WITHOUT_EFFECT.items():
        if name in r.given:
            r.take(name)
            r.notes.append(f'{name}: no effect here ({why})')
    controllers = _read_controllers(r)
    goal_checkers = _read_checkers(r, GOAL_CHECKER_PLUGINS, _typed(GOAL_CHECKERS))
    progress_checkers = _read_checkers(r, PROGRESS_CHECKER_PLUGINS, _typed(PROGRESS_CHECKERS))
    # A top-level flat parameter that was given and differs from what the layout sets.
    for flat, (value, source, _) in r.flat.items():
        if flat in r.given and r.given[flat] != value:
            r._overruled(flat, (value, source), (r.given[flat], flat))
    return Nav2Layout(
        flat={flat: value for flat, (value, _, _) in r.flat.items()},
        taken=tuple(sorted(r.taken)), unknown=tuple(r.unknown), controllers=controllers,
        goal_checkers=goal_checkers, progress_checkers=progress_checkers,
        warnings=tuple(r.warnings), notes=tuple(r.notes))


def _typed(plugins: Mapping[str, Mapping[str, Any]]) -> dict[str, Mapping[str, Any]]:
    return {_type(k): v for k, v in plugins.items()}
