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
The nodes' ROS parameters: descriptors, declaration and integer-to-double coercion.

The controller's schema without rclpy (``NodeSettings``, ``controller_parameter_rows``,
what ``--help`` needs) is ``parameter_schema``; its names are imported here as well.

* ``mpc_parameter_descriptor``: the ParameterDescriptor of an ``MpcConfig.describe()`` entry.
* ``as_declared_type`` (used by ``float_overrides`` for start-up overrides and by
  ``coerce_to_declared`` for later updates): ``1`` where a double is declared becomes ``1.0``.
* ``declare``: ``declare_parameter`` whose refusals (out of range, wrong type) are a
  ``ValueError`` naming the parameter, its value and the range or type expected.
* ``ControllerParameters``: the controller's configuration (MpcConfig, NodeSettings), the
  validation of a parameter update as a whole, and the updates waiting for the next tick.
* ``warn_unknown_parameters`` (every node, from ``runner.run_node``): a start-up parameter
  the node did not declare (a typo in a params file or a ``-p``) is a warning naming it
  and the closest name the node knows, instead of being ignored in silence.
* ``apply_nav2_layout`` (the controller): Nav2 controller_server's parameter layout
  (``nav2_layout``) onto the flat parameters, before they are declared.
"""

from __future__ import annotations

from dataclasses import replace
import difflib
from typing import Any, Callable, Iterable, Mapping, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from mpc_follower.core import MpcConfig
from mpc_follower.core.collision import CollisionConfig
from mpc_follower.nodes.nav2_layout import Nav2Layout, read_nav2_layout
from mpc_follower.nodes.parameter_schema import (controller_parameter_rows,  # noqa: F401
                                                 NodeSettings, PATH_DURABILITIES)

# ROS parameter type of each MpcConfig field type name (MpcConfig.describe()['type']).
_ROS_TYPES = {
    'int': ParameterType.PARAMETER_INTEGER,
    'float': ParameterType.PARAMETER_DOUBLE,
    'bool': ParameterType.PARAMETER_BOOL,
    'str': ParameterType.PARAMETER_STRING,
}


# --------------------------------------------------------------------------- descriptors


def _ros_type(type_name: str) -> int:
    """Return the ROS parameter type of an MpcConfig field type name."""
    if type_name in _ROS_TYPES:
        return _ROS_TYPES[type_name]
    if type_name.startswith('tuple[float'):
        return ParameterType.PARAMETER_DOUBLE_ARRAY
    raise TypeError(f'no ROS parameter type for MpcConfig field type {type_name!r}')


def mpc_parameter_descriptor(field: Mapping[str, Any],
                             validator: str = 'MpcConfig') -> ParameterDescriptor:
    """Return the ParameterDescriptor of one ``MpcConfig.describe()`` entry (or alike)."""
    ros_type = _ros_type(field['type'])
    unit = field.get('unit') or ''
    description = field.get('description', '') + (f' [{unit}]' if unit else '')
    lo, hi = field.get('min'), field.get('max')
    constraints = []
    if lo is not None:
        constraints.append(f'>= {lo}')
    if hi is not None:
        constraints.append(f'<= {hi}')
    constraints.append(f'validated together with the other fields by {validator}')
    descriptor = ParameterDescriptor(name=field['name'], type=ros_type, description=description,
                                     additional_constraints='; '.join(constraints))
    if lo is not None and hi is not None:
        if ros_type == ParameterType.PARAMETER_INTEGER:
            descriptor.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi),
                                                     step=1)]
        elif ros_type == ParameterType.PARAMETER_DOUBLE:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(lo), to_value=float(hi), step=0.0)]
    return descriptor


def parameter_value(value: Any) -> Any:
    """Return a default as a ROS-typed value (tuples become lists of floats)."""
    if isinstance(value, tuple):
        return [float(v) for v in value]
    return value


# --------------------------------------------------------------------------- coercion


def _float_type(default: Any) -> int | None:
    """Return DOUBLE / DOUBLE_ARRAY for a float / non-empty float sequence default, else None."""
    if isinstance(default, float):
        return ParameterType.PARAMETER_DOUBLE
    if isinstance(default, (list, tuple)) and default and \
            all(isinstance(v, float) for v in default):
        return ParameterType.PARAMETER_DOUBLE_ARRAY
    return None


def as_declared_type(parameter: Parameter, declared: int | None) -> Parameter:
    """
    Return ``parameter`` as a double (array) if it is an integer (array) and ``declared`` is.

    Users type ``1`` for ``1.0``; everything else is returned unchanged.
    """
    if parameter.type_ == Parameter.Type.INTEGER and \
            declared == ParameterType.PARAMETER_DOUBLE:
        return Parameter(parameter.name, Parameter.Type.DOUBLE, float(parameter.value))
    if parameter.type_ == Parameter.Type.INTEGER_ARRAY and \
            declared == ParameterType.PARAMETER_DOUBLE_ARRAY:
        return Parameter(parameter.name, Parameter.Type.DOUBLE_ARRAY,
                         [float(v) for v in parameter.value])
    return parameter


def _overrides(node: Node) -> dict[str, Parameter] | None:
    """Return the node's start-up overrides (what rclpy's declare consults), or None."""
    overrides = getattr(node, '_parameter_overrides', None)
    return overrides if isinstance(overrides, dict) else None


def float_overrides(node: Node, defaults: Mapping[str, Any]) -> None:
    """
    Turn integer start-up overrides of float parameters into doubles; call before declaring.

    ``-p max_linear_vel:=1`` arrives as an INTEGER, and ``declare_parameter`` with a float
    default then raises "expecting type DOUBLE" (set-parameters callbacks do not run for
    overrides). ``defaults`` maps parameter names to their defaults: a float default turns an
    integer override into a double, a list/tuple of floats an integer array into a double
    array. Relies on ``Node._parameter_overrides`` (what rclpy's declare consults); without
    it nothing changes.
    """
    overrides = _overrides(node)
    if overrides is None:
        return
    for name, default in defaults.items():
        if name in overrides:
            overrides[name] = as_declared_type(overrides[name], _float_type(default))


def coerce_to_declared(node: Node) -> Callable[[list[Parameter]], list[Parameter]]:
    """Return a pre-set-parameters callback accepting integers for declared doubles."""
    def coerce(parameters: list[Parameter]) -> list[Parameter]:
        return [as_declared_type(p, node.describe_parameter(p.name).type)
                if node.has_parameter(p.name) else p for p in parameters]
    return coerce


# --------------------------------------------------------------------------- unknown names


# Start-up parameters that ROS itself takes (the time source, the type description service,
# the QoS overrides of publishers and subscriptions), whichever node they are given to.
ROS_PARAMETERS = ('use_sim_time', 'start_type_description_service')
ROS_PARAMETER_PREFIXES = ('qos_overrides.',)


def unknown_parameters(node: Node) -> list[tuple[str, str]]:
    """
    Return (name, closest declared name or '') of each start-up parameter ``node`` lacks.

    Call once the node has declared its parameters. The start-up parameters are the
    command line's ``-p`` and those of the params files' sections that match the node
    (its name, or a wildcard such as ``/**``): rcl leaves the sections of other nodes out,
    so a file shared by several nodes is fine. What ROS takes itself (``ROS_PARAMETERS``,
    ``ROS_PARAMETER_PREFIXES``) is not unknown.
    """
    overrides = _overrides(node) or {}
    known = list(node.list_parameters([], 0).names)
    unknown = []
    for name in sorted(overrides):
        if node.has_parameter(name) or name in ROS_PARAMETERS or \
                name.startswith(ROS_PARAMETER_PREFIXES):
            continue
        close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
        unknown.append((name, close[0] if close else ''))
    return unknown


def _unknown_text(node: Node, name: str, close: str) -> str:
    """Return the warning for an unknown start-up parameter ``name`` (``close``: or '')."""
    return (f"unknown parameter '{name}' ignored: node {node.get_fully_qualified_name()} has "
            'no parameter of that name' + (f" (did you mean '{close}'?)" if close else '')
            + '; its default stays in use')


def warn_unknown_parameters(node: Node) -> list[str]:
    """Log a warning for each of ``unknown_parameters(node)``; return the warnings."""
    warnings = []
    for name, close in unknown_parameters(node):
        warnings.append(_unknown_text(node, name, close))
        node.get_logger().warning(warnings[-1])
    return warnings


# --------------------------------------------------------------------------- Nav2's layout


def apply_nav2_layout(node: Node, flat_names: Sequence[str]) -> Nav2Layout:
    """
    Read Nav2 controller_server's layout out of the start-up parameters; call before declaring.

    What it maps (``nav2_layout.read_nav2_layout``) becomes the start-up value of the flat
    parameter; the Nav2 names it read leave the overrides (they are not declared, so not
    unknown either), and its unknown ones are warned about here, with the closest Nav2 name,
    in the words of ``warn_unknown_parameters``. Its warnings are logged as warnings, what
    it takes without effect as one info line.
    """
    overrides = _overrides(node)
    if overrides is None:
        return read_nav2_layout({}, flat_names)
    layout = read_nav2_layout({n: p.value for n, p in overrides.items()}, flat_names)
    log = node.get_logger()
    for name in layout.taken:
        overrides.pop(name, None)
    for name, close in layout.unknown:
        overrides.pop(name, None)
        log.warning(_unknown_text(node, name, close))
    for name, value in layout.flat.items():
        overrides[name] = Parameter(name, value=value)
    for warning in layout.warnings:
        log.warning(f"Nav2's parameters: {warning}")
    if layout.notes:
        log.info("Nav2's parameters taken without effect: " + '; '.join(layout.notes))
    if layout.used:
        log.info(f"Nav2's parameter layout read: controller {list(layout.controllers)}, goal "
                 f'checker {list(layout.goal_checkers)}, progress checker '
                 f'{list(layout.progress_checkers)}; {len(layout.flat)} parameters set from '
                 'it (docs/nav2.md, "Using it with Nav2")')
    return layout


# --------------------------------------------------------------------------- declaration


_TYPE_NAMES = {value: name for name, value in vars(ParameterType).items()
               if name.startswith('PARAMETER_') and isinstance(value, int)}


def _type_name(ros_type: int) -> str:
    return _TYPE_NAMES.get(ros_type, str(ros_type)).removeprefix('PARAMETER_').lower()


def declare(node: Node, name: str, default: Any,
            descriptor: ParameterDescriptor | None = None) -> Any:
    """
    Declare one parameter and return its value; a refused value raises ``ValueError``.

    The message names the parameter, the value given and the range (with the parameter's
    description: why) or the type expected, instead of rclpy's "Invalid parameter value".
    """
    descriptor = descriptor if descriptor is not None else ParameterDescriptor()
    overrides = _overrides(node) or {}
    try:
        return node.declare_parameter(name, default, descriptor).value
    except InvalidParameterValueException:
        given = overrides[name].value if name in overrides else default
        ranges = list(descriptor.integer_range) + list(descriptor.floating_point_range)
        if not ranges:
            raise
        lo, hi = ranges[0].from_value, ranges[0].to_value
        raise ValueError(f"parameter '{name}' = {given!r} is out of range: must be in "
                         f'[{lo:g}, {hi:g}] ({descriptor.description})') from None
    except InvalidParameterTypeException:
        given = overrides[name].value if name in overrides else default
        want = descriptor.type or Parameter.Type.from_parameter_value(
            parameter_value(default)).value
        raise ValueError(f"parameter '{name}' = {given!r} has the wrong type: "
                         f'{_type_name(want)} expected') from None


def declare_parameters(node: Node, parameters: Iterable[tuple[str, Any, str]],
                       dynamic: Sequence[str] = ()) -> dict[str, Any]:
    """
    Declare (name, default, description) parameters; return their values by name.

    Integer overrides of float parameters become doubles first (``float_overrides``);
    ``dynamic`` names the parameters that take any type.
    """
    parameters = list(parameters)
    float_overrides(node, {name: default for name, default, _ in parameters})
    return {name: declare(node, name, default, ParameterDescriptor(
                description=text, dynamic_typing=name in dynamic))
            for name, default, text in parameters}


# --------------------------------------------------------------------------- controller


MPC_FIELDS = tuple(f['name'] for f in MpcConfig.describe())
COLLISION_FIELDS = tuple(f['name'] for f in CollisionConfig.describe())
NODE_FIELDS = tuple(f['name'] for f in NodeSettings.describe())


class ControllerParameters:
    """
    The controller's parameters: declared, validated as a whole, applied between ticks.

    ``cfg``, ``settings`` and ``collision`` (the robot's shape for the obstacle check) are in
    use; ``propose`` validates an update (MpcConfig's rules, NodeSettings' and
    CollisionConfig's) against what is in use or already pending and keeps it pending;
    ``take_pending`` and ``take_pending_collision`` hand the pending updates over (at the
    start of a tick).
    """

    def __init__(self, node: Node) -> None:
        """Declare the parameters on ``node``; a refused value raises ``ValueError``."""
        # Nav2's layout (FollowPath.<name>, the checkers): the plugin names a goal may give.
        self.nav2 = apply_nav2_layout(node, MPC_FIELDS + NODE_FIELDS + COLLISION_FIELDS)
        float_overrides(node, {f['name']: f['default']
                               for f in MpcConfig.describe() + NodeSettings.describe()
                               + CollisionConfig.describe()})
        values = {}
        for field in MpcConfig.describe():
            values[field['name']] = declare(node, field['name'],
                                            parameter_value(field['default']),
                                            mpc_parameter_descriptor(field))
        for field in NodeSettings.describe():
            value = field['default']
            ros_type = Parameter.Type.from_parameter_value(value).value
            values[field['name']] = declare(node, field['name'], value, ParameterDescriptor(
                name=field['name'], type=ros_type, description=field['description'],
                read_only=field['read_only']))
        for field in CollisionConfig.describe():
            values[field['name']] = declare(node, field['name'], field['default'],
                                            mpc_parameter_descriptor(field, 'CollisionConfig'))
        try:
            self.cfg = MpcConfig.from_mapping({name: values[name] for name in MPC_FIELDS})
            self.settings = NodeSettings(**{name: values[name] for name in NODE_FIELDS})
            self.collision = CollisionConfig.from_mapping(
                {name: values[name] for name in COLLISION_FIELDS})
        except (ValueError, TypeError) as exc:
            raise ValueError(f'invalid parameters: {exc}') from None
        self.pending_cfg: MpcConfig | None = None
        self.pending_settings: NodeSettings | None = None
        self.pending_collision: CollisionConfig | None = None

    def propose(self, parameters: Iterable[Parameter]) -> str:
        """Validate an update as a whole and keep it pending; return '' or why it is refused."""
        parameters = list(parameters)
        mpc_changes = {p.name: p.value for p in parameters if p.name in MPC_FIELDS}
        node_changes = {p.name: p.value for p in parameters if p.name in NODE_FIELDS}
        collision_changes = {p.name: p.value for p in parameters if p.name in COLLISION_FIELDS}
        try:
            cfg = (self.pending_cfg or self.cfg).replace(**mpc_changes) \
                if mpc_changes else None
            settings = replace(self.pending_settings or self.settings, **node_changes) \
                if node_changes else None
            collision = (self.pending_collision or self.collision).replace(
                **collision_changes) if collision_changes else None
        except (ValueError, TypeError) as exc:
            return str(exc)
        if collision is not None:
            self.pending_collision = collision
        if cfg is not None:
            self.pending_cfg = cfg
        if settings is not None:
            self.pending_settings = settings
        return ''

    def take_pending(self) -> tuple[MpcConfig | None, NodeSettings | None]:
        """Return the pending (MpcConfig, NodeSettings) updates (None: none) and forget them."""
        pending = (self.pending_cfg, self.pending_settings)
        self.pending_cfg = self.pending_settings = None
        return pending

    def take_pending_collision(self) -> CollisionConfig | None:
        """Return the pending CollisionConfig update (None: none) and forget it."""
        pending, self.pending_collision = self.pending_collision, None
        return pending
