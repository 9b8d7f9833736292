#!/usr/bin/env python3
"""
Simulator benchmark: physics step, renders, task step, physics-rate sweep, lockstep via ROS.

Prints the cost of one control step of physics (0.1 s simulated), of one 480 x 360 render on
each path ('fast' homography, 'tiny' PyBullet TinyRenderer), of a LineFollowingTask step
(physics + render + perception) and of a reset; what each domain randomization part adds to a
reset and to a step; a sweep of the physics rate (worst error of
the motion against the commanded Twist over 2 s at 8 headings, and the step cost), which is how
the default rate was chosen; and the lockstep rate through ROS: the ``fwmr_sim`` node in its own
process, this process answering each new frame with a Twist.

    python benchmarks/sim_benchmark.py
    python benchmarks/sim_benchmark.py --skip-ros --steps 500
"""

import argparse
import math
import statistics
import time

from fwmr_sim.simulation import domain_randomization, FwmrSimulation, SimConfig
from fwmr_sim.track_specs import resolve_track
from geometry_msgs.msg import Twist, Vector3
from line_error_monitor.task import LineFollowingTask
import numpy as np

# The motions the rate sweep checks: straight, in-place turns both ways, two arcs.
SWEEP_COMMANDS = ((0.2, 0.0), (0.0, 0.5), (0.0, -0.5), (0.2, 0.5), (0.3, 1.0))
SWEEP_RATES = (20.0, 30.0, 40.0, 50.0, 60.0, 100.0, 240.0)
SWEEP_TOLERANCE = 0.03


def timed(function, repeats: int) -> list:
    """Return the wall times (s) of ``repeats`` calls."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return times


def report(label: str, times: list) -> None:
    """Print mean, median and 95th percentile in ms."""
    ms = np.array(times) * 1e3
    print(f'  {label:<44} mean {ms.mean():7.3f} ms  median {np.median(ms):7.3f} ms  '
          f'p95 {np.percentile(ms, 95):7.3f} ms  (n={len(ms)})')


def command_stream(steps: int, seed: int = 0) -> np.ndarray:
    """Return a mix of commands like a controller's: forward, turns, arcs."""
    return np.random.default_rng(seed).uniform((-0.1, -1.5), (0.4, 1.5), size=(steps, 2))


