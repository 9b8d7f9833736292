"""
The classical visual-servoing (VNS) baseline the paper compares the DQN with.

The paper's reference [33] servoes on image moments: the line's centroid ``m10 / m00`` in the
thresholded frame is the setpoint and the image centre the feedback (``perception`` computes the
centroid of the line component it finds, ``LineMeasurement.centroid_x``). ``feature='rect'``
servoes on the paper's rectangle-centre error instead.

Discrete rule (the DQN's three actions, ``actions.PAPER_ACTIONS``): error within
``+-dead_band_px`` -> forward; line right of the centre (error > 0) -> turn right in place;
left -> turn left in place.

Continuous variant: ``angular_z = -gain * error`` (clipped to ``+-angular_speed``) and
``linear_x = linear_speed * max(0, 1 - |error| / slowdown_px)``, so the robot slows into
corners instead of overshooting them.

Defaults chosen by measurement (one lap of each built-in track in the in-process
``line_error_monitor.task.LineFollowingTask``, RMSE of the paper's rectangle error): dead band
20 px laps every track at 29-43 px, 80 px at 78-84 px (the lead's prototype: 34-38 and 74-84 px
on unseen tracks); continuous ``gain`` 0.02 rad/s per px with ``slowdown_px`` 120 laps at
22-43 px, against 51-74 px for gain 0.004 with 240 px.

Lost line (``search_lost_line``, on by default): a classical search, turning in place toward the
side the line turns to (before any sighting, left) until the line is back. That side is where
the rectangle covering the line (the paper's setpoint, ``error_px``) last leaned by more than
``SEARCH_SIDE_PX`` (80 px), whatever error the controller servoes on: as in the paper's Figure
6, the rectangle grows toward a corner before the robot gets there.
Off, the robot stands still once the line is lost (the line is declared lost: the evaluation's
or the trainer's lost patience then ends the episode).

Why the rectangle, not the servo error: at an acute join (a curve meeting a straight at 100-155
degrees) the new leg leaves the view at its apex about 13 cm ahead, and the line is gone for
30-40 frames of turning. Servoing on the image moment keeps the centroid of the V the two legs
draw near the centre, so the incoming leg is right of it and the last error outside a 10 px
dead band said "right" for a join turning left: the search turned away from the new leg,
found the line the robot came along and followed it backwards. The rectangle, which spans both
legs, leans toward the new one. How far it must lean, measured on ten teardrops (``acute:0`` to
``acute:4``, both ways, from the start pose, 2,500 steps): 80 px lapped all ten with dead bands
of 10, 20 and 40 px; 40 px ten with 10 px but 8 with 20 px; 60 px ten with 20 px but 6 with
40 px; 120 px 6 with 40 px. On the suite's four acute joins (in process,
``line_error_monitor.evaluation.evaluate``, one lap, 3,000 steps, 60 frames of lost patience)
80 px laps all four with each dead band, and a threshold of the dead band itself (10 px) three.

On the report's generalization suite (``report --suite generalization``, 24 unseen tracks, 60
frames of lost patience) dead bands of 10, 20 and 40 px each lap all 24 tracks, the four acute
joins among them, at a median RMSE of 33.9, 41.0 and 53.9 px (worst 51.9, 52.5 and 62.7 px,
median lap 84 s; 2026-12-22). With the servo error's side they lapped 20, all but the acute
joins, at 33.9, 41.0 and 54.2 px.
"""

import math
from typing import Dict, Optional, Tuple

from line_camera.perception import LineMeasurement
from line_follow_contract.actions import PAPER_ACTIONS

LEFT, FORWARD, RIGHT = 0, 1, 2
FEATURES = ('moment', 'rect')
# The lean of the line's rectangle that tells the search side (measured: the module docstring).
SEARCH_SIDE_PX = 80.0


