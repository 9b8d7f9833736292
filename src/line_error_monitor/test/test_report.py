"""The evaluation harness and the report CLI on small real runs (PyBullet, real perception)."""

import csv
import math
import textwrap

from line_error_monitor.evaluation import (evaluate, EvaluationError, load_controller,
                                           parse_controller_spec)
from line_error_monitor.report import main
from line_error_monitor.suite import SUITES, SuiteTrack
from matplotlib.image import imread
import pytest

# Controllers registered through a real entry point (a dist-info on sys.path), as a plugin
# package would: a proportional line follower, a robot that never moves, one that spins away
# from the line, and broken ones.
FAKE_CONTROLLERS = """
import math


class Follow:
    def __init__(self, speed='0.15', gain='0.006'):
        self.speed, self.gain = float(speed), float(gain)
        self.resets = 0

    def reset(self):
        self.resets += 1

    def act(self, observation):
        measurement = observation.measurement
        if not measurement.seen:
            return 0.0, 0.5
        return self.speed, -self.gain * measurement.error_px


class Fixed:
    def __init__(self, linear, angular):
        self.command = (linear, angular)

    def reset(self):
        pass

    def act(self, observation):
        return self.command


def follow(**options):
    return Follow(**options)


def parked(**options):
    return Fixed(0.0, 0.0)


def spin(**options):
    return Fixed(0.0, 2.0)


def nan(**options):
    return Fixed(math.nan, 0.0)


def broken(**options):
    raise RuntimeError('weights missing')
"""
ENTRY_POINTS = """
[line_error_monitor.controllers]
fake_follow = fake_line_controllers:follow
fake_parked = fake_line_controllers:parked
fake_spin = fake_line_controllers:spin
fake_nan = fake_line_controllers:nan
fake_broken = fake_line_controllers:broken
"""
EPISODES_CSV = """\
episode,total_steps,n_step,reward,average_reward,forward_share,progress_m,laps,terminated,\
truncated,epsilon,loss,wall_time_s
1,12,12,-3.5,-3.5,0.25,,,1,0,1.0,,0.5
2,40,28,4.0,0.25,0.5,0.6,0,1,0,0.9,0.12,1.1
3,100,60,20.5,7.0,0.7,1.9,0,0,1,0.8,0.08,2.0
"""


@pytest.fixture
def fake_plugins(tmp_path, monkeypatch):
    root = tmp_path / 'plugins'
    info = root / 'fake_line_controllers-1.0.dist-info'
    info.mkdir(parents=True)
    (info / 'METADATA').write_text('Metadata-Version: 2.1\nName: fake-line-controllers\n'
                                   'Version: 1.0\n')
    (info / 'entry_points.txt').write_text(ENTRY_POINTS)
    (root / 'fake_line_controllers.py').write_text(textwrap.dedent(FAKE_CONTROLLERS))
    monkeypatch.syspath_prepend(str(root))


def test_controller_specs():
    assert parse_controller_spec('vns') == ('vns', {})
    assert parse_controller_spec('dqn:checkpoint=runs/a:b.pt') == (
        'dqn', {'checkpoint': 'runs/a:b.pt'})
    assert parse_controller_spec('x:a=1, b = 2') == ('x', {'a': '1', 'b': '2'})
    for bad in ('', ':a=1', 'x:a'):
        with pytest.raises(EvaluationError):
            parse_controller_spec(bad)


def test_plugin_lookup_and_failures(fake_plugins):
    controller = load_controller('fake_follow:speed=0.1')
    assert controller.speed == 0.1
    with pytest.raises(EvaluationError, match="unknown controller 'nope'.*fake_follow"):
        load_controller('nope')
    with pytest.raises(EvaluationError, match='weights missing'):
        load_controller('fake_broken')
    with pytest.raises(EvaluationError, match='cannot be built'):
        load_controller('fake_follow:colour=red')


def test_follower_progresses_and_parked_robot_does_not(fake_plugins):
    from fwmr_sim.track_specs import resolve_track

    track = resolve_track('default')
    follower = load_controller('fake_follow')
    moving = evaluate(follower, track, seeds=(0, 1), steps=25, controller_name='follow')
    parked = evaluate(load_controller('fake_parked'), track, steps=25, controller_name='parked')
    assert follower.resets == 2
    assert [outcome.steps for outcome in moving.episodes] == [25, 25]
    assert len(moving.trace.error_px) == 50
    assert moving.summary['steps'] == 50
    # 25 steps of at most 0.15 m/s x 0.1 s per episode
    assert 0.5 < moving.summary['progress_m'] <= 2 * 25 * 0.015 + 0.05
    assert moving.summary['moving_share'] > 0.8
    assert moving.summary['lost_steps'] == 0
    assert parked.summary['progress_m'] == pytest.approx(0.0, abs=1e-3)
    assert parked.summary['moving_share'] == 0.0
    assert parked.episodes[0].ended == 'steps'
    # the parked robot's image error does not change: it is the start frame's, every step
    assert len(set(parked.trace.error_px)) == 1
    # same seeds, same run
    again = evaluate(load_controller('fake_follow'), track, seeds=(0, 1), steps=25)
    assert again.trace.error_px == moving.trace.error_px


