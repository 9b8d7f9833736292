"""The VNS baseline's decision rule, its continuous variant and its plugin factories."""

from importlib.metadata import entry_points
import math

from line_camera.perception import LineMeasurement
from line_camera.vns import FORWARD, LEFT, RIGHT, vns, vns_continuous, VnsController
from line_follow_contract.actions import PAPER_ACTIONS
import pytest

LOST = LineMeasurement(False, math.nan, math.nan, 240.0, None)


def seen(error_px: float, centroid_error_px: float = None) -> LineMeasurement:
    """Return a measurement of a line ``error_px`` right of the centre."""
    if centroid_error_px is None:
        centroid_error_px = error_px
    return LineMeasurement(True, error_px, 240.0 + error_px, 240.0, (0, 0, 1, 1),
                           240.0 + centroid_error_px)


@pytest.mark.parametrize('error, action', [(0.0, FORWARD), (20.0, FORWARD), (-20.0, FORWARD),
                                           (20.5, RIGHT), (150.0, RIGHT), (-20.5, LEFT),
                                           (-240.0, LEFT)])
def test_dead_band_rule(error, action):
    assert VnsController(dead_band_px=20.0).decide(seen(error)) == action


def test_commands_are_the_paper_actions():
    controller = VnsController()
    for error, action in ((0.0, FORWARD), (100.0, RIGHT), (-100.0, LEFT)):
        expected = PAPER_ACTIONS[action]
        assert controller.command(seen(error)) == (expected.linear_x, expected.angular_z)


def test_right_of_centre_turns_right_rep103():
    linear_x, angular_z = VnsController().command(seen(80.0))
    assert linear_x == 0.0 and angular_z < 0.0


def test_servoes_on_the_image_moment_by_default_and_on_the_rectangle_on_request():
    # The rectangle says right, the centroid says centred.
    measurement = seen(90.0, centroid_error_px=5.0)
    assert VnsController().decide(measurement) == FORWARD
    assert VnsController(feature='rect').decide(measurement) == RIGHT


def test_lost_line_turns_toward_where_it_was_last_seen():
    controller = VnsController()
    assert controller.decide(LOST) == LEFT  # never seen: search left
    controller.decide(seen(120.0))
    assert controller.decide(LOST) == RIGHT
    assert controller.decide(seen(5.0)) == FORWARD
    assert controller.decide(LOST) == RIGHT  # a small error says nothing of the side
    controller.decide(seen(-100.0))
    assert controller.decide(LOST) == LEFT
    controller.decide(seen(100.0))
    controller.reset()
    assert controller.decide(LOST) == LEFT


def test_the_search_side_is_where_the_rectangle_leaned_past_80_px():
    # At an acute join the rectangle leans toward the new leg while the servo error points away.
    controller = VnsController(dead_band_px=20.0)
    assert controller.decide(seen(-90.0, centroid_error_px=30.0)) == RIGHT
    assert controller.decide(LOST) == LEFT
    controller.decide(seen(79.0, centroid_error_px=-30.0))  # a lean within 80 px says nothing
    assert controller.decide(LOST) == LEFT
    controller.decide(seen(81.0, centroid_error_px=0.0))
    assert controller.decide(LOST) == RIGHT


def test_search_off_stands_still_on_a_lost_line_and_servoes_as_before():
    for continuous in (False, True):
        controller = VnsController(continuous=continuous, search_lost_line=False)
        controller.command(seen(120.0))
        assert controller.decide(LOST) is None
        assert controller.command(LOST) == (0.0, 0.0)
        assert controller.command(seen(-120.0)) == (0.0, 0.5)


def test_search_turns_back_onto_a_line_that_left_the_view_in_a_sharp_turn():
    # Feed the controller a left turn sharper than the camera can follow: the line drifts to the
    # left edge and out of the view; the search must keep turning left until it is back.
    controller = VnsController()
    for error in (-10.0, -40.0, -90.0, -200.0):
        controller.command(seen(error))
    searching = [controller.command(LOST) for _ in range(20)]
    assert set(searching) == {(0.0, 0.5)}
    assert controller.command(seen(-30.0)) == (0.0, 0.5)
    assert controller.command(seen(0.0)) == (0.2, 0.0)


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_errors_count_as_lost(bad):
    controller = VnsController()
    controller.observe_rectangle(90.0)
    controller.observe_rectangle(bad)
    assert controller.decide_error(bad) == RIGHT
    assert controller.command_error(bad) == (0.0, -0.5)


def test_continuous_variant_is_proportional_and_limited():
    controller = VnsController(continuous=True, gain=0.01, linear_speed=0.2,
                               angular_speed=0.5, slowdown_px=100.0)
    assert controller.command(seen(0.0)) == (0.2, 0.0)
    linear_x, angular_z = controller.command(seen(30.0))
    assert angular_z == pytest.approx(-0.3) and linear_x == pytest.approx(0.2 * 0.7)
    linear_x, angular_z = controller.command(seen(-20.0))
    assert angular_z == pytest.approx(0.2) and linear_x == pytest.approx(0.2 * 0.8)
    assert controller.command(seen(400.0)) == (0.0, -0.5)
    assert controller.command(seen(-1e12)) == (0.0, 0.5)
    assert controller.command(LOST) == (0.0, 0.5)  # last seen left: search left


def test_speeds_scale_the_discrete_actions():
    controller = VnsController(linear_speed=0.1, angular_speed=0.3)
    assert controller.command(seen(0.0)) == (0.1, 0.0)
    assert controller.command(seen(-90.0)) == (0.0, 0.3)


@pytest.mark.parametrize('settings', [{'feature': 'area'}, {'dead_band_px': -1.0},
                                      {'gain': math.nan}, {'slowdown_px': 0.0},
                                      {'linear_speed': math.inf}])
def test_bad_settings_are_rejected(settings):
    with pytest.raises(ValueError, match=next(iter(settings))):
        VnsController(**settings)


class ObservationLike:
    """The part of ``line_error_monitor.task.Observation`` the protocol uses (no import)."""

    def __init__(self, measurement):
        self.measurement = measurement


def test_plugins_are_registered_and_follow_the_controller_protocol():
    plugins = {entry.name: entry for entry in
               entry_points(group='line_error_monitor.controllers')}
    assert plugins['vns'].load() is vns
    assert plugins['vns_continuous'].load() is vns_continuous
    discrete = vns()
    discrete.reset()
    assert discrete.act(ObservationLike(seen(100.0))) == (0.0, -0.5)
    continuous = vns_continuous(gain='0.001', dead_band_px='5')
    linear_x, angular_z = continuous.act(ObservationLike(seen(100.0)))
    assert angular_z == pytest.approx(-0.1) and linear_x > 0.0


def test_plugin_options_are_checked():
    assert vns(feature='rect').feature == 'rect'
    with pytest.raises(ValueError, match='unknown VNS option.*speed'):
        vns(speed='1')
    with pytest.raises(ValueError, match='gain=.fast. is not a number'):
        vns_continuous(gain='fast')
    assert vns(search_lost_line='false').search_lost_line is False
    assert vns_continuous(search_lost_line='True').search_lost_line is True
    with pytest.raises(ValueError, match='search_lost_line=.maybe. is not a flag'):
        vns(search_lost_line='maybe')
