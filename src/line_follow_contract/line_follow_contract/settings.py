"""
Typed settings: frozen dataclasses whose fields say what a ROS parameter needs (no ROS here).

Every config of the workspace (``SimConfig``, ``PerceptionConfig``, ``DqnConfig``) and every
node's own settings is a ``@dataclass(frozen=True)`` derived from :class:`Settings`, each
field declared with :func:`setting`: its default, a one-line description, and an inclusive
numeric range and/or the allowed choices. From that one declaration come

* validation on construction: types (an int where a float is due and a tuple where a list is
  due are converted, as ROS and YAML hand them over), ranges, choices, no NaN or infinity,
  then the class's own :meth:`Settings.check` of combinations; an instance is always valid;
* the parameter table (:func:`parameter_table`), from which :mod:`line_follow_contract.
  parameters` declares ROS parameters with descriptors, ``--help`` blocks
  (:func:`parameter_help`) and the defaults the YAML files are checked against
  (:func:`parameter_defaults`, :func:`load_parameter_file`, :func:`parameter_file_text`).

This module imports no ROS, so core modules (the simulator, perception, the DQN) use it.
"""

from dataclasses import asdict, field, fields, MISSING, replace
import math
from typing import (Any, get_args, get_origin, get_type_hints, Iterable, Mapping, NamedTuple,
                    Optional, Tuple, Type, TypeVar)

import yaml

SettingsT = TypeVar('SettingsT', bound='Settings')


class ParameterError(ValueError):
    """A setting has a wrong type, a value outside its range or choices, or an unknown name."""


class ParameterSpec(NamedTuple):
    """One parameter: default, one-line description, inclusive range and allowed choices."""

    default: Any
    description: str
    bounds: Optional[Tuple[float, float]] = None
    choices: Optional[Tuple[str, ...]] = None

    @property
    def constraints(self) -> str:
        """Return the choices as text (a descriptor's ``additional_constraints``), or ''."""
        return f'one of: {", ".join(self.choices)}' if self.choices else ''

    @property
    def full_description(self) -> str:
        """Return the description, with the choices appended where there are any."""
        if not self.choices:
            return self.description
        return f'{self.description} ({self.constraints})'


ParameterTable = Mapping[str, ParameterSpec]


def setting(default: Any, description: str, low: Optional[float] = None,
            high: Optional[float] = None, choices: Optional[Iterable[str]] = None) -> Any:
    """Declare a settings field: default, description, inclusive ``[low, high]``, choices."""
    metadata = {'description': description,
                'bounds': None if low is None else (low, high),
                'choices': None if choices is None else tuple(choices)}
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata=metadata)
    return field(default=default, metadata=metadata)


class Settings:
    """
    Base of every settings dataclass: each field is checked (and converted) on construction.

    Subclasses are ``@dataclass(frozen=True)`` with :func:`setting` fields and override
    :meth:`check` for rules that involve more than one field. Changed copies come from
    ``dataclasses.replace`` or :meth:`from_values`, which validate again.
    """

    def __post_init__(self) -> None:
        """Convert ROS's ints-for-floats and tuples-for-lists, then check every field."""
        types = get_type_hints(type(self))
        for item in fields(self):
            value = _converted(item.name, getattr(self, item.name), types[item.name])
            object.__setattr__(self, item.name, value)
            _check_limits(item.name, value, item.metadata)
        self.check()

    def check(self) -> None:
        """Raise ParameterError for a combination of values that cannot work."""

    @classmethod
    def from_values(cls: Type[SettingsT], values: Mapping[str, Any],
                    base: Optional[SettingsT] = None) -> SettingsT:
        """Return ``base`` (default: the defaults) with ``values`` set; unknown names refused."""
        unknown = sorted(set(values) - set(parameter_names(cls)))
        if unknown:
            raise ParameterError(f'unknown {cls.__name__} parameter(s): {", ".join(unknown)}')
        return replace(cls() if base is None else base, **values)

    def values(self) -> dict:
        """Return ``{parameter name: value}``, in field order."""
        return asdict(self)


