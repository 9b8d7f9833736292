"""Interface type names (``pkg/msg/Name``, ``pkg/Name``) to the generated Python classes."""

import importlib
from typing import Any


def _import_interface(type_name: str, kind: str) -> Any:
    parts = type_name.split('/')
    if len(parts) == 3 and parts[1] == kind:
        package_name, _, interface_name = parts
    elif len(parts) == 2:
        package_name, interface_name = parts
    else:
        raise ValueError(type_name)
    if not package_name or not interface_name:
        raise ValueError(type_name)
    module = importlib.import_module(f'{package_name}.{kind}')
    return getattr(module, interface_name)


def get_message(type_name: str) -> Any:
    """
    Return the message class of a type name such as ``std_msgs/msg/String`` or ``std_msgs/String``.

    :raises RuntimeError: ``The passed message type is invalid`` (ros2cli's words) when the name
        is malformed, its package is not installed or it names no message.
    """
    try:
        message_class = _import_interface(type_name, 'msg')
    except (AttributeError, ImportError, ValueError):
        raise RuntimeError('The passed message type is invalid') from None
    if not hasattr(message_class, 'get_fields_and_field_types'):
        raise RuntimeError('The passed message type is invalid')
    return message_class


def get_service(type_name: str) -> Any:
    """
    Return the service class of a type name such as ``std_srvs/srv/Trigger``.

    :raises RuntimeError: ``The passed service type is invalid`` when it names no service.
    """
    try:
        service_class = _import_interface(type_name, 'srv')
    except (AttributeError, ImportError, ValueError):
        raise RuntimeError('The passed service type is invalid') from None
    if not (hasattr(service_class, 'Request') and hasattr(service_class, 'Response')):
        raise RuntimeError('The passed service type is invalid')
    return service_class
