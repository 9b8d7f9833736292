"""
Message YAML/CSV, filling messages from YAML and the ``hz`` statistics, without DDS.

The exact YAML of the reference messages is checked end to end in ``test_ros2cli_graph.py``;
here are the options and field kinds the reference graph does not show.
"""

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, Twist
from nav_msgs.msg import Odometry
import numpy
import pytest
from ros2cli_compat.api.convert import message_to_csv, message_to_dict, message_to_yaml
from ros2cli_compat.api.doctor import Report
from ros2cli_compat.api.options import compile_filter
from ros2cli_compat.api.parameters import parameters_as_dict, parameters_from_file
from ros2cli_compat.api.set_message import FieldError, fill_message_from_yaml
from ros2cli_compat.api.set_message import set_message_fields
from ros2cli_compat.verb.topic_bw import BandwidthMeter
from ros2cli_compat.verb.topic_delay import DelayMeter
from ros2cli_compat.verb.topic_hz import RateMeter
from ros2cli_support import load_reference
from sensor_msgs.msg import Image
from std_msgs.msg import Empty, Float64, String
import yaml


def twist(linear_x: float, angular_z: float) -> Twist:
    message = Twist()
    message.linear.x = linear_x
    message.angular.z = angular_z
    return message


def diagnostics() -> DiagnosticArray:
    status = DiagnosticStatus(level=DiagnosticStatus.WARN, name='monitor', message='drift',
                              values=[KeyValue(key='rmse_px', value='41.2')])
    return DiagnosticArray(status=[status])


def test_yaml_of_a_reference_message_matches_ros2cli():
    reference = load_reference('echo_twist')
    assert message_to_yaml(twist(0.2, -0.5)) + '---\n' == reference.output


def test_long_sequences_are_cut_after_truncate_length_with_a_marker():
    image = Image(data=bytes(range(10)))
    text = message_to_yaml(image, truncate_length=3)
    assert text.endswith("data:\n- 0\n- 1\n- 2\n- '...'\n")
    assert message_to_yaml(image, truncate_length=10).endswith('- 8\n- 9\n')
    assert message_to_yaml(String(data='abcdef'), truncate_length=4) == 'data: abcd...\n'


def test_no_arr_and_no_str_summarise_fields():
    text = message_to_yaml(Image(encoding='mono8', data=bytes(7)), no_arr=True, no_str=True)
    assert "encoding: '<string length: <5>>'\n" in text
    assert "data: '<sequence type: uint8, length: 7>'\n" in text
    odometry = message_to_yaml(Odometry(), no_arr=True)
    assert "  covariance: '<array type: double[36]>'\n" in odometry
    nested = message_to_yaml(diagnostics(), no_arr=True)
    assert "status: '<sequence type: diagnostic_msgs/msg/DiagnosticStatus, length: 1>'" in nested


def test_flow_style_inlines_sequences_only():
    text = message_to_yaml(Image(height=1, data=bytes([7, 8])), flow_style=True)
    assert text.startswith('header:\n  stamp:\n    sec: 0\n')
    assert '\ndata: [7, 8]\n' in text
    assert message_to_yaml(diagnostics(), flow_style=True).startswith(
        "header:\n  stamp:\n    sec: 0\n    nanosec: 0\n  frame_id: ''\nstatus: [{level: ")


def test_byte_fields_numpy_arrays_and_special_numbers_become_plain_yaml():
    assert message_to_yaml(diagnostics()).startswith(
        "header:\n  stamp:\n    sec: 0\n    nanosec: 0\n  frame_id: ''\nstatus:\n"
        '- level: "\\x01"\n  name: monitor\n')
    covariance = message_to_dict(Odometry())['pose']['covariance']
    assert covariance == [0.0] * 36 and all(type(value) is float for value in covariance)
    assert message_to_yaml(Float64(data=math.inf)) == 'data: .inf\n'
    assert message_to_yaml(Float64(data=math.nan)) == 'data: .nan\n'
    assert message_to_yaml(Empty()) == '{}\n'


