"""
Declare a node's ROS parameters from one table: default, description and range each.

Every node of the workspace declares its parameters through :func:`declare_parameters`, so
each parameter is declared once, always with a ``ParameterDescriptor`` (its description, and a
numeric range where it has one), and :func:`parameter_defaults` gives the same table's defaults
to the tests that check the installed YAML files against the code.
"""

from typing import Any, Mapping, Optional, Sequence, Tuple

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

# name -> (default, description, (low, high) or None)
ParameterTable = Mapping[str, Tuple[Any, str, Optional[Sequence[float]]]]


def descriptor(description: str, default: Any,
               bounds: Optional[Sequence[float]] = None) -> ParameterDescriptor:
    """Return a descriptor with the description and, for numbers, the inclusive range."""
    result = ParameterDescriptor(description=description)
    if bounds is None or isinstance(default, bool):
        return result
    low, high = bounds
    if isinstance(default, float):
        result.floating_point_range = [FloatingPointRange(from_value=float(low),
                                                          to_value=float(high))]
    elif isinstance(default, int):
        result.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
    return result


def declare_parameters(node, table: ParameterTable) -> dict:
    """Declare every parameter of ``table`` on ``node``; return ``{name: value}`` as set."""
    values = {}
    for name, (default, description, bounds) in table.items():
        values[name] = node.declare_parameter(
            name, default, descriptor(description, default, bounds)).value
    return values


def parameter_defaults(table: ParameterTable) -> dict:
    """Return ``{name: default}`` of a parameter table."""
    return {name: default for name, (default, _, _) in table.items()}


def parameter_text(value: Any) -> str:
    """Render a parameter value the way ``--ros-args -p name:=value`` reads it (YAML)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(parameter_text(item) for item in value) + ']'
    if isinstance(value, str):
        return "''" if value == '' else value
    return repr(value)


def load_parameter_file(path, node_name: str) -> dict:
    """Return the ``ros__parameters`` of ``node_name`` from a ROS parameters YAML file."""
    import yaml

    with open(path) as handle:
        data = yaml.safe_load(handle)
    return dict(data[node_name]['ros__parameters'])
