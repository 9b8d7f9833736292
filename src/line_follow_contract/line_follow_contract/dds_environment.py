"""
The DDS side of a process's environment, set before ``rclpy.init``.

Core module: the standard library only, so the pytest plugin can use it before rclpy loads.
"""

import os
from pathlib import Path
from typing import MutableMapping

# Fast DDS profile: LOCALHOST discovery with every UDP socket on 127.0.0.1.
LOOPBACK_PROFILE = Path(__file__).with_name('fastdds_loopback.xml')
# Where a user gives Fast DDS a configuration of their own; confine_to_loopback leaves it alone.
FASTDDS_USER_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE',
                          'FASTDDS_BUILTIN_TRANSPORTS', 'ROS_STATIC_PEERS')


def confine_to_loopback(environ: MutableMapping[str, str] = os.environ) -> bool:
    """
    Make localhost-only discovery bind every UDP socket to 127.0.0.1; return whether it did.

    With ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` rmw_fastrtps_cpp discovers only this
    host's participants but adds a UDP transport bound to 0.0.0.0 and to every interface's
    address, which any host of the network can send to. Where the range is LOCALHOST, the RMW
    is Fast DDS and the user has no Fast DDS configuration of their own (a profile file,
    builtin transports, static peers), this sets the range to SYSTEM_DEFAULT (the rmw adds
    nothing) and points Fast DDS at :data:`LOOPBACK_PROFILE`, which does what LOCALHOST does
    with the UDP transport whitelisted to 127.0.0.1. Processes started later inherit it;
    participants configured either way discover each other. Call it before ``rclpy.init``.
    """
    own = str(LOOPBACK_PROFILE)
    user_settings = [environ.get(name, '') for name in FASTDDS_USER_VARIABLES]
    if (environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') != 'LOCALHOST'
            or environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp'
            or environ.get('ROS_LOCALHOST_ONLY') == '1'
            or any(value not in ('', own) for value in user_settings)
            or Path('DEFAULT_FASTRTPS_PROFILES.xml').exists()):
        return False
    environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = own
    environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SYSTEM_DEFAULT'
    return True
