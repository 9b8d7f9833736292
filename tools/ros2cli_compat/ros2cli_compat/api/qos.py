"""QoS options of the streaming verbs and the QoS a subscriber adapts to (ros2cli's rules)."""

import argparse
from typing import Any

_QOS_OVERRIDES = ('qos_reliability', 'qos_durability', 'qos_depth', 'qos_history',
                  'qos_liveliness', 'qos_liveliness_lease_duration_seconds')


def _policies() -> tuple:
    """Return the ``--qos-*`` policy overrides: (field, rclpy policy enum, help's subject)."""
    from rclpy.qos import (QoSDurabilityPolicy, QoSHistoryPolicy, QoSLivelinessPolicy,
                           QoSReliabilityPolicy)

    return (('history', QoSHistoryPolicy, 'History of samples'),
            ('reliability', QoSReliabilityPolicy, 'Quality of service reliability'),
            ('durability', QoSDurabilityPolicy, 'Quality of service durability'),
            ('liveliness', QoSLivelinessPolicy, 'Quality of service liveliness'))


def add_qos_arguments(parser: argparse.ArgumentParser, entity: str, default_profile: str) -> None:
    """Add ``--qos-profile`` and the ``--qos-*`` overrides for a verb that does ``entity``."""
    from rclpy.qos import QoSPresetProfiles

    default = QoSPresetProfiles.get_from_short_key(default_profile)

    def add_override(field: str, subject: str, default_text: str, **kwargs: Any) -> None:
        parser.add_argument(
            f'--qos-{field}',
            help=f'{subject} setting to {entity} with (overrides {field} value of --qos-profile '
                 f'option, default: {default_text})', **kwargs)

    parser.add_argument(
        '--qos-profile', choices=QoSPresetProfiles.short_keys(), default=default_profile,
        help=f'Quality of service preset profile to {entity} with (default: {default_profile})')
    add_override('depth', 'Queue size', str(default.depth), metavar='N', type=int)
    for field, policy, subject in _policies():
        # The subscriber adapts reliability and durability to its publishers (choose_qos).
        adapted = ("the publishers' when they all agree, else "
                   if field in ('reliability', 'durability') else '')
        add_override(field, subject, adapted + getattr(default, field).short_key,
                     choices=policy.short_keys())
    parser.add_argument(
        '--qos-liveliness-lease-duration-seconds', type=float,
        help=f'Quality of service liveliness lease duration setting to {entity} with '
             '(overrides liveliness lease duration value of --qos-profile option)')


def qos_profile_from_args(args: argparse.Namespace) -> Any:
    """Return the QoS profile of ``--qos-profile`` with the ``--qos-*`` overrides applied."""
    from rclpy.duration import Duration
    from rclpy.qos import QoSDurabilityPolicy, QoSPresetProfiles

    profile = QoSPresetProfiles.get_from_short_key(args.qos_profile)
    for field, policy, _ in _policies():
        short_key = getattr(args, f'qos_{field}')
        if short_key:
            setattr(profile, field, policy.get_from_short_key(short_key))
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