class VnsController:
    """
    Image-moment visual servoing; also the evaluation-plugin controller (``reset``, ``act``).

    Speeds in m/s and rad/s, errors in px of a 480-px-wide frame, ``gain`` in rad/s per px.
    """

    def __init__(self, dead_band_px: float = 20.0, continuous: bool = False,
                 feature: str = 'moment', linear_speed: float = PAPER_ACTIONS[FORWARD].linear_x,
                 angular_speed: float = PAPER_ACTIONS[LEFT].angular_z, gain: float = 0.02,
                 slowdown_px: float = 120.0, search_lost_line: bool = True):
        if feature not in FEATURES:
            raise ValueError(f'feature must be one of {FEATURES}, got {feature!r}')
        for name, value in (('dead_band_px', dead_band_px), ('linear_speed', linear_speed),
                            ('angular_speed', angular_speed), ('gain', gain)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0, got {value}')
        if not (math.isfinite(slowdown_px) and slowdown_px > 0.0):
            raise ValueError(f'slowdown_px must be finite and > 0, got {slowdown_px}')
        self.dead_band_px = dead_band_px
        self.continuous = continuous
        self.feature = feature
        self.linear_speed = linear_speed
        self.angular_speed = angular_speed
        self.gain = gain
        self.slowdown_px = slowdown_px
        self.search_lost_line = bool(search_lost_line)
        self._last_side = LEFT

    def reset(self) -> None:
        """Forget where the line was last seen (start of an episode)."""
        self._last_side = LEFT

    def error_of(self, measurement: LineMeasurement) -> float:
        """Return the error this controller servoes on (NaN when the line is lost)."""
        if not measurement.seen:
            return math.nan
        if self.feature == 'moment':
            return measurement.centroid_error_px
        return measurement.error_px

    def observe_rectangle(self, rect_error_px: float) -> None:
        """Remember the side the line turns to from its rectangle's error (NaN: lost, ignored)."""
        if math.isfinite(rect_error_px) and abs(rect_error_px) > SEARCH_SIDE_PX:
            self._last_side = RIGHT if rect_error_px > 0.0 else LEFT

    def decide_error(self, error_px: float) -> Optional[int]:
        """
        Return the discrete action (index into PAPER_ACTIONS) for an error; NaN = lost.

        A lost line gives the search turn toward the side :meth:`observe_rectangle` last
        noted, or None (stand still) when the search is off.
        """
        if not math.isfinite(error_px):
            return self._last_side if self.search_lost_line else None
        if abs(error_px) <= self.dead_band_px:
            return FORWARD
        return RIGHT if error_px > 0.0 else LEFT

    def command_error(self, error_px: float) -> Tuple[float, float]:
        """Return ``(linear_x, angular_z)`` for an error (NaN = lost)."""
        action = self.decide_error(error_px)
        if not self.continuous or not math.isfinite(error_px):
            return self._scaled(action)
        angular_z = max(-self.angular_speed, min(self.angular_speed, -self.gain * error_px))
        linear_x = self.linear_speed * max(0.0, 1.0 - abs(error_px) / self.slowdown_px)
        return linear_x, angular_z

    def decide(self, measurement: LineMeasurement) -> Optional[int]:
        """Return the discrete action (index into PAPER_ACTIONS) for a measurement."""
        self.observe_rectangle(measurement.error_px)
        return self.decide_error(self.error_of(measurement))

    def command(self, measurement: LineMeasurement) -> Tuple[float, float]:
        """Return ``(linear_x, angular_z)`` for a measurement."""
        self.observe_rectangle(measurement.error_px)
        return self.command_error(self.error_of(measurement))

    def act(self, observation) -> Tuple[float, float]:
        """Evaluation-plugin protocol: command for ``observation.measurement``."""
        return self.command(observation.measurement)

    def _scaled(self, action: Optional[int]) -> Tuple[float, float]:
        """Return a discrete action's Twist at this controller's speeds (None: stand still)."""
        if action is None:
            return 0.0, 0.0
        if action == FORWARD:
            return self.linear_speed, 0.0
        return 0.0, self.angular_speed if action == LEFT else -self.angular_speed


def _flag(text: str) -> bool:
    """Parse a plugin option's true/false (the report passes every option as a string)."""
    value = text.strip().lower()
    if value not in ('true', 'false', '1', '0'):
        raise ValueError(f'{text!r} is not true or false')
    return value in ('true', '1')


OPTION_TYPES: Dict[str, type] = {'dead_band_px': float, 'feature': str, 'linear_speed': float,
                                 'angular_speed': float, 'gain': float, 'slowdown_px': float,
                                 'search_lost_line': _flag}


def _from_options(continuous: bool, options: Dict[str, str]) -> VnsController:
    unknown = sorted(set(options) - set(OPTION_TYPES))
    if unknown:
        raise ValueError(f'unknown VNS option(s) {", ".join(unknown)}; '
                         f'known: {", ".join(OPTION_TYPES)}')
    values = {}
    for name, text in options.items():
        try:
            values[name] = OPTION_TYPES[name](text)
        except ValueError:
            raise ValueError(f'VNS option {name}={text!r} is not a '
                             f"{'flag' if name == 'search_lost_line' else 'number'}") from None
    return VnsController(continuous=continuous, **values)


def vns(**options: str) -> VnsController:
    """Return the discrete three-action controller (evaluation plugin ``vns``)."""
    return _from_options(False, options)


def vns_continuous(**options: str) -> VnsController:
    """Return the proportional controller (evaluation plugin ``vns_continuous``)."""
    return _from_options(True, options)