def test_losing_the_line_ends_the_episode(fake_plugins):
    from fwmr_sim.track_specs import resolve_track

    result = evaluate(load_controller('fake_spin'), resolve_track('default'), steps=200,
                      lost_patience=3)
    assert result.lost_episodes == 1
    outcome = result.episodes[0]
    assert outcome.ended == 'lost' and outcome.steps < 200
    assert result.trace.seen[-3:] == [False] * 3
    assert result.summary['lost_steps'] >= 3


def test_non_finite_command_is_an_error(fake_plugins):
    from fwmr_sim.track_specs import resolve_track

    with pytest.raises(EvaluationError, match='non-finite'):
        evaluate(load_controller('fake_nan'), resolve_track('default'), steps=5)


def test_report_on_a_small_run(fake_plugins, tmp_path, capsys):
    log = tmp_path / 'episodes.csv'
    log.write_text(EPISODES_CSV)
    out = tmp_path / 'out'
    code = main(['--controller', 'fake_follow', '--controller', 'fake_parked',
                 '--track', 'default', '--track', 'seed:1001', '--steps', '20',
                 '--training-log', str(log), '--out', str(out)])
    assert code == 0, capsys.readouterr().err
    rows = list(csv.DictReader((out / 'results.csv').open()))
    assert [(row['track'], row['controller']) for row in rows] == [
        ('default', 'fake_follow'), ('default', 'fake_parked'),
        ('seed:1001', 'fake_follow'), ('seed:1001', 'fake_parked')]
    assert all(row['steps'] == '20' for row in rows)
    parked = rows[1]
    assert float(parked['progress_m']) == pytest.approx(0.0, abs=1e-3)
    assert float(rows[0]['mse_m2']) == pytest.approx(float(rows[0]['mse_px2']) / 3779.52 ** 2)

    # PNGs decode at the size each figure asks for (100 dpi)
    sizes = {path.name: imread(path).shape[:2] for path in out.glob('*.png')}
    assert sizes == {
        'fig10_error_00_default.png': (540, 1000), 'fig10_error_01_seed_1001.png': (540, 1000),
        'fig10_trajectory_00_default.png': (800, 800),
        'fig10_trajectory_01_seed_1001.png': (800, 800),
        'fig9_training.png': (780, 1000)}
    for path in out.glob('*.png'):
        assert imread(path)[..., :3].std() > 0.05, f'{path.name} is blank'

    report = (out / 'report.md').read_text()
    table4 = _table_after(report, "## Table 4 (the paper's metric): MSE in m^2")
    assert table4[0] == ['track', 'fake_follow', 'fake_parked']
    assert [line[0] for line in table4[2:]] == ['default', 'seed:1001']
    assert table4[2][1] == format(float(rows[0]['mse_m2']), '.3e')
    extended = _table_after(report, '## Extended results')
    header = extended[0]
    assert header[:4] == ['track', 'controller', 'progress m', 'laps']
    assert len(extended) == 2 + len(rows)
    for line, row in zip(extended[2:], rows):
        assert line[:2] == [row['track'], row['controller']]
        assert line[header.index('progress m')] == format(float(row['progress_m']), '.2f')
        assert line[header.index('steps')] == row['steps']
        assert line[header.index('RMSE px')] == _fmt(row['rmse_px'], '.1f')
    assert '3779.52' in report and 'mean((error_px / 3779.52) ** 2)' in report
    for png in sizes:
        assert f']({png})' in report


