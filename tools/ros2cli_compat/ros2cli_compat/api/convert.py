r"""
Messages to YAML and CSV text, formatted as rosidl_runtime_py's ``message_to_yaml`` does.

Field order is the ``.msg`` order; ``bytes`` values (``byte``/``char`` fields) become strings of
their code points (so ``level: "\0"``); strings, byte strings and sequences longer than
``truncate_length`` are cut, sequences ending with a ``'...'`` item; numpy scalars become Python
numbers. Mappings are emitted in block style even with ``flow_style`` (only sequences follow it),
exactly as ros2cli prints them.
"""

import array
import sys
from typing import Any, Dict, Optional

import numpy
from rosidl_parser import definition
import yaml

SEQUENCE_TYPES = (list, tuple, array.array, numpy.ndarray)


class _MessageDumper(yaml.Dumper):
    """The YAML dumper ros2cli uses, with message fields kept in ``.msg`` order."""


def _represent_fields(dumper: yaml.Dumper, fields: Dict[str, Any]) -> yaml.nodes.MappingNode:
    # No flow style on the node: the emitter then uses block style for every non-empty mapping.
    return yaml.nodes.MappingNode('tag:yaml.org,2002:map', [
        (dumper.represent_data(key), dumper.represent_data(value))
        for key, value in fields.items()])


_MessageDumper.add_representer(dict, _represent_fields)


def _type_name(value_type: Any) -> str:
    if isinstance(value_type, definition.BasicType):
        return value_type.typename
    if isinstance(value_type, definition.AbstractString):
        return 'string'
    if isinstance(value_type, definition.AbstractWString):
        return 'wstring'
    if isinstance(value_type, definition.NamespacedType):
        return '/'.join(value_type.namespaced_name())
    if isinstance(value_type, definition.NamedType):
        return value_type.name
    return 'unknown'


def _sequence_summary(value: Any, field_type: Any) -> str:
    element = _type_name(field_type.value_type)
    if isinstance(field_type, definition.Array):
        return f'<array type: {element}[{field_type.size}]>'
    if isinstance(field_type, definition.BoundedSequence):
        return f'<sequence type: {element}[{field_type.maximum_size}], length: {len(value)}>'
    if isinstance(field_type, definition.UnboundedSequence):
        return f'<sequence type: {element}, length: {len(value)}>'
    return 'unknown'


def _is_message(value: Any) -> bool:
    return hasattr(value, 'get_fields_and_field_types')


def _plain_value(value: Any, field_type: Any, truncate_length: Optional[int],
                 no_arr: bool, no_str: bool) -> Any:
    """Turn one field value into the plain Python value that YAML prints."""
    cut = truncate_length is not None
    if isinstance(value, bytes):
        text = ''.join(chr(code) for code in value[:truncate_length])
        return text + '...' if cut and len(value) > truncate_length else text
    if isinstance(value, str):
        if no_str:
            return f'<string length: <{len(value)}>>'
        return value[:truncate_length] + '...' if cut and len(value) > truncate_length else value
    if isinstance(value, SEQUENCE_TYPES):
        if no_arr and field_type is not None:
            return _sequence_summary(value, field_type)
        items = [_plain_value(item, None, truncate_length, no_arr, no_str)
                 for item in value[:truncate_length]]
        return items + ['...'] if cut and len(value) > truncate_length else items
    if isinstance(value, numpy.generic):
        return value.item()
    if _is_message(value):
        return message_to_dict(
            value, truncate_length=truncate_length, no_arr=no_arr, no_str=no_str)
    return value


def message_to_dict(msg: Any, *, truncate_length: Optional[int] = None, no_arr: bool = False,
                    no_str: bool = False) -> Dict[str, Any]:
    """
    Convert a message to a dict of plain values in field order.

    :param msg: the message (an instance of a generated rclpy message class).
    :param truncate_length: cut strings, byte strings and sequences to this length.
    :param no_arr: replace sequences and arrays by a summary of their type and length.
    :param no_str: replace strings by their length.
    """
    return {
        name: _plain_value(getattr(msg, name), field_type, truncate_length, no_arr, no_str)
        for name, field_type in zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES)}


def message_to_yaml(msg: Any, *, truncate_length: Optional[int] = None, no_arr: bool = False,
                    no_str: bool = False, flow_style: bool = False) -> str:
    """
    Return the YAML text of a message as ``ros2 topic echo`` prints it (without the ``---``).

    The options are those of :func:`message_to_dict`; ``flow_style`` prints sequences inline.
    """
    return yaml.dump(
        message_to_dict(msg, truncate_length=truncate_length, no_arr=no_arr, no_str=no_str),
        Dumper=_MessageDumper, allow_unicode=True, width=sys.maxsize,
        default_flow_style=flow_style)


def _csv_text(value: Any, field_type: Any, truncate_length: Optional[int], no_arr: bool,
              no_str: bool) -> str:
    if isinstance(value, SEQUENCE_TYPES):
        if no_arr and field_type is not None:
            return _sequence_summary(value, field_type)
        items = [_csv_text(item, None, truncate_length, no_arr, no_str)
                 for item in value[:truncate_length]]
        if truncate_length is not None and len(value) > truncate_length:
            items.append('...')
        return ','.join(items)
    if _is_message(value):
        return message_to_csv(
            value, truncate_length=truncate_length, no_arr=no_arr, no_str=no_str)
    if isinstance(value, str) and no_str:
        return f'<string length: <{len(value)}>>'
    if isinstance(value, (str, bytes)) and truncate_length is not None \
            and len(value) > truncate_length:
        value = value[:truncate_length] + (b'...' if isinstance(value, bytes) else '...')
    return str(value)


def message_to_csv(msg: Any, *, truncate_length: Optional[int] = None, no_arr: bool = False,
                   no_str: bool = False) -> str:
    """Return all fields of a message, recursively, separated by commas (``echo --csv``)."""
    return ','.join(
        _csv_text(getattr(msg, name), field_type, truncate_length, no_arr, no_str)
        for name, field_type in zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES))