def parameter_names(settings_class: Type[Settings]) -> list:
    """Return the parameter names of a settings class, in field order."""
    return [item.name for item in fields(settings_class)]


def parameter_table(*sources: Any) -> dict:
    """
    Return the parameter table of settings classes or instances, in order.

    An instance's values are its table's defaults (a preset, say). A name in two sources is
    a programming error: two owners of one ROS parameter.
    """
    table = {}
    for source in sources:
        for item in fields(source):
            if item.name in table:
                raise ValueError(f'parameter {item.name} is declared twice')
            if isinstance(source, type):
                default = (item.default_factory() if item.default is MISSING
                           else item.default)
            else:
                default = getattr(source, item.name)
            table[item.name] = ParameterSpec(default, item.metadata['description'],
                                             item.metadata['bounds'], item.metadata['choices'])
    return table


def parameter_defaults(table: ParameterTable) -> dict:
    """Return ``{name: default}`` of a parameter table."""
    return {name: spec.default for name, spec in table.items()}


def parameter_help(table: ParameterTable) -> str:
    """Return the parameters block of a ``--help`` text: name, default, range, description."""
    lines = ['parameters (default; description):']
    for name, spec in table.items():
        limits = f' [{spec.bounds[0]}, {spec.bounds[1]}]' if spec.bounds else ''
        lines.append(f'  {name} = {spec.default!r}{limits}: {spec.full_description}')
    return '\n'.join(lines)


def parameter_text(value: Any) -> str:
    """Render a parameter value the way ``--ros-args -p name:=value`` reads it (YAML)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        # Quoted: in a flow sequence rcl's YAML parser takes 'seed:1' for a mapping.
        return '[' + ','.join(_quoted(item) if isinstance(item, str) else parameter_text(item)
                              for item in value) + ']'
    if isinstance(value, str):
        return value if value and yaml.safe_load(value) == value else _quoted(value)
    return repr(value)


def _quoted(text: str) -> str:
    """Return ``text`` as a single-quoted YAML scalar."""
    return "'" + text.replace("'", "''") + "'"


def parameter_file_text(node_name: str, values: Mapping[str, Any]) -> str:
    """Return a ROS parameters YAML document setting ``values`` on node ``node_name``."""
    return yaml.safe_dump({node_name: {'ros__parameters': dict(values)}}, sort_keys=False)


def load_parameter_file(path, node_name: str) -> dict:
    """Return the ``ros__parameters`` of ``node_name`` from a ROS parameters YAML file."""
    with open(path) as handle:
        data = yaml.safe_load(handle)
    return dict(data[node_name]['ros__parameters'])


def _converted(name: str, value: Any, annotation: Any) -> Any:
    """Return ``value`` as the field's type; raise ParameterError if it is not one."""
    if get_origin(annotation) is list:
        item_type = (get_args(annotation) or (Any,))[0]
        if isinstance(value, (list, tuple)):
            return [_converted(f'{name}[{index}]', item, item_type)
                    for index, item in enumerate(value)]
    elif annotation is Any:
        return value
    elif annotation is float and _is_number(value):
        if not math.isfinite(value):
            raise ParameterError(f'{name}={value!r} is not a finite number')
        return float(value)
    elif annotation is int and _is_number(value) and isinstance(value, int):
        return value
    elif annotation in (bool, str) and isinstance(value, annotation):
        return value
    expected = getattr(annotation, '__name__', str(annotation))
    raise ParameterError(f'{name}={value!r} has the wrong type (expected {expected})')


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_limits(name: str, value: Any, metadata: Mapping[str, Any]) -> None:
    """Raise ParameterError for a value outside the field's range or choices."""
    bounds, choices = metadata.get('bounds'), metadata.get('choices')
    if bounds is not None and not bounds[0] <= value <= bounds[1]:
        raise ParameterError(f'{name}={value!r} is outside [{bounds[0]}, {bounds[1]}]')
    if choices is not None and value not in choices:
        raise ParameterError(f'{name}={value!r} is not one of {", ".join(choices)}')