def test_csv_joins_every_field_recursively():
    assert message_to_csv(twist(0.2, -0.5)) == '0.2,0.0,0.0,0.0,0.0,-0.5'
    assert message_to_csv(Image(encoding='rgb8', data=bytes(range(5))), truncate_length=2) \
        == '0,0,,0,0,rg...,0,0,0,1,...'


@pytest.mark.parametrize('message', [
    twist(0.2, -0.5), diagnostics(), Image(height=2, width=1, encoding='mono8', step=1,
                                           data=bytes([3, 250])),
    PointStamped()])
def test_the_yaml_of_a_message_fills_an_equal_message(message):
    copy = type(message)()
    set_message_fields(copy, yaml.safe_load(message_to_yaml(message)))
    assert copy == message


def test_yaml_values_fill_nested_fields_and_keep_the_rest():
    message = Twist()
    fill_message_from_yaml(message, '{linear: {x: 1}, angular: {z: -0.5}}')
    assert message == twist(1.0, -0.5)
    odometry = Odometry()
    fill_message_from_yaml(odometry, '{pose: {covariance: [%s]}}' % ', '.join(['1'] * 36))
    assert numpy.array_equal(odometry.pose.covariance, numpy.ones(36))


@pytest.mark.parametrize('values, reason', [
    ('{linear: {w: 1}}', "Failed to populate field: Vector3 has no field 'linear.w'"),
    ('{linear: {x: fast}}', "Failed to populate field: 'linear.x': could not convert"),
    ('{linear: 3}', "Failed to populate field: 'linear' expects a dictionary of fields"),
    ('[1, 2]', 'The passed value needs to be a dictionary in YAML format'),
    ('{linear: {x: [}', 'The passed value is not valid YAML'),
])
def test_values_that_do_not_fit_are_explained(values, reason):
    with pytest.raises(RuntimeError) as error:
        fill_message_from_yaml(Twist(), values)
    assert str(error.value).startswith(reason)


def test_out_of_range_values_name_the_field():
    with pytest.raises(FieldError, match="'data'"):
        set_message_fields(Image(), {'data': [1, 300]})
    with pytest.raises(FieldError, match=r"'status\[0\]\.level'"):
        set_message_fields(DiagnosticArray(), {'status': [{'level': 300}]})


def reports_of(stamps_ns, window_size=100):
    """Feed a rate meter message arrival times; return what it reported after each."""
    meter = RateMeter(window_size)
    reports = []
    for stamp in stamps_ns:
        meter.add(stamp)
        reports.append(meter.report())
    return reports


def test_rate_is_reported_once_per_second_of_messages():
    reports = reports_of([100_000_000 * i for i in range(1, 32)])
    printed = [index for index, report in enumerate(reports) if report]
    assert printed == [11, 21]
    assert str(reports[11]) == ('average rate: 10.000\n'
                                '\tmin: 0.100s max: 0.100s std dev: 0.00000s window: 11')


def test_rate_window_rolls_and_statistics_follow_the_intervals():
    stamps = [10**9]
    for index in range(40):
        stamps.append(stamps[-1] + (50_000_000 if index % 2 else 150_000_000))
    last = [report for report in reports_of(stamps, window_size=10) if report][-1]
    assert last.window == 10
    assert last.rate_hz == pytest.approx(10.0)
    assert (last.min_s, last.max_s, last.std_dev_s) == pytest.approx((0.05, 0.15, 0.05))


def test_rate_counting_restarts_when_time_goes_back():
    meter = RateMeter()
    for stamp in (10**9, 2 * 10**9, 3 * 10**9):
        assert meter.add(stamp) is None
    assert meter.add(10**9) == 'time has reset, resetting counters'
    assert len(meter.intervals_ns) == 0
    assert meter.add(2 * 10**9) is None and len(meter.intervals_ns) == 1


