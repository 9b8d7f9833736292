"""
The simulator core: the four-wheel robot with its camera on a track, in PyBullet, without ROS.

One :class:`FwmrSimulation` owns one PyBullet physics server (``BulletClient`` in DIRECT mode,
never the module-global client), so any number of simulations run side by side in a process.
A control step advances exactly ``control_period`` seconds of physics in equal substeps; the
default 50 Hz physics rate (5 substeps of 20 ms) was chosen by measurement: it is the rate, and
the fewest substeps, at which the robot's motion stays within 3 % of the commanded Twist (40 Hz:
3.5 %, 20 Hz: 5 %; faster rates scrub more in place: 60 Hz 3.6 %, 240 Hz 5.9 %; the wheels'
friction is tuned for 50 Hz; ``benchmarks/sim_benchmark.py`` sweeps it).
Everything that is random comes from two ``numpy.random.Generator`` per instance, both seeded
by ``SimConfig.seed`` or ``reset(seed=...)``: one for the start pose, one for the domain
randomization (the ``randomize_*`` settings, drawn at every reset, and the motion noise drawn
at every step), so switching a part on does not move the start poses; same seed and same
commands give a bit-identical trajectory. With every ``randomize_*`` off the world is the
plain one: the track's line (or a track file's own image) on the floor, the nominal camera.
"""

from dataclasses import dataclass, replace
import math
import tempfile
from typing import Optional, Tuple

from fwmr_sim import floor_appearance, robot
from fwmr_sim.quiet_pybullet import direct_client, pybullet
from fwmr_sim.rendering import (CameraModel, CameraPose, floor_visual_shape, FloorTexture,
                                make_renderer, RENDERERS)
from fwmr_sim.track import Track
from line_follow_contract.settings import ParameterError, setting, Settings
import numpy as np

GRAVITY = 9.81
# Seconds the robot settles on its wheels when the world is built, before the rest state is saved.
SETTLE_TIME = 0.5
# The top image row must look at least this far below the horizon.
MIN_TOP_ROW_DEPRESSION = math.radians(2.0)
# Floor and line grey levels: light floor, black tape, room for a brighter randomized floor.
FLOOR_GREY = 230
LINE_GREY = 25
# The floor raster extends this far beyond the line: more than the camera sees from the line.
FLOOR_MARGIN = 0.75
# How far before a join (m of arc length) a ``before_join`` start lies: VNS started there
# loses the line 39-73 steps later and finds it again (docs/benchmarks.md, 2026-12-24).
JOIN_START_RANGE = (0.3, 1.2)
# Camera jitter: mount height (m) and tilt (rad) move by up to this much per episode.
CAMERA_HEIGHT_JITTER = 0.005
CAMERA_TILT_JITTER = math.radians(2.0)
# Wheel slip: each wheel's speed is off by up to this fraction per episode, and by a normal
# noise of this standard deviation (fraction of the command) at every step.
WHEEL_SLIP = 0.05
COMMAND_NOISE = 0.05


