#!/usr/bin/env python3
"""
Robots on another host, on one machine: two network namespaces joined by a veth pair.

"Host" B (namespace ``lf_b_<pid>``, 10.219.0.2) runs one actor graph (``fwmr_sim`` and
``line_camera`` under ``/robot_3``); "host" A (``lf_a_<pid>``, 10.219.0.1) runs ``ros2 run
dqn_agent train --attach /robot_3``. Discovery is the standard ROS 2 settings only
(``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``, ``ROS_STATIC_PEERS`` = the other address) and
Fast DDS is held to UDPv4 (``FASTDDS_BUILTIN_TRANSPORTS``), so every message crosses the veth
pair, not shared memory. Needs CAP_NET_ADMIN (``ip netns add``); addresses are local to the
two namespaces, which are removed at the end. Prints the run's result and its steps/s.

    sudo -E python benchmarks/two_hosts_netns.py --steps 400
"""

import argparse
import csv
import os
from pathlib import Path
import random
import subprocess
import sys
import tempfile

from line_follow_contract.launcher import find_executable

QUICK = {'learning_starts': 64, 'replay_capacity': 2000, 'epsilon_decay_steps': 200,
         'checkpoint_interval': 10**6, 'max_episode_steps': 150, 'eval_interval': 0}
NAMESPACE = '/robot_3'


def ip(*arguments: str) -> None:
    """Run one ``ip`` command; raise with its message when it fails."""
    subprocess.run(['ip', *arguments], check=True, capture_output=True, text=True)


def make_hosts(tag: str) -> dict:
    """Create the two namespaces and the veth pair; return {namespace: address}."""
    hosts = {f'lf_a_{tag}': '10.219.0.1', f'lf_b_{tag}': '10.219.0.2'}
    (a, b) = hosts
    for name in hosts:
        ip('netns', 'add', name)
    ip('link', 'add', f'va{tag}', 'type', 'veth', 'peer', 'name', f'vb{tag}')
    for name, link in ((a, f'va{tag}'), (b, f'vb{tag}')):
        ip('link', 'set', link, 'netns', name)
        ip('-n', name, 'addr', 'add', f'{hosts[name]}/24', 'dev', link)
        ip('-n', name, 'link', 'set', link, 'up', 'multicast', 'on')
        ip('-n', name, 'link', 'set', 'lo', 'up')
    return hosts


def main(argv=None) -> int:
    """Train through an actor graph in the other namespace; print the outcome."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--steps', type=int, default=400)
    args = parser.parse_args(argv)
    tag = str(os.getpid())
    try:
        hosts = make_hosts(tag)
    except (OSError, subprocess.CalledProcessError) as error:
        detail = getattr(error, 'stderr', '') or error
        print(f'cannot make network namespaces here ({str(detail).strip()}): needs '
              'CAP_NET_ADMIN', file=sys.stderr)
        return 2
    (a, b) = hosts
    work = Path(tempfile.mkdtemp(prefix='two_hosts_'))
    base = {**os.environ, 'ROS_DOMAIN_ID': str(random.randint(100, 200)),
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}
    remap = ['-r', f'__ns:={NAMESPACE}', '-r', f'/clock:={NAMESPACE}/clock']
    actors = []
    try:
        env_b = {**base, 'ROS_STATIC_PEERS': hosts[a]}
        for package, executable, parameters in (
                ('fwmr_sim', 'fwmr_sim', ['-p', 'mode:=lockstep']),
                ('line_camera', 'line_camera', ['-p', 'use_sim_time:=true'])):
            with (work / f'{executable}.log').open('w') as log:
                actors.append(subprocess.Popen(
                    ['ip', 'netns', 'exec', b, str(find_executable(package, executable)),
                     '--ros-args', *remap, *parameters], env=env_b, stdout=log,
                    stderr=subprocess.STDOUT))
        parameters = [item for key, value in {**QUICK, 'total_steps': args.steps}.items()
                      for item in ('-p', f'{key}:={value}')]
        train = subprocess.run(
            ['ip', 'netns', 'exec', a, str(find_executable('dqn_agent', 'train')), '--attach',
             NAMESPACE, '--run-dir', str(work / 'run'), '--no-progress', '--ros-args',
             *parameters], env={**base, 'ROS_STATIC_PEERS': hosts[b]}, capture_output=True,
            text=True, timeout=600)
        print(train.stdout + train.stderr)
        log = work / 'run' / 'episodes.csv'
        rows = list(csv.DictReader(log.open(newline=''))) if log.exists() else []
        if rows:
            last = rows[-1]
            print(f'{a} ({hosts[a]}) trained on {NAMESPACE} in {b} ({hosts[b]}): rc '
                  f'{train.returncode}, {last["total_steps"]} steps logged in '
                  f'{float(last["wall_time_s"]):.1f} s, {len(rows)} episodes; logs in {work}')
        return train.returncode
    finally:
        for actor in actors:
            actor.terminate()
        for actor in actors:
            try:
                actor.wait(timeout=10)
            except subprocess.TimeoutExpired:
                actor.kill()
        for name in hosts:
            subprocess.run(['ip', 'netns', 'del', name], capture_output=True)


if __name__ == '__main__':
    sys.exit(main())
