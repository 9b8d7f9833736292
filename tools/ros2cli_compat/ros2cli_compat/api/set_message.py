"""Fill a message from a dict (parsed YAML), as ``ros2 topic pub`` and ``service call`` do."""

import array
import importlib
from typing import Any

import numpy
from rosidl_parser import definition
import yaml


class FieldError(ValueError):
    """A value that does not fit its field; the message names the field's dotted path."""


def _namespaced_class(value_type: definition.NamespacedType) -> Any:
    module = importlib.import_module('.'.join(value_type.namespaces))
    return getattr(module, value_type.name)


def _new_message(message_class: Any, values: Any, path: str) -> Any:
    message = message_class()
    set_message_fields(message, values, _path=path)
    return message


def _field_value(current: Any, field_type: Any, value: Any, path: str) -> Any:
    if isinstance(field_type, definition.AbstractNestedType) \
            and isinstance(field_type.value_type, definition.NamespacedType):
        if not isinstance(value, list):
            raise FieldError(f"'{path}' expects a list, got {value!r}")
        element_class = _namespaced_class(field_type.value_type)
        return [_new_message(element_class, item, f'{path}[{index}]')
                for index, item in enumerate(value)]
    if isinstance(field_type, definition.NamespacedType):
        return _new_message(type(current), value, path)
    if isinstance(current, array.array):
        return array.array(current.typecode, value)
    if isinstance(current, numpy.ndarray):
        return numpy.array(value, dtype=current.dtype)
    if isinstance(current, bytes) and isinstance(value, int):
        return bytes([value])
    if isinstance(current, bytes) and isinstance(value, str):
        return value.encode('latin-1')
    return type(current)(value)


def set_message_fields(msg: Any, values: Any, *, _path: str = '') -> None:
    """
    Set the fields of ``msg`` named in ``values`` (a dict; nested dicts fill nested messages).

    :raises FieldError: for an unknown field, a value of the wrong shape or one out of range;
        the message names the field (e.g. ``linear.x``).
    """
    if values is None:
        return
    if not isinstance(values, dict):
        where = f"'{_path}'" if _path else 'the message'
        raise FieldError(f'{where} expects a dictionary of fields, got {values!r}')
    field_types = dict(zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES))
    for name, value in values.items():
        path = f'{_path}.{name}' if _path else str(name)
        if name not in field_types:
            raise FieldError(f"{type(msg).__name__} has no field '{path}'")
        try:
            setattr(msg, name, _field_value(getattr(msg, name), field_types[name], value, path))
        except FieldError:
            raise
        except (AssertionError, OverflowError, TypeError, ValueError) as error:
            reason = str(error) or 'value out of range'
            raise FieldError(f"'{path}': {reason} (got {value!r})") from None


def fill_message_from_yaml(msg: Any, values_yaml: str) -> None:
    """
    Set the fields of ``msg`` from YAML text such as ``'{linear: {x: 0.2}}'``.

    :raises RuntimeError: with a clear reason when the text is not a YAML dictionary or a value
        does not fit its field (ros2cli's ``Failed to populate field: ...``).
    """
    try:
        values = yaml.safe_load(values_yaml)
    except yaml.YAMLError as error:
        raise RuntimeError(f'The passed value is not valid YAML: {error}') from None
    if values is not None and not isinstance(values, dict):
        raise RuntimeError('The passed value needs to be a dictionary in YAML format')
    try:
        set_message_fields(msg, values)
    except FieldError as error:
        raise RuntimeError(f'Failed to populate field: {error}') from None
