"""The graph that ``ros2 run dqn_agent train`` starts as child processes."""

from pathlib import Path

from fwmr_sim.simulation import domain_randomization
from fwmr_sim.track_specs import track_spec_file

from .config import DqnConfig
from .supervisor import ChildSpec

SIM_NODE = 'fwmr_sim'


def graph_children(config: DqnConfig, run_dir: Path, record: bool = False,
                   with_monitor: bool = True) -> list:
    """Return the child processes a training run starts."""
    first_track = config.train_tracks[0]
    monitor = {'csv_path': str(run_dir / 'monitor.csv'), 'use_sim_time': True}
    if record:
        monitor['record_path'] = str(run_dir / 'recording.mcap')
    # The child simulator keeps its default renderer, 'fast'.
    randomization = domain_randomization('fast') if config.domain_randomization else {}
    children = [
        ChildSpec(SIM_NODE, 'fwmr_sim', 'fwmr_sim',
                  {'mode': 'lockstep', 'track': first_track, 'seed': config.seed,
                   'reset_pose': 'random' if config.random_start else 'start',
                   # The user's own track files, wherever they are, are set at run time.
                   'allow_any_track_path': any(map(track_spec_file, config.train_tracks)),
                   **randomization}),
        ChildSpec('line_camera', 'line_camera', 'line_camera',
                  {'use_sim_time': True, 'state_size': config.state_size}),
    ]
    if with_monitor:
        children.append(ChildSpec('line_error_monitor', 'line_error_monitor', 'monitor', monitor))
    return children
