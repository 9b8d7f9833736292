"""
``ros2 run dqn_agent train``: the product's main job.

With no arguments it starts the graph it needs as child processes (``fwmr_sim`` in lockstep,
``line_camera``, ``line_error_monitor``), on the user's ``ROS_DOMAIN_ID`` and localhost-only
discovery unless ``ROS_AUTOMATIC_DISCOVERY_RANGE`` says otherwise, then trains the DQN online
through that graph (``dqn_agent.train_node``). With ``-p robots:=N`` it starts N such actor
graphs under ``/robot_0`` .. ``/robot_{N-1}`` and trains one learner on all of them
(``dqn_agent.fleet``). ``--attach`` trains against graphs that are already running instead
(the root one, the ``robots`` ones, or the namespaces it lists: robots on other hosts).

Nothing is lost: checkpoints are written atomically every ``checkpoint_interval`` steps, on
Ctrl-C (SIGINT/SIGTERM), on SIGHUP (exit code 129), when a child process or the learner process
dies, and when a callback raises (exit code 1, one line naming the cause); ``--resume``
continues a run.
"""

import argparse
import os
from pathlib import Path
import signal
import sys
import time
import traceback

from line_follow_contract.launcher import ChildError, describe_exit
from line_follow_contract.runtime import end_node, make_executor, prepare_process
from line_follow_contract.settings import parameter_help
import rclpy
from rclpy.signals import SignalHandlerOptions

from .checkpoint import CheckpointError
from .config import ConfigError, DqnConfig, preset, PRESETS
from .fleet import Fleet
from .learner_process import SUPERVISED_SIGNALS
from .progress_bar import ProgressBar
from .run_dir import choose_run_dir, load_run_config, TrainingError
from .schedules import LearnerError
from .supervisor import GraphSupervisor, nodes_already_running
from .train_graph import graph_children, robot_namespaces
from .train_node import DqnTrainNode, PARAMETERS
from .training import TrainingSession

STARTUP_TIMEOUT_S = 60.0
ERROR_LOG = 'dqn_agent_error.log'


def _parse_arguments(argv) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog='ros2 run dqn_agent train',
        description='Train the DQN line follower online through the ROS 2 graph. '
                    'Hyperparameters are ROS parameters: --ros-args -p name:=value or '
                    '--params-file FILE (defaults: share/dqn_agent/config/train.yaml).',
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=parameter_help(PARAMETERS))
    parser.add_argument('--run-dir', type=Path,
                        help='where logs and checkpoints go (default: runs/<date-time>)')
    parser.add_argument('--resume', nargs='?', const='latest', metavar='RUN_DIR',
                        help='continue a run (default: the newest under runs/)')
    parser.add_argument('--preset', choices=sorted(PRESETS), default='default',
                        help="'paper' reproduces the paper exactly; 'default' is the corrected "
                             'setup (progress reward, lost-line search, Double DQN, Huber, '
                             '3-step returns, random starts, both directions)')
    parser.add_argument('--attach', nargs='*', metavar='NAMESPACE',
                        help='train against actor graphs that are already running, here or on '
                             'other hosts (start no children): those of the namespaces listed '
                             '(/robot_3 /robot_4: robots = their number), or without a list '
                             'the root graph (robots 1) or /robot_0 .. /robot_{robots-1}')
    parser.add_argument('--record', action='store_true',
                        help='record the graph to <run-dir>/recording.mcap (monitor option)')
    parser.add_argument('--no-monitor', action='store_true',
                        help='start no line_error_monitor (no /diagnostics, no monitor.csv): '
                             'simulator, perception and agent alone, about 1 ms less CPU per '
                             'step')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    options = parser.parse_args(argv)
    if options.record and options.no_monitor:
        parser.error('--record is a monitor option: leave out --no-monitor')
    return options


