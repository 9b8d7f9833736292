"""confine_to_loopback: localhost-only discovery binds UDP on 127.0.0.1 only, and still talks."""

import os
from pathlib import Path
import signal
import subprocess
import sys

from line_follow_contract.dds_environment import confine_to_loopback, LOOPBACK_PROFILE
from line_follow_contract.testing import wait_for
import pytest

LOCALHOST = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
# A node started as every node of the workspace is (run_node prepares the process).
PROBE_NODE = """
from line_follow_contract.runtime import run_node
from rclpy.node import Node
run_node('loopback_probe', lambda: Node('loopback_probe'), args=[])
"""


def udp_addresses(pid):
    """Return 'address:port' of every UDP socket process ``pid`` holds, read from /proc."""
    inodes = set()
    for fd in Path(f'/proc/{pid}/fd').iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue  # closed meanwhile
        if target.startswith('socket:['):
            inodes.add(target[len('socket:['):-1])
    addresses = []
    for table in ('udp', 'udp6'):
        for line in Path(f'/proc/{pid}/net/{table}').read_text().splitlines()[1:]:
            fields = line.split()
            if fields[9] not in inodes:
                continue
            address, port = fields[1].split(':')
            if table == 'udp':  # little-endian hex IPv4
                address = '.'.join(str(int(address[i:i + 2], 16)) for i in (6, 4, 2, 0))
            addresses.append(f'{address}:{int(port, 16)}')
    return addresses


@pytest.mark.parametrize('environ, confined', [
    (LOCALHOST, True),
    ({**LOCALHOST, 'FASTRTPS_DEFAULT_PROFILES_FILE': str(LOOPBACK_PROFILE)}, True),
    ({**LOCALHOST, 'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp', 'ROS_STATIC_PEERS': ''}, True),
    ({}, False),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}, False),
    ({**LOCALHOST, 'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}, False),
    ({**LOCALHOST, 'FASTRTPS_DEFAULT_PROFILES_FILE': '/home/user/my_profile.xml'}, False),
    ({**LOCALHOST, 'FASTDDS_BUILTIN_TRANSPORTS': 'LARGE_DATA'}, False),
    ({**LOCALHOST, 'ROS_STATIC_PEERS': 'robot1.local'}, False),
    ({**LOCALHOST, 'ROS_LOCALHOST_ONLY': '1'}, False),
])
def test_confine_to_loopback_leaves_other_settings_alone(environ, confined):
    environ = dict(environ)
    before = dict(environ)
    assert confine_to_loopback(environ) is confined
    if confined:
        assert environ == {**before, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT',
                           'FASTRTPS_DEFAULT_PROFILES_FILE': str(LOOPBACK_PROFILE)}
    else:
        assert environ == before


def test_a_profile_in_the_working_directory_is_the_users(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'DEFAULT_FASTRTPS_PROFILES.xml').write_text('<profiles/>')
    assert not confine_to_loopback(dict(LOCALHOST))


def test_localhost_nodes_bind_loopback_only_and_are_discovered(ros_node):
    # LOCALHOST as a user's shell has it: the node's own start-up confines it.
    # Before: 0.0.0.0 on the discovery and user ports and the host's address on another.
    process = subprocess.Popen([sys.executable, '-c', PROBE_NODE], stdin=subprocess.DEVNULL,
                               env={**os.environ, **LOCALHOST,
                                    'FASTRTPS_DEFAULT_PROFILES_FILE': ''})
    try:
        wait_for(lambda: 'loopback_probe' in ros_node.get_node_names(), 15.0,
                 what='discovery of the probe node')
        addresses = udp_addresses(process.pid)
    finally:
        process.send_signal(signal.SIGINT)
        code = process.wait(timeout=10.0)
    assert code == 0
    assert addresses and all(address.startswith('127.0.0.1:') for address in addresses), \
        addresses
