"""The graph that ``ros2 run dqn_agent train`` starts as child processes."""

from pathlib import Path

from fwmr_sim.simulation import domain_randomization
from fwmr_sim.track_specs import track_spec_file
from line_follow_contract.launcher import ChildSpec

from .config import DqnConfig

SIM_NODE = 'fwmr_sim'


def robot_namespaces(robots: int) -> list:
    """Return the namespace of each robot's actor graph: the root one for a single robot."""
    return [''] if robots == 1 else [f'/robot_{robot}' for robot in range(robots)]


def graph_children(config: DqnConfig, run_dir: Path, record: bool = False,
                   with_monitor: bool = True) -> list:
    """Return the child processes a training run starts: one actor graph per robot."""
    # The child simulator keeps its default renderer, 'fast'.
    randomization = domain_randomization('fast') if config.domain_randomization else {}
    children = []
    for robot, namespace in enumerate(robot_namespaces(config.robots)):
        suffix = namespace.replace('/', '_')
        # Each robot's graph keeps its own sim time: its /clock is <namespace>/clock.
        clock = ('--ros-args', '-r', f'/clock:={namespace}/clock') if namespace else ()
        monitor = {'csv_path': str(run_dir / f'monitor{suffix}.csv'), 'use_sim_time': True}
        if record:
            monitor['record_path'] = str(run_dir / f'recording{suffix}.mcap')
        children += [
            ChildSpec(SIM_NODE, 'fwmr_sim', 'fwmr_sim',
                      {'mode': 'lockstep',
                       'track': config.train_tracks[robot % len(config.train_tracks)],
                       'seed': config.seed,
                       'reset_pose': 'random' if config.random_start else 'start',
                       # The user's own track files, wherever they are, are set at run time.
                       'allow_any_track_path': any(map(track_spec_file, config.train_tracks)),
                       **randomization}, clock, namespace=namespace),
            ChildSpec('line_camera', 'line_camera', 'line_camera',
                      {'use_sim_time': True, 'state_size': config.state_size}, clock,
                      namespace=namespace),
        ]
        if with_monitor:
            children.append(ChildSpec('line_error_monitor', 'line_error_monitor', 'monitor',
                                      monitor, clock, namespace=namespace))
    return children
