"""
ROS 2 MCAP recording of already-serialized (CDR) messages, as ``ros2 bag record`` writes it.

No rclpy: the monitor node hands over the bytes it received with ``raw=True``, so images are
never deserialized. The file uses the MCAP ``ros2`` profile, ``cdr`` message encoding and
``ros2msg`` schemas named ``pkg/msg/Type`` whose text is the complete message definition built
exactly as rosbag2's ``LocalMessageDefinitionSource`` does: the type's ``.msg`` file from
``share/<pkg>/msg/``, then every dependency not yet included (in sorted order, depth first),
each after a line of 80 ``=`` and a ``MSG: pkg/Type`` line. ``ros2 bag``, Foxglove and
``mcap_ros2.reader`` can therefore decode it without the message packages.
"""

import importlib.util
import os
from pathlib import Path
import re
import sys
from typing import BinaryIO, Dict, Iterable, List, Optional, Set

from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
from mcap.writer import CompressionType, Writer

# The same field-type pattern and primitive list as rosbag2.
_MSG_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVE_TYPES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string'))
_TYPE_NAME = re.compile(r'^([a-zA-Z][a-zA-Z0-9_]*)/(?:msg/)?([a-zA-Z][a-zA-Z0-9_]*)$')
DELIMITER = '=' * 80 + '\n'


class RecordingError(RuntimeError):
    """A recording cannot be set up or written (unknown type, unwritable file)."""


def _share_prefixes(package: str) -> List[Path]:
    """Install prefixes that may hold ``share/<package>``, in ament's order."""
    prefixes = [Path(entry) for entry in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
                if entry]
    spec = importlib.util.find_spec(package)
    if spec is not None and spec.origin:
        # pip wheels and /opt/ros both put <prefix>/lib/pythonX.Y/site-packages/<package>.
        prefixes.extend(Path(spec.origin).resolve().parents)
    prefixes.append(Path(sys.prefix))
    return prefixes


def find_msg_file(type_name: str) -> Path:
    """Return the ``.msg`` file of ``pkg/msg/Type`` (or ``pkg/Type``) shipped with the package."""
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise RecordingError(f'not a message type name: {type_name!r} (want pkg/msg/Type)')
    package, name = match.groups()
    try:
        prefixes = _share_prefixes(package)
    except (ImportError, ValueError):
        prefixes = [Path(sys.prefix)]
    for prefix in prefixes:
        candidate = prefix / 'share' / package / 'msg' / f'{name}.msg'
        if candidate.is_file():
            return candidate
    raise RecordingError(f'no definition share/{package}/msg/{name}.msg found for {type_name}')


def _dependencies(text: str, package: str) -> List[str]:
    found: Set[str] = set()
    for match in _MSG_FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVE_TYPES:
            continue
        found.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(found)


def message_definition(type_name: str) -> str:
    """Build the complete ``ros2msg`` definition text of ``type_name`` as rosbag2 does."""
    seen: Set[str] = set()

    def append_recursive(name: str, depth: int) -> str:
        if depth <= 0:
            raise RecordingError(f'message definition of {type_name} nests too deep')
        path = find_msg_file(name)
        text = path.read_text()
        result = text
        for dependency in _dependencies(text, path.parent.parent.name):
            if dependency not in seen:
                seen.add(dependency)
                result += '\n' + DELIMITER + f'MSG: {dependency}\n'
                result += append_recursive(dependency, depth - 1)
        return result

    return append_recursive(type_name, 50)


class McapRecorder:
    """Write serialized ROS 2 messages to an MCAP file; one channel per topic."""

    def __init__(self, path: str, topics: Dict[str, str]):
        """
        Open ``path`` and register ``topics`` (topic -> ``pkg/msg/Type``).

        Raises :class:`RecordingError` when a type has no definition or the file cannot be
        created.
        """
        definitions = {type_name: message_definition(type_name)
                       for type_name in sorted(set(topics.values()))}
        try:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            self._stream: BinaryIO = open(path, 'wb')
        except OSError as error:
            raise RecordingError(f'cannot create recording {path}: {error.strerror}') from None
        self.path = path
        self._writer = Writer(self._stream, compression=CompressionType.ZSTD)
        self._writer.start(profile=Profile.ROS2, library='line_error_monitor')
        schema_ids = {type_name: self._writer.register_schema(
            name=type_name, encoding=SchemaEncoding.ROS2, data=text.encode())
            for type_name, text in definitions.items()}
        self._channels = {topic: self._writer.register_channel(
            topic=topic, message_encoding=MessageEncoding.CDR, schema_id=schema_ids[type_name])
            for topic, type_name in topics.items()}
        self._sequence = 0
        self.message_count = 0
        self._closed = False

    @property
    def topics(self) -> Iterable[str]:
        """Topics this recording has channels for."""
        return self._channels.keys()

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: Optional[int] = None) -> None:
        """Append one serialized message of a registered topic."""
        if self._closed:
            raise RecordingError(f'recording {self.path} is already closed')
        self._sequence += 1
        self._writer.add_message(
            channel_id=self._channels[topic], log_time=log_time_ns,
            publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
            data=bytes(data), sequence=self._sequence)
        self.message_count += 1

    def close(self) -> None:
        """Write the summary and close the file (idempotent)."""
        if not self._closed:
            self._closed = True
            self._writer.finish()
            self._stream.close()

    def abandon(self) -> None:
        """Close the file as it is, without a summary: after a write failed (a full disk)."""
        if not self._closed:
            self._closed = True
            try:
                self._stream.close()
            except OSError:
                pass  # what the buffer still held cannot be written either