def _wait_and_train(node: DqnTrainNode, fleet: Fleet, executor, bar: ProgressBar,
                    stop_signal: list) -> None:
    """Wait for the graphs, then train until done or stopped (a callback's error propagates)."""
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    waiting = list(fleet.members)
    while waiting and fleet.stop_reason is None and not stop_signal:
        waiting = [member for member in waiting
                   if not member.graph_ready and member in fleet.active]
        if time.monotonic() > deadline:
            where = (' of ' + ', '.join(member.label for member in waiting)
                     if len(fleet.members) > 1 else '')
            fleet.stop(f'no frame from the graph{where} within {STARTUP_TIMEOUT_S:.0f} s (are '
                       'fwmr_sim and line_camera running on this ROS_DOMAIN_ID?)', 1)
        executor.spin_once(timeout_sec=0.1)
        fleet.handle_departures()
    if fleet.stop_reason is None and not stop_signal:
        node.create_timer(node.settings.progress_period, lambda: bar.show(fleet.session))
        for member in fleet.active:
            member.begin_episode()
    while rclpy.ok() and fleet.stop_reason is None and not stop_signal:
        executor.spin_once(timeout_sec=fleet.wait_timeout(0.1))
        fleet.handle_departures()
        fleet.decide_when_due()
        for notice in fleet.take_notices():
            bar.message(notice)


def _failure(error: Exception, log_dir: Path) -> str:
    """Return one line naming an unexpected error; its traceback goes to ``log_dir``."""
    path = log_dir / ERROR_LOG
    try:
        log_dir.mkdir(parents=True, exist_ok=True)
        path.write_text(''.join(traceback.format_exception(error)))
        where = f' (traceback in {path})'
    except OSError:
        where = ''
    first_line = (str(error).splitlines() or [''])[0]
    if isinstance(error, LearnerError):
        return first_line + where
    return f'stopped by an error: {type(error).__name__}: {first_line}{where}'


def _signal_stop(signum: int) -> tuple:
    """Return the stop reason and exit code of a stop signal."""
    if signum == signal.SIGHUP:
        return 'stopped by SIGHUP (the terminal or session closed)', 128 + signum
    return f'stopped by {signal.Signals(signum).name}', 0


def _child_failure(child, code: int) -> str:
    """Return one line on a child that ended: how, why (its last line), where its log is."""
    why = child.last_line() if code > 0 else ''
    return (f"child process '{child.spec.label}' ended unexpectedly ({describe_exit(code)}"
            f"{': ' + why if why else ''}); its log: {child.log_path}")


def _fleet(node: DqnTrainNode, session: TrainingSession, namespaces: list,
           preset_name: str) -> Fleet:
    """Return the fleet of robots: ``node`` itself for the root graph, else one node each."""
    fleet = Fleet(session, node.settings.min_robots, node.settings.batch_wait)
    if namespaces == ['']:
        fleet.join(node)
    for robot, namespace in enumerate(namespaces if namespaces != [''] else []):
        fleet.join(DqnTrainNode(config_preset=preset_name, robot=robot, namespace=namespace))
    return fleet


def _refuse_a_running_graph(node: DqnTrainNode, namespaces: list, since: float) -> None:
    """Raise TrainingError when a simulator this run would start already runs on its domain."""
    running = nodes_already_running(node, {f'{namespace}/fwmr_sim' for namespace in namespaces},
                                    since)
    if running:
        raise TrainingError(
            f'{", ".join(sorted(running))} already runs on ROS_DOMAIN_ID='
            f'{os.environ.get("ROS_DOMAIN_ID", "0")} (another training, or a graph started '
            "by hand): its simulator would take this run's commands. Stop it, give this run "
            'a domain of its own (ROS_DOMAIN_ID=N ros2 run dqn_agent train), or train with '
            'that graph through --attach')