@dataclass(frozen=True)
class SimConfig(Settings):
    """
    Every setting of the simulator (1:1 with the ``fwmr_sim`` node's parameters).

    Construction raises ``ParameterError`` (a ``ValueError``) for a value of a wrong type, out
    of range, or a combination that cannot work.
    """

    control_period: float = setting(
        0.1, 'simulated seconds advanced by one control step (one /cmd_vel in lockstep)',
        0.01, 1.0)
    physics_rate: float = setting(
        50.0, 'physics rate in Hz; a control step takes round(control_period * physics_rate) '
        'equal substeps', 20.0, 1000.0)
    max_linear_speed: float = setting(
        0.5, 'commands are clipped to +- this forward speed (m/s)', 0.0, 2.0)
    max_angular_speed: float = setting(
        2.0, 'commands are clipped to +- this turn rate (rad/s)', 0.0, 10.0)
    renderer: str = setting(
        'fast', "camera renderer: 'fast' (exact floor homography, ~0.15 ms) or 'tiny' "
        '(PyBullet TinyRenderer, ~45 ms)', choices=RENDERERS)
    image_width: int = setting(480, 'camera image width in pixels', 16, 1920)
    image_height: int = setting(360, 'camera image height in pixels', 16, 1440)
    camera_forward: float = setting(
        0.10, 'camera optical centre ahead of base_link (m)', 0.08, 0.5)
    camera_height: float = setting(
        0.20, 'camera optical centre above the floor (m)', 0.05, 1.0)
    camera_tilt: float = setting(
        0.96, 'camera pitch below the horizon (rad)', 0.1, 1.5708)
    camera_vertical_fov: float = setting(
        0.96, 'camera vertical field of view (rad); square pixels', 0.1, 2.5)
    floor_resolution: float = setting(
        0.002, 'metres per pixel of the floor raster the camera sees', 0.0005, 0.02)
    randomize_line_width: bool = setting(
        False, 'draw a line width from 1.2-5 cm at every reset (tracks painted from their '
        "centreline; a track file's image keeps its own); renderer 'fast' only")
    randomize_floor: bool = setting(
        False, 'give the floor new line and floor grey levels, blotches, stains and grain at '
        "every reset; renderer 'fast' only")
    randomize_lighting: bool = setting(
        False, 'draw a lighting gain (0.7-1.3) and a smooth brightness gradient across the '
        'image at every reset')
    randomize_camera: bool = setting(
        False, 'jitter the camera height (+-5 mm) and tilt (+-2 deg) at every reset')
    randomize_motion: bool = setting(
        False, 'wheel slip: each wheel off by up to 5 % per episode, plus 5 % command noise '
        'per step')
    seed: int = setting(
        0, 'seed of the random start poses and floor appearances', 0, 2**31 - 1)
    start_lateral_noise: float = setting(
        0.02, 'a random start lies up to this far (m) beside the centreline', 0.0, 0.2)
    start_yaw_noise: float = setting(
        0.15, "a random start's heading is up to this far (rad) off the line's", 0.0, 1.0)

    def check(self) -> None:
        """Reject a randomized floor with TinyRenderer, a camera that sees the horizon."""
        if self.randomizes_floor and self.renderer != 'fast':
            raise ParameterError("randomize_floor and randomize_line_width need renderer 'fast': "
                                 "PyBullet's TinyRenderer keeps drawing the first texture it "
                                 'was given')
        if self.camera_tilt - self.camera_vertical_fov / 2.0 < MIN_TOP_ROW_DEPRESSION:
            raise ParameterError(
                f'camera_tilt {self.camera_tilt:.3f} rad with camera_vertical_fov '
                f'{self.camera_vertical_fov:.3f} rad would see the horizon: keep '
                f'camera_tilt - camera_vertical_fov / 2 >= {MIN_TOP_ROW_DEPRESSION:.3f} rad')

    @property
    def randomizes_floor(self) -> bool:
        """Tell whether any randomized part changes the floor raster."""
        return self.randomize_line_width or self.randomize_floor

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return max(1, round(self.control_period * self.physics_rate))

    def camera_model(self) -> CameraModel:
        """Return the camera these settings describe."""
        return CameraModel(
            width=self.image_width, height=self.image_height,
            vertical_fov=self.camera_vertical_fov, forward=self.camera_forward,
            mount_height=self.camera_height - robot.WHEEL_RADIUS, tilt=self.camera_tilt)


def domain_randomization(renderer: str) -> dict[str, bool]:
    """
    Return the settings that switch on every randomization part ``renderer`` supports.

    What training uses (``SimConfig(**domain_randomization('fast'))``, or the ``fwmr_sim``
    node's parameters); evaluation and the report keep the plain world.
    """
    parts = ['randomize_lighting', 'randomize_camera', 'randomize_motion']
    if renderer == 'fast':
        parts += ['randomize_line_width', 'randomize_floor']
    return dict.fromkeys(parts, True)


@dataclass(frozen=True)
class GroundTruth:
    """
    How the robot is doing, measured in the world rather than in the image.

    ``cross_track_m``: signed distance (m) of the camera footprint centre (where the optical axis
    meets the floor) to the centreline, positive when that point is left of the line as the
    robot heads, i.e. when the line lies to the robot's right: the sign of ``/line_error``
    (``Track.cross_track_error`` with the robot's yaw);
    ``progress_m``: arc length travelled along the track since the reset (of the base_link
    position's nearest centreline point), negative backwards, continuous across the loop's
    seam; ``laps``: full laps completed (0 while progress is below one track length);
    ``lap_fraction``: progress in track lengths (1.25 = a lap and a quarter).
    """

    cross_track_m: float
    progress_m: float
    laps: int
    lap_fraction: float