def test_report_suite_summarizes_each_controller_side_by_side(fake_plugins, tmp_path, capsys,
                                                              monkeypatch):
    # A three-track cut of the suite, each kind of entry once, on a small step budget.
    monkeypatch.setitem(SUITES, 'generalization', (
        SuiteTrack('shipped:bean_thin'),
        SuiteTrack('nosuchkind:1', randomize_floor=True, floor_seed=3,
                   fallback='reversed:shipped:zigzag'),
        SuiteTrack('seed:1001', line_width=0.012)))
    out = tmp_path / 'out'
    code = main(['--suite', 'generalization', '--controller', 'fake_follow', '--controller',
                 'fake_parked', '--steps', '15', '--out', str(out)])
    assert code == 0, capsys.readouterr().err
    rows = list(csv.DictReader((out / 'results.csv').open()))
    assert [row['track'] for row in rows[::2]] == [
        'bean_thin 1.5 cm', 'reversed:zigzag 2.5 cm rnd floor', 'seed:1001 1.2 cm']
    assert all(row['lap_time_s'] == 'nan' for row in rows)  # 15 steps lap nothing
    report = (out / 'report.md').read_text()
    assert 'lost patience (frames): 60' in report
    summary = _table_after(report, '## Suite `generalization`: 3 tracks never trained on')
    assert summary[0] == [
        'controller', 'completion (laps / tracks)', 'progress (mean share of a lap)',
        'lap time s (median of lapped)', 'RMSE px (median)', 'RMSE px (worst)',
        'within +-100 px (mean)', 'within +-100 px (worst)', 'cross-track MAE m (median)',
        'cross-track RMSE m (median)', 'median track', 'worst track']
    assert [line[0] for line in summary[2:]] == ['fake_follow', 'fake_parked']
    follow, parked = summary[2:]
    assert follow[1] == parked[1] == '0%' and follow[3] == 'n/a'
    assert follow[2] != '0%' and parked[2] == '0%'
    assert parked[-1].startswith(('bean_thin', 'reversed:zigzag', 'seed:1001'))
    assert 'nosuchkind:1 is not a known track kind here' in report
    assert imread(out / 'suite_outcomes.png')[..., :3].std() > 0.05
    assert '](suite_outcomes.png)' in report
    extended = _table_after(report, '## Extended results')
    assert {'cross-track MAE m', 'lap time s'} <= set(extended[0])


def test_report_default_training_log_is_optional(fake_plugins, tmp_path):
    out = tmp_path / 'out'
    assert main(['--controller', 'fake_parked', '--track', 'default', '--steps', '3',
                 '--out', str(out)]) == 0
    assert not (out / 'fig9_training.png').exists()
    assert 'Figure 9' not in (out / 'report.md').read_text()


@pytest.mark.parametrize('arguments, message', [
    (['--controller', 'nope'], "unknown controller 'nope'"),
    (['--controller', 'fake_broken'], 'weights missing'),
    (['--track', 'no_such_track'], "unknown track 'no_such_track'"),
    (['--track', 'missing.yaml'], 'missing.yaml'),
    (['--checkpoint', 'missing.pt'], 'checkpoint missing.pt does not exist'),
    (['--training-log', 'missing.csv'], 'cannot read training log missing.csv'),
    (['--steps', '0'], '--steps'),
    (['--steps', 'many'], "invalid int value: 'many'"),
    (['--suite', 'generalization', '--track', 'default'], '--suite drives its own tracks'),
    (['--suite', 'easy'], "invalid choice: 'easy'"),
])
def test_report_bad_inputs_give_one_error_line(fake_plugins, tmp_path, capsys, monkeypatch,
                                               arguments, message):
    monkeypatch.chdir(tmp_path)
    try:
        code = main(['--controller', 'fake_parked', '--steps', '2', '--out', 'out', *arguments])
    except SystemExit as exit_:  # argparse's own errors
        code = exit_.code
    error = capsys.readouterr().err.strip().splitlines()
    assert code == 1
    assert len(error) == 1 and message in error[0], error
    assert not (tmp_path / 'out' / 'report.md').exists()


def test_report_rejects_a_malformed_training_log(fake_plugins, tmp_path, capsys):
    log = tmp_path / 'episodes.csv'
    log.write_text('episode,reward\n1,2\n')
    assert main(['--controller', 'fake_parked', '--training-log', str(log),
                 '--out', str(tmp_path / 'out')]) == 1
    assert 'lacks column(s) n_step, average_reward' in capsys.readouterr().err


def _fmt(text: str, spec: str) -> str:
    value = float(text)
    return 'n/a' if math.isnan(value) else format(value, spec)


def _table_after(markdown: str, heading: str):
    """Return the cells of the first Markdown table after ``heading``."""
    after = markdown.split(heading, 1)[1].splitlines()
    start = after.index('', 1) + 1
    end = after.index('', start)
    return [[cell.strip() for cell in line.strip('|').split('|')] for line in after[start:end]]
