"""
Interface definitions (``.msg``, ``.srv``, ``.action``) in the ament index (ros2interface API).

Packages register their interfaces as the ``rosidl_interfaces`` resource. The prefixes searched
are those of ``AMENT_PREFIX_PATH`` and then this Python environment's own prefix: the PyPI
wheels of the ROS 2 message packages install their index and definitions there, outside any
sourced workspace.
"""

import argparse
import os
import sys
from typing import Dict, Iterator, List, Optional

INTERFACE_KINDS = ('msg', 'srv', 'action')
_RESOURCE = os.path.join('share', 'ament_index', 'resource_index', 'rosidl_interfaces')
# A service's and an action's parts are separated by these lines.
PART_SEPARATOR = '---'


def add_kind_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``-m``, ``-s`` and ``-a``: show only messages, services or actions."""
    for short, long, noun in (('-m', '--only-msgs', 'message'), ('-s', '--only-srvs', 'service'),
                              ('-a', '--only-actions', 'action')):
        parser.add_argument(
            short, long, action='store_true', help=f'Print out only the {noun} types')


def selected_kinds(args: argparse.Namespace) -> List[str]:
    """Return the kinds ``-m/-s/-a`` asked for, in ``msg, srv, action`` order; all by default."""
    chosen = [kind for kind, only in zip(
        INTERFACE_KINDS, (args.only_msgs, args.only_srvs, args.only_actions)) if only]
    return chosen or list(INTERFACE_KINDS)


def _prefixes() -> List[str]:
    prefixes = [path for path in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
                if path]
    if sys.prefix not in prefixes:
        prefixes.append(sys.prefix)
    return prefixes


def _package_prefixes() -> Dict[str, str]:
    found: Dict[str, str] = {}
    for prefix in _prefixes():
        directory = os.path.join(prefix, _RESOURCE)
        if os.path.isdir(directory):
            for package_name in os.listdir(directory):
                found.setdefault(package_name, prefix)
    return found


def get_interfaces(package_name: Optional[str] = None) -> Dict[str, List[str]]:
    """
    Return each package's interfaces (``msg/String``, ``srv/Trigger``, ...), sorted.

    :param package_name: only this package.
    :raises LookupError: ``Unknown package 'x'`` when the index has no interfaces of it.
    """
    prefixes = _package_prefixes()
    if package_name is not None:
        if package_name not in prefixes:
            raise LookupError(f"Unknown package '{package_name}'")
        prefixes = {package_name: prefixes[package_name]}
    interfaces = {}
    for name, prefix in prefixes.items():
        with open(os.path.join(prefix, _RESOURCE, name)) as resource:
            entries = {os.path.splitext(line.strip())[0] for line in resource if line.strip()}
        interfaces[name] = sorted(entry for entry in entries
                                  if entry.split('/')[0] in INTERFACE_KINDS)
    return interfaces


def get_interface_path(identifier: str) -> str:
    """
    Return the definition file of ``pkg/kind/Name`` (``std_msgs/msg/String``).

    :raises ValueError: when the name does not have three parts.
    :raises LookupError: when the package or the interface is unknown.
    """
    parts = identifier.split('/')
    if len(parts) != 3 or not all(parts):
        raise ValueError(f"Invalid name '{identifier}'. Expected three parts separated by '/'")
    package_name, kind, name = parts
    prefix = _package_prefixes().get(package_name)
    if prefix is None:
        raise LookupError(f"Unknown package '{package_name}'")
    path = os.path.join(prefix, 'share', package_name, kind, f'{name}.{kind}')
    if not os.path.isfile(path):
        raise LookupError(f"Could not find the interface '{path}'")
    return path


def _field_of(package_name: str, line: str):
    from rosidl_adapter.parser import parse_message_string

    if line == PART_SEPARATOR:
        return None, False
    # As ros2interface: only a line that starts with '#' is a comment line.
    spec = parse_message_string(package_name, 'Line', line)
    return (spec.fields[0] if spec.fields else None), bool(spec.annotations.get('comment'))


def _without_comment(line: str, field) -> str:
    comment = (field.annotations.get('comment') or [None])[0] if field is not None else None
    if not comment:
        return line
    return line[:line.find(comment) - 1].strip()


def definition_lines(identifier: str, comments: bool = True, nested_comments: bool = False,
                     indent: int = 0) -> Iterator[str]:
    """
    Yield the lines ``ros2 interface show`` prints for an interface.

    That is the definition, each nested message definition below its field, indented by one
    tab per level. Without ``comments`` the comment lines, blank lines and trailing comments
    are left out (nested definitions follow ``nested_comments``).
    """
    package_name = identifier.split('/')[0]
    with open(get_interface_path(identifier)) as definition:
        lines = [line.rstrip() for line in definition]
    for line in lines:
        field, is_comment = _field_of(package_name, line)
        text = line
        if not comments:
            if not line or is_comment:
                continue
            text = _without_comment(line, field)
        yield '\t' * indent + text if text else ''
        if field is not None and not field.type.is_primitive_type():
            nested = f'{field.type.pkg_name}/msg/{field.type.type}'
            yield from definition_lines(nested, nested_comments, nested_comments, indent + 1)