class FwmrSimulation:
    """
    One simulated robot on one track.

    ``reset()`` starts an episode, ``step(linear_x, angular_z)`` advances one control period,
    ``render()`` returns the camera image, ``ground_truth()`` the true tracking error and
    progress. Use as a context manager or call ``close()``.
    """

    def __init__(self, track: Track, config: Optional[SimConfig] = None):
        self.track = track
        self.config = config or SimConfig()
        self.camera = self._nominal_camera = self.config.camera_model()
        self._client = direct_client()
        try:
            self._build_world()
        except BaseException:
            self.close()
            raise
        self._seed(self.config.seed)
        self._lighting: np.ndarray | None = None
        self._wheel_gains = np.ones(2)
        self.reset()

    def _seed(self, seed: int) -> None:
        self._rng = np.random.default_rng(seed)
        self._world_rng = np.random.default_rng([seed, 1])

    def _build_world(self) -> None:
        client = self._client
        config = self.config
        client.setPhysicsEngineParameter(
            fixedTimeStep=config.control_period / config.substeps, enableConeFriction=0,
            deterministicOverlappingPairs=1)
        client.setGravity(0.0, 0.0, -GRAVITY)
        own = self.track.floor
        if own is None:
            widest = (floor_appearance.LINE_WIDTH_RANGE[1] if config.randomize_line_width
                      else self.track.line_width)
            self._band = self.track.line_band(config.floor_resolution, FLOOR_MARGIN,
                                              0.5 * widest)
            self.floor = FloorTexture(self._paint(self.track.line_width), self._band.origin,
                                      config.floor_resolution)
            self._levels = (float(LINE_GREY), float(FLOOR_GREY))
        else:
            self._band = None
            self.floor = FloorTexture(own.image, tuple(own.origin), own.resolution)
            # A sample of the pixels is enough for the two typical shades.
            sample = own.line_mask[::7, ::7]
            grey = own.image[::7, ::7]
            self._levels = (float(np.median(grey[sample])), float(np.median(grey[~sample])))
        # PyBullet reads the floor's mesh and texture files while they load, so they live only
        # as long as that: a simulator killed later leaves no files behind.
        with tempfile.TemporaryDirectory(prefix='fwmr_sim_') as work_dir:
            floor_body = client.createMultiBody(
                baseMass=0.0,
                baseCollisionShapeIndex=client.createCollisionShape(pybullet.GEOM_PLANE),
                baseVisualShapeIndex=floor_visual_shape(client, self.floor, work_dir))
            self._renderer = make_renderer(config.renderer, client, self.camera, self.floor,
                                           floor_body, work_dir)
        client.changeDynamics(floor_body, -1, lateralFriction=robot.FLOOR_FRICTION)
        self._robot = robot.SkidSteerRobot(client)
        self._body: robot.BodyState | None = None
        self._camera_pose: CameraPose | None = None
        for _ in range(round(SETTLE_TIME * config.physics_rate)):
            client.stepSimulation()
        self._rest_state = client.saveState()

    def reset(self, seed: Optional[int] = None, random_start: bool = False,
              pose: Optional[Tuple[float, float, float]] = None,
              before_join: bool = False) -> None:
        """
        Start a new episode at ``track.start``, at a random pose on the line, or at ``pose``.

        ``seed`` re-seeds this instance's generator first (otherwise it continues). A random
        start takes a uniform arc length on the track, then a lateral offset and a heading error
        uniform within ``start_lateral_noise`` and ``start_yaw_noise``. ``before_join``, on a
        track with a join (``Track.join_s``), starts on the centreline a uniform
        ``JOIN_START_RANGE`` before it instead (elsewhere it is ignored). ``pose`` (x, y, yaw),
        when given, is used as it is. The robot starts at rest, sim time 0, progress 0; the
        parts of the world that ``randomize_*`` switch on are drawn anew.
        """
        if seed is not None:
            self._seed(seed)
        join_s = self.track.join_s if before_join and pose is None else None
        if pose is not None:
            x, y, yaw = pose
        elif join_s is not None:
            x, y, yaw = self.track.pose_at(join_s - self._rng.uniform(*JOIN_START_RANGE))
        elif random_start:
            x, y, yaw = self.track.pose_at(self._rng.uniform(0.0, self.track.length))
            offset = self._rng.uniform(-1.0, 1.0) * self.config.start_lateral_noise
            x, y = x - offset * math.sin(yaw), y + offset * math.cos(yaw)
            yaw += self._rng.uniform(-1.0, 1.0) * self.config.start_yaw_noise
        else:
            x, y, yaw = self.track.start
        self._randomize_world()
        self._client.restoreState(self._rest_state)
        self._robot.place(float(x), float(y), math.atan2(math.sin(yaw), math.cos(yaw)))
        self._moved()
        self._steps = 0
        self._progress_m = 0.0
        self._last_arc_length = self.track.progress(float(x), float(y))

    def _paint(self, line_width: float) -> np.ndarray:
        return self._band.paint(line_width, FLOOR_GREY, LINE_GREY, antialias=True)

    def _randomize_world(self) -> None:
        """Draw this episode's floor, lighting, camera pose and wheel slip (the parts on)."""
        config, rng = self.config, self._world_rng
        if config.randomizes_floor:
            image = self.floor.image
            if config.randomize_line_width and self._band is not None:
                image = self._paint(rng.uniform(*floor_appearance.LINE_WIDTH_RANGE))
            if config.randomize_floor:
                image = floor_appearance.add_texture(
                    floor_appearance.shade_floor(image, self._levels, rng),
                    self.floor.resolution, rng)
            self._renderer.set_floor(FloorTexture(image, self.floor.origin,
                                                  self.floor.resolution))
        if config.randomize_lighting:
            self._lighting = floor_appearance.lighting_gain(self.camera.width,
                                                            self.camera.height, rng)
        if config.randomize_camera:
            nominal = self._nominal_camera
            lowest = self.camera.vertical_fov / 2.0 + MIN_TOP_ROW_DEPRESSION
            self.camera = replace(
                nominal,
                mount_height=nominal.mount_height + rng.uniform(-1.0, 1.0) * CAMERA_HEIGHT_JITTER,
                tilt=max(lowest, nominal.tilt + rng.uniform(-1.0, 1.0) * CAMERA_TILT_JITTER))
        if config.randomize_motion:
            self._wheel_gains = 1.0 + rng.uniform(-WHEEL_SLIP, WHEEL_SLIP, 2)

    def step(self, linear_x: float, angular_z: float) -> None:
        """
        Drive with a body Twist (m/s, rad/s) for one control period.

        Raises ``ValueError`` for NaN or infinite values (nothing moves); clips finite values to
        ``max_linear_speed`` / ``max_angular_speed``.
        """
        linear_x, angular_z = robot.validate_command(
            linear_x, angular_z, self.config.max_linear_speed, self.config.max_angular_speed)
        wheels = np.array(robot.wheel_speeds(linear_x, angular_z))
        if self.config.randomize_motion:
            wheels *= self._wheel_gains * (1.0 + self._world_rng.normal(0.0, COMMAND_NOISE, 2))
        self._robot.command_wheels(float(wheels[0]), float(wheels[1]))
        for _ in range(self.config.substeps):
            self._client.stepSimulation()
        self._moved()
        self._steps += 1
        x, y, _ = self.pose
        arc_length = self.track.progress(x, y)
        advance = arc_length - self._last_arc_length
        if self.track.closed:
            advance = (advance + self.track.length / 2.0) % self.track.length \
                - self.track.length / 2.0
        self._progress_m += advance
        self._last_arc_length = arc_length

    def render(self) -> np.ndarray:
        """Return the camera image at the current pose, (H, W, 3) rgb uint8."""
        frame = self._renderer.render(self.camera_pose())
        if self._lighting is not None:
            return floor_appearance.apply_lighting(frame, self._lighting)
        return frame

    def camera_pose(self) -> CameraPose:
        """Return the camera's optical frame in the world."""
        if self._camera_pose is None:
            state = self.body_state()
            self._camera_pose = self.camera.pose_in_world(state.position, state.rotation)
        return self._camera_pose

    def body_state(self) -> robot.BodyState:
        """Return the true pose and body-frame velocity of ``base_link``."""
        # Read once per step: pose, render and ground truth all need it.
        if self._body is None:
            self._body = self._robot.state()
        return self._body

    def _moved(self) -> None:
        """Forget the robot state read for the previous pose."""
        self._body = None
        self._camera_pose = None

    @property
    def pose(self) -> Tuple[float, float, float]:
        """Return ``base_link``'s planar world pose: x and y in metres, yaw in radians."""
        state = self.body_state()
        return float(state.position[0]), float(state.position[1]), state.yaw

    @property
    def sim_time(self) -> float:
        """Return the simulated seconds since the reset."""
        return self._steps * self.config.control_period

    @property
    def steps(self) -> int:
        """Return the number of control steps since the reset."""
        return self._steps

    def ground_truth(self) -> GroundTruth:
        """Return the true cross-track error and progress at the current pose."""
        state = self.body_state()
        footprint = self.camera.footprint_centre(self.camera_pose())
        lap_fraction = self._progress_m / self.track.length
        return GroundTruth(
            cross_track_m=float(self.track.cross_track_error(*footprint, yaw=state.yaw)),
            progress_m=self._progress_m, laps=max(0, math.floor(lap_fraction)),
            lap_fraction=lap_fraction)

    def close(self) -> None:
        """Shut the physics server down."""
        if self._client is not None:
            self._client.disconnect()
            self._client = None

    def __enter__(self) -> 'FwmrSimulation':
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
