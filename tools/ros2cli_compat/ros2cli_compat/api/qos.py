"""QoS options of the streaming verbs and the QoS a subscriber adapts to (ros2cli's rules)."""

import argparse
from typing import Any

_QOS_OVERRIDES = ('qos_reliability', 'qos_durability', 'qos_depth', 'qos_history',
                  'qos_liveliness', 'qos_liveliness_lease_duration_seconds')


def add_qos_arguments(parser: argparse.ArgumentParser, entity: str, default_profile: str) -> None:
    """Add ``--qos-profile`` and the ``--qos-*`` overrides for a verb that does ``entity``."""
    from rclpy.qos import (QoSDurabilityPolicy, QoSHistoryPolicy, QoSLivelinessPolicy,
                           QoSPresetProfiles, QoSReliabilityPolicy)

    default = QoSPresetProfiles.get_from_short_key(default_profile)
    parser.add_argument(
        '--qos-profile', choices=QoSPresetProfiles.short_keys(), default=default_profile,
        help=f'Quality of service preset profile to {entity} with (default: {default_profile})')
    parser.add_argument(
        '--qos-depth', metavar='N', type=int,
        help=f'Queue size setting to {entity} with (overrides depth value of --qos-profile '
             f'option, default: {default.depth})')
    parser.add_argument(
        '--qos-history', choices=QoSHistoryPolicy.short_keys(),
        help=f'History of samples setting to {entity} with (overrides history value of '
             f'--qos-profile option, default: {default.history.short_key})')
    parser.add_argument(
        '--qos-reliability', choices=QoSReliabilityPolicy.short_keys(),
        help=f'Quality of service reliability setting to {entity} with (overrides '
             "reliability value of --qos-profile option, default: the publishers' when they "
             f'all agree, else {default.reliability.short_key})')
    parser.add_argument(
        '--qos-durability', choices=QoSDurabilityPolicy.short_keys(),
        help=f'Quality of service durability setting to {entity} with (overrides durability '
             "value of --qos-profile option, default: the publishers' when they all agree, "
             f'else {default.durability.short_key})')
    parser.add_argument(
        '--qos-liveliness', choices=QoSLivelinessPolicy.short_keys(),
        help=f'Quality of service liveliness setting to {entity} with (overrides liveliness '
             f'value of --qos-profile option, default: {default.liveliness.short_key})')
    parser.add_argument(
        '--qos-liveliness-lease-duration-seconds', type=float,
        help=f'Quality of service liveliness lease duration setting to {entity} with '
             '(overrides liveliness lease duration value of --qos-profile option)')


def qos_profile_from_args(args: argparse.Namespace) -> Any:
    """Return the QoS profile of ``--qos-profile`` with the ``--qos-*`` overrides applied."""
    from rclpy.duration import Duration
    from rclpy.qos import (QoSDurabilityPolicy, QoSHistoryPolicy, QoSLivelinessPolicy,
                           QoSPresetProfiles, QoSReliabilityPolicy)

    profile = QoSPresetProfiles.get_from_short_key(args.qos_profile)
    if args.qos_history:
        profile.history = QoSHistoryPolicy.get_from_short_key(args.qos_history)
    if args.qos_durability:
        profile.durability = QoSDurabilityPolicy.get_from_short_key(args.qos_durability)
    if args.qos_reliability:
        profile.reliability = QoSReliabilityPolicy.get_from_short_key(args.qos_reliability)
    if args.qos_liveliness:
        profile.liveliness = QoSLivelinessPolicy.get_from_short_key(args.qos_liveliness)
    lease_s = args.qos_liveliness_lease_duration_seconds
    if lease_s is not None and lease_s >= 0:
        profile.liveliness_lease_duration = Duration(nanoseconds=int(lease_s * 1e9))
    if args.qos_depth is not None and args.qos_depth >= 0:
        profile.depth = args.qos_depth
    elif profile.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL and profile.depth == 0:
        profile.depth = 1
    return profile


def _policy_name(policy: Any) -> str:
    return f'{type(policy).__name__}.{policy.name}'


def _agreed_policy(offered: list, wanted: Any, fallback: Any) -> Any:
    """Return ``wanted`` when every publisher offers it, else ``fallback`` (saying so)."""
    matching = sum(policy == wanted for policy in offered)
    if matching == len(offered):
        return wanted
    if matching:
        print(f'Some, but not all, publishers are offering {_policy_name(wanted)}. Falling back '
              f'to {_policy_name(fallback)} as it will connect to all publishers')
    return fallback


def choose_qos(node: Any, topic_name: str, args: argparse.Namespace) -> Any:
    """
    Return the QoS to subscribe to a topic with.

    That is the user's profile when any ``--qos-*`` override is given, else ``--qos-profile``
    adapted to the publishers: reliable, or transient local, only when all of them offer it.
    """
    from rclpy.qos import QoSDurabilityPolicy, QoSReliabilityPolicy

    profile = qos_profile_from_args(args)
    if any(getattr(args, option) is not None for option in _QOS_OVERRIDES):
        return profile
    publishers = node.get_publishers_info_by_topic(topic_name)
    if not publishers:
        return profile
    profile.reliability = _agreed_policy(
        [info.qos_profile.reliability for info in publishers],
        QoSReliabilityPolicy.RELIABLE, QoSReliabilityPolicy.BEST_EFFORT)
    profile.durability = _agreed_policy(
        [info.qos_profile.durability for info in publishers],
        QoSDurabilityPolicy.TRANSIENT_LOCAL, QoSDurabilityPolicy.VOLATILE)
    return profile
