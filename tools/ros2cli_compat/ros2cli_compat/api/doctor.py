"""
The sections of ``ros2 doctor --report`` (ros2doctor's reports), without psutil or rosdistro.

Network interfaces are read from the kernel (``SIOCGIF*`` ioctls, ``/proc/net/if_inet6``,
``/sys/class/net``): Linux only, as this workspace is.
"""

from dataclasses import dataclass, field
import fcntl
import ipaddress
import os
from pathlib import Path
import platform
import socket
import struct
from typing import Any, Dict, List, Tuple

# ioctl requests of <linux/sockios.h>.
_SIOCGIFFLAGS, _SIOCGIFADDR, _SIOCGIFBRDADDR, _SIOCGIFNETMASK, _SIOCGIFMTU = (
    0x8913, 0x8915, 0x8919, 0x891B, 0x8921)
# The interface flags by bit, named as psutil names them (ros2doctor prints them upper case).
_FLAG_NAMES = ('up', 'broadcast', 'debug', 'loopback', 'pointopoint', 'notrailers', 'running',
               'noarp', 'promisc', 'allmulti', 'master', 'slave', 'multicast', 'portsel',
               'automedia', 'dynamic')
_LINK_LOCAL_SCOPE = 0x20
_UNSET_MAC = '00:00:00:00:00:00'
# Topics every node has: ros2doctor leaves them out of its topic list.
_COMMON_TOPICS = ('/parameter_events', '/rosout')


@dataclass
class Report:
    """One section of the report: a title and its ``(name, value)`` items, in order."""

    name: str
    items: List[Tuple[str, Any]] = field(default_factory=list)

    def add(self, item_name: str, value: Any) -> None:
        """Append an item."""
        self.items.append((item_name, value))

    def __str__(self) -> str:
        # ros2doctor's layout: a blank line, the title after three spaces, then the items with
        # their names padded to the longest name plus 4 (at least 8).
        width = max([8] + [len(name) + 4 for name, _ in self.items if len(name) >= 8])
        lines = ['', f'   {self.name}']
        lines += [f'{name:{width}}: {value}' for name, value in self.items]
        return '\n'.join(lines)


def _interface_ioctl(sock: socket.socket, request: int, name: str) -> bytes:
    return fcntl.ioctl(sock.fileno(), request, struct.pack('256s', name.encode()[:15]))


def _ipv4(sock: socket.socket, request: int, name: str) -> Any:
    try:
        return socket.inet_ntoa(_interface_ioctl(sock, request, name)[20:24])
    except OSError:
        return None


def _ipv6_addresses() -> Dict[str, List[str]]:
    addresses: Dict[str, List[str]] = {}
    try:
        lines = Path('/proc/net/if_inet6').read_text().splitlines()
    except OSError:
        return addresses
    for line in lines:
        digits, _, _, scope, _, name = line.split()
        address = str(ipaddress.IPv6Address(int(digits, 16)))
        if int(scope, 16) == _LINK_LOCAL_SCOPE:
            address += f'%{name}'
        addresses.setdefault(name, []).append(address)
    return addresses


def _mac_address(name: str) -> Any:
    try:
        address = Path(f'/sys/class/net/{name}/address').read_text().strip()
    except OSError:
        return None
    return address if address and address != _UNSET_MAC else None


def network_report() -> Report:
    """Return NETWORK CONFIGURATION: each interface's addresses, flags and MTU."""
    report = Report('NETWORK CONFIGURATION')
    ipv6 = _ipv6_addresses()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        for _, name in socket.if_nameindex():
            flag_bits = struct.unpack(
                'H', _interface_ioctl(sock, _SIOCGIFFLAGS, name)[16:18])[0]
            mtu = struct.unpack('i', _interface_ioctl(sock, _SIOCGIFMTU, name)[16:20])[0]
            inet = _ipv4(sock, _SIOCGIFADDR, name)
            flags = [flag for bit, flag in enumerate(_FLAG_NAMES) if flag_bits >> bit & 1]
            # As getifaddrs (psutil): a broadcast address only where the flag says there is one.
            broadcast = inet and 'broadcast' in flags and _ipv4(sock, _SIOCGIFBRDADDR, name)
            items = (('inet', inet), ('inet4', [inet] if inet else []),
                     ('ether', _mac_address(name)), ('inet6', ipv6.get(name, [])),
                     ('netmask', inet and _ipv4(sock, _SIOCGIFNETMASK, name)), ('device', name),
                     ('flags', ','.join(flags).upper()), ('mtu', mtu), ('broadcast', broadcast))
            for item_name, value in items:
                if value:
                    report.add(item_name, value)
    return report


def platform_report() -> Report:
    """Return PLATFORM INFORMATION: the operating system and processor."""
    report = Report('PLATFORM INFORMATION')
    report.add('system', platform.system())
    report.add('platform info', platform.platform())
    report.add('release', platform.release())
    report.add('processor', platform.processor())
    return report


def rmw_report() -> Report:
    """Return RMW MIDDLEWARE: the RMW implementation rclpy uses."""
    from rclpy.utilities import get_rmw_implementation_identifier

    report = Report('RMW MIDDLEWARE')
    report.add('middleware name', get_rmw_implementation_identifier())
    return report


def environment_report() -> Report:
    """Return ROS ENVIRONMENT: the variables that set the domain, discovery and middleware."""
    report = Report('ROS ENVIRONMENT')
    for title, word in (('ros', 'ROS'), ('rcutils', 'RCUTILS'), ('rmw', 'RMW')):
        report.add(f'{title} environment variables',
                   ', '.join(f'{key}={value}' for key, value in os.environ.items() if word in key))
    return report


def topic_report(node: Any, topic_names: List[str]) -> Report:
    """Return TOPIC LIST: publisher and subscriber counts of each topic (none: ``none``)."""
    report = Report('TOPIC LIST')
    topics = [name for name in topic_names if name not in _COMMON_TOPICS]
    if not topics:
        report.add('topic', 'none')
    for name in topics:
        report.add('topic', name)
        report.add('publisher count', node.count_publishers(name))
        report.add('subscriber count', node.count_subscribers(name))
    return report
