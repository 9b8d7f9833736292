"""
The ROS side of typed settings: declare a settings dataclass's fields as a node's parameters.

Every node declares its parameters through :func:`declare`, one settings class (see
:mod:`line_follow_contract.settings`) at a time, so each parameter is declared once, always
with a ``ParameterDescriptor`` (its description with the choices, and a
``FloatingPointRange`` / ``IntegerRange`` where it has a range), and comes back as a validated,
frozen instance: a value ROS let through but the settings refuse (a NaN, two fields that
contradict each other) is a ``ParameterError`` with one line naming it.
"""

from typing import Optional, Type

from line_follow_contract.settings import parameter_table, ParameterSpec, SettingsT
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node

# Parameters every rclpy node declares by itself; they are no settings of this workspace.
IMPLICIT_PARAMETERS = frozenset({'use_sim_time', 'start_type_description_service'})


def descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """Return a parameter's descriptor: description, inclusive numeric range, choices."""
    # Choices go where ROS 2 keeps constraints that have no field of their own, so `ros2 param
    # describe` shows them as constraints and the description stays the description.
    result = ParameterDescriptor(description=spec.description,
                                 additional_constraints=spec.constraints)
    if spec.bounds is None or isinstance(spec.default, bool):
        return result
    low, high = spec.bounds
    if isinstance(spec.default, float):
        result.floating_point_range = [FloatingPointRange(from_value=float(low),
                                                          to_value=float(high))]
    elif isinstance(spec.default, int):
        result.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
    return result


def declare(node: Node, settings_class: Type[SettingsT],
            defaults: Optional[SettingsT] = None) -> SettingsT:
    """
    Declare every field of ``settings_class`` as a parameter of ``node``; return their values.

    ``defaults`` (an instance, a preset say) gives the declared defaults; without it the
    class's own. Overrides from the command line or a parameters file are what comes back.
    """
    values = {name: node.declare_parameter(name, spec.default, descriptor(spec)).value
              for name, spec in parameter_table(defaults or settings_class).items()}
    return settings_class.from_values(values)


def own_parameter_names(node: Node) -> set:
    """Return the names of the parameters ``node`` declared beyond rclpy's implicit ones."""
    return set(node._parameters) - IMPLICIT_PARAMETERS