def bench_core(track, steps: int) -> None:
    print(f'core (track {track.name!r}, 480x360, control period 0.1 s)')
    with FwmrSimulation(track) as sim:
        commands = iter(command_stream(steps))
        report(f'physics step ({sim.config.substeps} substeps)',
               timed(lambda: sim.step(*next(commands)), steps))
        report('render fast', timed(sim.render, steps))
        report('ground truth', timed(sim.ground_truth, steps))
        report('reset (random start)', timed(lambda: sim.reset(random_start=True), 50))
    with FwmrSimulation(track, SimConfig(renderer='tiny')) as sim:
        sim.step(0.2, 0.0)
        report('render tiny', timed(sim.render, max(10, steps // 20)))
    with LineFollowingTask(track) as task:
        task.reset()
        commands = iter(command_stream(steps, seed=1))
        report('LineFollowingTask.step (physics+render+perception)',
               timed(lambda: task.step(*next(commands)), steps))


def bench_randomization(track, steps: int) -> None:
    parts = domain_randomization('fast')
    print(f'domain randomization (track {track.name!r}): reset, and a control step = physics + '
          'render, each part alone and all together')
    for label, settings in [('none', {}), *((name, {name: True}) for name in parts),
                            ('all (training default)', parts)]:
        with FwmrSimulation(track, SimConfig(**settings)) as sim:
            resets = timed(lambda: sim.reset(random_start=True), 20)
            commands = iter(command_stream(steps))

            def control_step():
                sim.step(*next(commands))
                sim.render()

            step = timed(control_step, steps)
        report(f'{label}: reset', resets)
        report(f'{label}: step + render', step)


def motion_errors(sim) -> np.ndarray:
    """Return the relative errors (distance, turn) of SWEEP_COMMANDS at 8 headings."""
    errors = []
    for heading in np.arange(8) * math.pi / 4.0:
        for linear_x, angular_z in SWEEP_COMMANDS:
            sim.reset(pose=(0.0, 0.0, heading))
            poses = [sim.pose]
            for _ in range(20):
                sim.step(linear_x, angular_z)
                poses.append(sim.pose)
            turned = sum(math.remainder(b[2] - a[2], 2.0 * math.pi)
                         for a, b in zip(poses, poses[1:]))
            distance = math.hypot(poses[-1][0] - poses[0][0], poses[-1][1] - poses[0][1])
            expected_turn = 2.0 * angular_z
            expected_distance = (2.0 * linear_x if angular_z == 0.0
                                 else 2.0 * linear_x / angular_z * math.sin(angular_z))
            if expected_distance:
                errors.append(abs(distance / expected_distance - 1.0))
            if expected_turn:
                errors.append(abs(turned / expected_turn - 1.0))
    return np.array(errors)


def bench_rate_sweep(track) -> None:
    print(f'physics rate sweep: worst relative error of distance / turn over 2 s, commands '
          f'{SWEEP_COMMANDS}, 8 headings')
    within = []
    for rate in SWEEP_RATES:
        with FwmrSimulation(track, SimConfig(physics_rate=rate)) as sim:
            errors = motion_errors(sim)
            cost = statistics.mean(timed(lambda: sim.step(0.2, 0.5), 200))
        ok = errors.max() <= SWEEP_TOLERANCE
        if ok:
            within.append(rate)
        print(f'  {rate:6.0f} Hz ({sim.config.substeps:2d} substeps): worst {errors.max():6.1%}, '
              f'mean {errors.mean():5.1%}, step {cost * 1e3:6.3f} ms {"ok" if ok else ""}')
    # Not monotonic: the wheels' friction was tuned at the default rate.
    print(f'  rates within {SWEEP_TOLERANCE:.0%}: {within} Hz (default '
          f'{SimConfig().physics_rate} Hz)')


def bench_lockstep_ros(seconds: float) -> None:
    import rclpy
    from line_follow_contract.testing import isolate_ros_graph, NodeProcess, spin_until
    from rclpy.qos import qos_profile_sensor_data, QoSProfile
    from sensor_msgs.msg import Image

    domain = isolate_ros_graph()
    print(f'lockstep through ROS (ROS_DOMAIN_ID {domain}): fwmr_sim node process <-> responder '
          'process answering each new frame with a Twist')
    rclpy.init()
    node = rclpy.create_node('sim_benchmark_responder')
    cmd_vel = node.create_publisher(Twist, '/cmd_vel', QoSProfile(depth=10))
    state = {'last': None, 'answered': 0}
    command = Twist(linear=Vector3(x=0.2), angular=Vector3(z=0.1))

    def on_frame(msg: Image) -> None:
        stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        if stamp != state['last']:
            state['last'] = stamp
            state['answered'] += 1
            cmd_vel.publish(command)

    node.create_subscription(Image, '/camera/image_raw', on_frame, qos_profile_sensor_data)
    with NodeProcess('fwmr_sim', 'fwmr_sim') as simulator:
        try:
            spin_until(node, lambda: state['answered'] > 20, 30.0, 'the lockstep loop running')
            start_count, start = state['answered'], time.perf_counter()
            while time.perf_counter() - start < seconds:
                rclpy.spin_once(node, timeout_sec=0.1)
            steps = state['answered'] - start_count
            elapsed = time.perf_counter() - start
            print(f'  {steps} steps in {elapsed:.1f} s: {steps / elapsed:.0f} steps/s '
                  f'({elapsed / steps * 1e3:.2f} ms per round trip)')
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
        if not simulator.is_running():
            print(simulator.output())


def main() -> None:
    """Run the benchmark sections the options select."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--track', default='default', help='track spec (default: default)')
    parser.add_argument('--steps', type=int, default=1000, help='steps per core measurement')
    parser.add_argument('--ros-seconds', type=float, default=10.0,
                        help='seconds of lockstep through ROS')
    parser.add_argument('--skip-ros', action='store_true', help='skip the ROS measurement')
    parser.add_argument('--skip-sweep', action='store_true', help='skip the rate sweep')
    args = parser.parse_args()
    track = resolve_track(args.track)
    bench_core(track, args.steps)
    bench_randomization(track, args.steps)
    if not args.skip_sweep:
        bench_rate_sweep(track)
    if not args.skip_ros:
        bench_lockstep_ros(args.ros_seconds)


if __name__ == '__main__':
    main()