def test_filter_expressions_see_the_message_as_m():
    is_fast = compile_filter('m.linear.x > 0.1')
    assert is_fast(twist(0.2, 0.0)) and not is_fast(twist(0.05, 0.0))
    assert compile_filter(None) is None
    with pytest.raises(RuntimeError, match="Invalid filter expression 'm.linear.x >'"):
        compile_filter('m.linear.x >')
    with pytest.raises(RuntimeError, match='failed: AttributeError'):
        compile_filter('m.speed > 0')(twist(0.2, 0.0))


@pytest.mark.parametrize('size, shown', [
    (50, '500 B/s from 3 messages\n\tMessage size mean: 50 B min: 50 B max: 50 B'),
    (5_000, '50.00 KB/s from 3 messages\n\tMessage size mean: 5.00 KB min: 5.00 KB max: 5.00 KB'),
    (518_444, '5.18 MB/s from 3 messages\n\tMessage size mean: 0.52 MB min: 0.52 MB '
              'max: 0.52 MB')])
def test_bandwidth_picks_one_unit_for_the_rate_and_the_sizes(size, shown):
    meter = BandwidthMeter()
    for arrival_s in (10.0, 10.1, 10.2):
        meter.add(arrival_s, size)
    assert meter.report(10.3) == shown


def test_bandwidth_needs_two_messages_and_keeps_the_window():
    meter = BandwidthMeter(window_size=2)
    meter.add(1.0, 10)
    assert meter.report(2.0) is None
    for arrival_s, size in ((1.5, 20), (2.0, 30)):
        meter.add(arrival_s, size)
    assert meter.report(2.5).endswith('mean: 25 B min: 20 B max: 30 B')


def test_delay_starts_counting_at_the_second_message_and_notes_stale_windows():
    meter = DelayMeter()
    meter.add(10_000_000_000, 9_000_000_000)
    assert meter.report() is None
    meter.add(10_100_000_000, 10_000_000_000)
    meter.add(10_200_000_000, 10_000_000_000)
    assert meter.report() == ('average delay: 0.150\n\tmin: 0.100s max: 0.200s '
                              'std dev: 0.05000s window: 2')
    assert meter.report() == 'no new messages'
    assert meter.add(0, 0) == 'time has reset, resetting counters'


def test_parameter_values_nest_by_their_dotted_names():
    from rclpy.parameter import Parameter

    values = [Parameter(name, value=value).get_parameter_value()
              for name, value in (('a.b', 1), ('a.c', [1.5]), ('d', 'x'))]
    assert parameters_as_dict(['a.b', 'a.c', 'd'], values) == {'a': {'b': 1, 'c': [1.5]}, 'd': 'x'}


def test_a_parameter_file_gives_the_node_its_section_and_optionally_the_wildcard(tmp_path):
    path = tmp_path / 'params.yaml'
    path.write_text('/**:\n  ros__parameters:\n    shared: 1\n    own: 0\n'
                    'probe:\n  ros__parameters:\n    own: 2\n    group:\n      x: 0.5\n'
                    '/other:\n  ros__parameters:\n    own: 3\n')

    def read(use_wildcard):
        return {parameter.name: parameter.value for parameter in
                parameters_from_file(str(path), '/probe', use_wildcard)}
    plain, wildcard = read(False), read(True)
    assert sorted(plain) == ['group.x', 'own'] and plain['own'].integer_value == 2
    assert sorted(wildcard) == ['group.x', 'own', 'shared']
    assert wildcard['own'].integer_value == 2, "the node's own value wins over /**"
    with pytest.raises(RuntimeError, match='does not contain parameters for /absent'):
        parameters_from_file(str(path), '/absent', False)


def test_doctor_sections_pad_item_names_as_ros2doctor():
    short = Report('TOPIC LIST', [('topic', 'none')])
    assert str(short) == '\n   TOPIC LIST\ntopic   : none'
    long = Report('RMW MIDDLEWARE', [('middleware name', 'rmw_fastrtps_cpp'), ('x', 1)])
    assert str(long) == ('\n   RMW MIDDLEWARE\nmiddleware name    : rmw_fastrtps_cpp\n'
                         'x                  : 1')