def main(args=None) -> int:
    """Run a training job; return the process exit code."""
    argv = sys.argv if args is None else args
    options = _parse_arguments(rclpy.utilities.remove_ros_args(argv)[1:])
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    stop_signal = []

    def on_signal(signum, _frame):
        stop_signal.append(signum)
        if len(stop_signal) > 1:
            try:
                sys.stderr.write('\nstill saving the checkpoint, please wait...\n')
            except OSError:
                pass  # the terminal is gone (SIGHUP): saving goes on

    prepare_process()
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    for signum in SUPERVISED_SIGNALS:
        signal.signal(signum, on_signal)
    node = supervisor = session = fleet = None
    bar = ProgressBar(enabled=not options.no_progress)
    try:
        run_dir = choose_run_dir(options.run_dir, options.resume)
        resume = options.resume is not None
        node = DqnTrainNode(config_preset=options.preset)
        discovery_started = time.monotonic()
        config = load_run_config(run_dir) if resume else node.config
        if resume and node.config.total_steps != preset(options.preset).total_steps:
            # A resumed run keeps its own settings; only an explicit total_steps extends it.
            config = DqnConfig.from_values(
                {'total_steps': node.config.total_steps}, base=config)
        if options.attach:
            config = DqnConfig.from_values({'robots': len(options.attach)}, base=config)
        namespaces = options.attach or robot_namespaces(config.robots)
        import torch

        from .numerics import describe_cpu

        torch.set_num_threads(config.torch_threads)
        session = TrainingSession(config, run_dir, resume=resume)
        if options.attach is None:
            _refuse_a_running_graph(node, namespaces, discovery_started)
        state = f'resumed at step {session.steps}' if resume else 'new run'
        bar.message(f'run directory: {run_dir} ({state}); '
                    f'ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")}')
        bar.message(f'device: {session.agent.device} (device: {config.device}); '
                    f'cpu: {describe_cpu()}')
        for choice in session.agent.numerics.values():
            bar.message(f'numerics of the {choice.summary()}')
        fleet = _fleet(node, session, namespaces, options.preset)
        if options.attach is None:
            children = graph_children(config, run_dir, options.record, not options.no_monitor)
            supervisor = GraphSupervisor(children, run_dir / 'logs')
            members = {member.label: member for member in fleet.members}
            supervisor.start(lambda child, code: fleet.leave(
                members.get(child.spec.namespace, node), _child_failure(child, code)))
        executor = make_executor()
        executor.add_node(node)
        for member in fleet.members:
            if member is not node:
                executor.add_node(member)
        first_step = session.steps
        try:
            _wait_and_train(node, fleet, executor, bar, stop_signal)
        except Exception as error:  # noqa: B902 - whatever a callback raised, save the work
            fleet.stop(_failure(error, run_dir / 'logs'), 1)
        if stop_signal:
            fleet.stop(*_signal_stop(stop_signal[0]))
        if session.steps == first_step:
            # A new run that failed at its start leaves no step-0 checkpoint in the way of
            # running the same command again.
            bar.message(f'{fleet.stop_reason}; nothing trained, no checkpoint written')
            return fleet.exit_code
        if session.done and session.evaluating is not None:
            bar.message(f'waiting for the held-out evaluation of step {session.evaluating:,}')
            session.finish_evaluation()
            for notice in session.take_notices():
                bar.message(notice)
        path = session.save()
        reason, lost = fleet.stop_reason, session.agent.learner_lost
        if lost is not None and lost not in reason:
            reason, fleet.exit_code = f'{reason}; {lost}', fleet.exit_code or 1
        bar.message(f'{reason}; checkpoint saved: {path} (step {session.steps}, '
                    f'{session.episodes} episodes)')
        if fleet.exit_code == 0 and not stop_signal:
            bar.message(f'resume with: ros2 run dqn_agent train --resume {run_dir}')
        return fleet.exit_code
    except (ConfigError, CheckpointError, TrainingError, ChildError) as error:
        bar.message(f'error: {error}')
        return 1
    finally:
        robots = fleet.members if fleet is not None else [node] if node is not None else []
        if rclpy.ok():
            for member in robots:
                member.publish_stop()
        if supervisor is not None:
            supervisor.stop()
        if session is not None:
            session.close()
        for member in robots:
            if member is not node:
                member.destroy_node()
        end_node(node)


if __name__ == '__main__':
    sys.exit(main())
