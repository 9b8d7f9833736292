"""Tests of fwmr_sim.track_yaml: map_server track files, untrusted ones included."""

import json
import math
from pathlib import Path
import struct
import subprocess
import sys
import time
import tracemalloc
import zlib

from ament_index_python.packages import get_package_share_directory
import cv2
from fwmr_sim.builtin_tracks import builtin_track
from fwmr_sim.track import TrackError
from fwmr_sim.track_specs import resolve_track
from fwmr_sim.track_yaml import load_track_yaml, save_track_yaml
import numpy as np
from PIL import Image
import pytest
import yaml


def hausdorff(first, second):
    """Symmetric Hausdorff distance between two tracks' centrelines."""
    _, there = first.nearest(second.centreline[:, 0], second.centreline[:, 1])
    _, back = second.nearest(first.centreline[:, 0], first.centreline[:, 1])
    return max(np.abs(there).max(), np.abs(back).max())


@pytest.mark.parametrize('spec, tolerance_cells', [
    ('seed:11', 1.0), ('slalom', 1.0), ('reversed:oval', 1.0),
    # Corners of zero radius come back rounded by about the line's half width.
    ('default', 2.5)])
def test_yaml_round_trip(tmp_path, spec, tolerance_cells):
    track = resolve_track(spec)
    resolution = 0.005
    path = save_track_yaml(track, tmp_path / 'track.yaml', resolution=resolution)
    raster, origin = track.rasterize(resolution)
    assert np.array_equal(np.asarray(Image.open(tmp_path / 'track.png')), raster)
    document = yaml.safe_load(path.read_text())
    assert document['origin'][:2] == pytest.approx(origin)
    loaded = load_track_yaml(path)
    assert loaded.name == 'track'
    assert loaded.start[:2] == pytest.approx(track.start[:2])
    assert math.remainder(loaded.start[2] - track.start[2], 2.0 * math.pi) == \
        pytest.approx(0.0, abs=1e-8)
    assert loaded.line_width == track.line_width
    assert loaded.length == pytest.approx(track.length, rel=0.01)
    assert hausdorff(track, loaded) <= tolerance_cells * resolution
    _, lateral = track.nearest(loaded.centreline[:, 0], loaded.centreline[:, 1])
    assert np.sqrt(np.mean(lateral ** 2)) < 0.5 * resolution
    # Same direction: arc length grows the same way on both.
    s_track = track.progress(*loaded.pose_at(1.0)[:2])
    assert s_track == pytest.approx(1.0, abs=0.02)


def test_loader_follows_map_server_semantics(tmp_path):
    track = builtin_track('slalom')
    path = save_track_yaml(track, tmp_path / 'plain.yaml', resolution=0.01)
    reference = load_track_yaml(path)
    grey = np.asarray(Image.open(tmp_path / 'plain.png'))
    document = yaml.safe_load(path.read_text())
    # A negated colour image (light line on dark floor) with no line_width given.
    Image.fromarray(np.repeat(255 - grey[..., None], 3, axis=2)).save(tmp_path / 'neg.png')
    negated = dict(document, image='neg.png', negate=1)
    del negated['line_width']
    (tmp_path / 'neg.yaml').write_text(yaml.safe_dump(negated))
    loaded = load_track_yaml(tmp_path / 'neg.yaml')
    assert np.array_equal(loaded.centreline, reference.centreline)
    assert loaded.line_width == pytest.approx(track.line_width, rel=0.25)
    # The same map turned a quarter turn in the file, with the origin yaw undoing it.
    Image.fromarray(np.rot90(grey)).save(tmp_path / 'turned.png')
    height = grey.shape[0]
    turned = dict(document, image='turned.png', origin=[
        document['origin'][0], document['origin'][1] + height * 0.01, -math.pi / 2.0])
    (tmp_path / 'turned.yaml').write_text(yaml.safe_dump(turned))
    turned_track = load_track_yaml(tmp_path / 'turned.yaml')
    assert hausdorff(turned_track, reference) < 0.01
    # Its floor is the file's image turned back onto the world's axes, pixel for pixel.
    assert np.array_equal(turned_track.floor.image, reference.floor.image)
    assert np.array_equal(turned_track.floor.line_mask, reference.floor.line_mask)
    assert turned_track.floor.origin == pytest.approx(reference.floor.origin, abs=1e-9)


def test_loader_ignores_specks(tmp_path):
    track = builtin_track('oval')
    path = save_track_yaml(track, tmp_path / 'oval.yaml', resolution=0.01)
    grey = np.array(Image.open(tmp_path / 'oval.png'))
    grey[20:24, 20:24] = 0
    Image.fromarray(grey).save(tmp_path / 'oval.png')
    assert hausdorff(load_track_yaml(path), track) < 0.01


def test_shipped_track_file_is_the_default():
    share = Path(get_package_share_directory('fwmr_sim'))
    shipped = load_track_yaml(share / 'tracks' / 'default.yaml')
    assert hausdorff(shipped, builtin_track('default')) < 2.5 * 0.005


def png_with_header(width, height):
    """Return a tiny PNG file whose IHDR claims ``width`` x ``height`` grey pixels."""
    def chunk(kind, data):
        return (struct.pack('>I', len(data)) + kind + data
                + struct.pack('>I', zlib.crc32(kind + data)))
    header = struct.pack('>IIBBBBB', width, height, 8, 0, 0, 0, 0)
    return (b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', header)
            + chunk(b'IDAT', zlib.compress(b'\x00' * 64)) + chunk(b'IEND', b''))


@pytest.fixture
def valid_map(tmp_path):
    """Write a valid oval track map; return (yaml path, its document, grey image)."""
    path = save_track_yaml(builtin_track('oval'), tmp_path / 'map.yaml', resolution=0.01)
    return path, yaml.safe_load(path.read_text()), np.asarray(Image.open(tmp_path / 'map.png'))


def rewrite(path, document=None, text=None):
    path.write_text(text if text is not None else yaml.safe_dump(document))


BAD_DOCUMENTS = [
    ({'image': 5}, 'image must be a file name'),
    ({'resolution': 'fine'}, 'resolution must be a number'),
    ({'resolution': -0.01}, 'resolution must be a number'),
    ({'resolution': True}, 'resolution must be a number'),
    ({'origin': [1.0]}, 'origin must be a list'),
    ({'start': 'here'}, 'start must be a list'),
    ({'start': [0.0, 'a', 0.0]}, 'start must be a list'),
    ({'negate': 2}, 'negate must be 0 or 1'),
    ({'occupied_thresh': 1.5}, 'occupied_thresh must be a number'),
    ({'free_thresh': 0.9}, 'free_thresh 0.9 is above'),
    ({'mode': 'raw'}, 'mode must be trinary or scale'),
    ({'line_width': 0.0}, 'line_width must be a number'),
    ({'image': 'nothere.png'}, "image 'nothere.png' not found"),
    ({'start': [0.0, 0.0, 0.0]}, 'from the nearest line pixel'),
    ({'start': [0.0, -0.9, math.pi / 2.0]}, 'across the line'),
]


@pytest.mark.parametrize('change, message', BAD_DOCUMENTS)
def test_bad_yaml_values_are_rejected(valid_map, change, message):
    path, document, _ = valid_map
    rewrite(path, dict(document, **change))
    with pytest.raises(TrackError, match=message) as raised:
        load_track_yaml(path)
    assert str(path) in str(raised.value) and '\n' not in str(raised.value)


@pytest.mark.parametrize('text, message', [
    ('image: [unclosed\n', 'not valid YAML at line'),
    ('- 1\n- 2\n', 'expected a mapping'),
    ('', 'expected a mapping'),
    ('image: map.png\nresolution: 0.01\n', 'missing key.*origin, start'),
])
def test_bad_yaml_text_is_rejected(valid_map, text, message):
    path, _, _ = valid_map
    rewrite(path, text=text)
    with pytest.raises(TrackError, match=message):
        load_track_yaml(path)


def test_missing_or_odd_files_are_rejected(tmp_path):
    with pytest.raises(TrackError, match='not found'):
        load_track_yaml(tmp_path / 'absent.yaml')
    with pytest.raises(TrackError, match='is not a file'):
        load_track_yaml(tmp_path)
    (tmp_path / 'huge.yaml').write_bytes(b'#' * (2 << 20))
    with pytest.raises(TrackError, match='bytes'):
        load_track_yaml(tmp_path / 'huge.yaml')
    (tmp_path / 'binary.yaml').write_bytes(b'image: \x00\x01\xff')
    with pytest.raises(TrackError, match='not valid YAML') as raised:
        load_track_yaml(tmp_path / 'binary.yaml')
    assert '\n' not in str(raised.value)


@pytest.mark.parametrize('content, message', [
    (b'this is not a png', 'cannot be read as an image'),
    (png_with_header(100_000, 100_000), 'too large'),
    (png_with_header(7000, 7000), 'too large.*7000x7000'),
    (png_with_header(40, 30), 'cannot be read as an image'),
])
def test_bad_images_are_rejected(valid_map, content, message):
    path, _, _ = valid_map
    (path.parent / 'map.png').write_bytes(content)
    with pytest.raises(TrackError, match=message):
        load_track_yaml(path)


def test_truncated_png_is_rejected(valid_map):
    path, _, _ = valid_map
    image = path.parent / 'map.png'
    image.write_bytes(image.read_bytes()[:300])
    with pytest.raises(TrackError, match='cannot be read as an image'):
        load_track_yaml(path)


def draw_and_load(path, grey, start):
    """Save ``grey`` as the map image with the given start and load it."""
    Image.fromarray(grey).save(path.parent / 'map.png')
    document = yaml.safe_load(path.read_text())
    rewrite(path, dict(document, start=start))
    return load_track_yaml(path)


def test_image_without_a_closed_line_is_rejected(valid_map):
    path, document, grey = valid_map
    height, width = grey.shape
    origin_x, origin_y = document['origin'][:2]
    row = height // 2
    start = [origin_x + (width // 2 + 0.5) * 0.01, origin_y + (height - row - 0.5) * 0.01, 0.0]
    with pytest.raises(TrackError, match='no line'):
        draw_and_load(path, np.full_like(grey, 255), start)
    bar = np.full_like(grey, 255)
    bar[row - 1:row + 2, 20:width - 20] = 0
    with pytest.raises(TrackError, match='does not form a closed loop'):
        draw_and_load(path, bar, start)
    # A dead end from the bottom straight (y = -0.9) up to y = -0.3, at x = 0.5.
    loop_and_tail = grey.copy()
    col = int((0.5 - origin_x) / 0.01)
    top, bottom = (height - 1 - int((y - origin_y) / 0.01) for y in (-0.3, -0.9))
    loop_and_tail[top:bottom + 1, col - 1:col + 2] = 0
    with pytest.raises(TrackError, match='branches or crosses'):
        draw_and_load(path, loop_and_tail, document['start'])


# --- untrusted track files: bounded time and memory, drawn tracks, confined paths -------

TRACKS = Path(__file__).parent / 'tracks'
ALIAS_BOMB = ''.join(
    f'{name}: &{name} [{", ".join([f"*{previous}"] * 9)}]\n'
    for previous, name in zip('abcdefgh', 'bcdefghi'))
ALIAS_BOMB = 'a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n' + ALIAS_BOMB


def load_in_child(path, **options):
    """Load a track file in a fresh process; return (seconds, error, peak RSS MB, length m)."""
    code = (
        'import json, sys, time\n'
        'from fwmr_sim.track import TrackError\n'
        'from fwmr_sim.track_yaml import load_track_yaml\n'
        'began = time.monotonic()\n'
        'try:\n'
        f'    length = load_track_yaml({str(path)!r}, **{options!r}).length\n'
        '    message = None\n'
        'except TrackError as error:\n'
        '    length, message = None, str(error)\n'
        'seconds = time.monotonic() - began\n'
        "peak = [line for line in open('/proc/self/status') if line.startswith('VmHWM')]\n"
        'print(json.dumps([seconds, message, int(peak[0].split()[1]) / 1024, length]))\n')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    return tuple(json.loads(result.stdout))


@pytest.mark.parametrize('key', ['resolution', 'image'])
def test_yaml_alias_bomb_is_refused_at_once(valid_map, key):
    path, document, _ = valid_map
    lines = ''.join(f'{name}: {"*i" if name == key else json.dumps(value)}\n'
                    for name, value in document.items())
    rewrite(path, text=ALIAS_BOMB + lines)
    assert len(path.read_bytes()) < 1000
    tracemalloc.start()
    began = time.monotonic()
    with pytest.raises(TrackError, match='aliases .* are not allowed') as raised:
        load_track_yaml(path)
    seconds = time.monotonic() - began
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    # Before: 53-59 s and 3 GB in repr() of the expanded value.
    assert seconds < 5.0 and peak < 10e6
    assert '\n' not in str(raised.value) and len(str(raised.value)) < 300


@pytest.mark.parametrize('change', [
    {'resolution': list(range(5_000))},
    {'image': 'x' * 100_000},
    {'origin': [{'deep': list(range(3_000))}]},
    {'resolution': 10 ** 4000},
])
def test_errors_quote_values_shortly(valid_map, change):
    path, document, _ = valid_map
    rewrite(path, dict(document, **change))
    with pytest.raises(TrackError) as raised:
        load_track_yaml(path)
    assert str(path) in str(raised.value) and len(str(raised.value)) < 300


@pytest.mark.parametrize('text, message', [
    ('resolution: ' + '9' * 5000 + '\n', 'not valid YAML.*digits'),
    ('image: ' + '[' * 600 + ']' * 600 + '\n', 'not valid YAML: nested too deeply'),
])
def test_yaml_beyond_python_limits_is_one_line(valid_map, text, message):
    path, _, _ = valid_map
    rewrite(path, text=text)
    with pytest.raises(TrackError, match=message) as raised:
        load_track_yaml(path)
    assert len(str(raised.value)) < 400


def test_overlong_names_are_refused():
    with pytest.raises(TrackError, match='longer than a path can be'):
        resolve_track('a/' + 'x' * 5000 + '.yaml')
    with pytest.raises(TrackError, match='cannot be read .File name too long'):
        resolve_track('x' * 300 + '.yaml')


def write_disc_map(folder, size, hole=0):
    """Write a disc filling a ``size`` x ``size`` image, start on it; return the YAML path."""
    folder.mkdir()
    grey = np.full((size, size), 255, dtype=np.uint8)
    cv2.circle(grey, (size // 2, size // 2), size // 2 - 2, 0, -1)
    if hole:
        cv2.circle(grey, (size // 2, size // 2), hole, 255, -1)
    cv2.imwrite(str(folder / 'disc.png'), grey, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    centre = size * 0.0005
    rewrite(folder / 'disc.yaml', {'image': 'disc.png', 'resolution': 0.001,
                                   'origin': [0.0, 0.0, 0.0], 'start': [centre, centre, 0.0]})
    return folder / 'disc.yaml'


@pytest.mark.parametrize('size, hole, message', [
    (1500, 0, 'encloses no floor'), (6000, 0, 'encloses no floor'),
    # One enclosed speck of floor: a loop to the topology, thinned at a coarse scale.
    (6000, 10, 'does not form a closed loop')])
def test_filled_disc_is_refused_in_bounded_time_and_memory(tmp_path, size, hole, message):
    path = write_disc_map(tmp_path / 'disc', size, hole)
    assert size < 6000 or path.with_suffix('.png').stat().st_size < 100_000
    seconds, error, peak_mb, _ = load_in_child(path)
    # Before: 16-48 s (1500 px) and over 150 s (6000 px) in the per-layer thinning; with the
    # hole, linear thinning alone still took 8-20 s and 630 MB.
    assert error and message in error
    assert seconds < 20.0 and peak_mb < 600.0


def write_ring_map(folder, size, inner):
    """Write a thick ring (a loop ``size / 2 - inner`` px thick); return the YAML path."""
    folder.mkdir()
    grey = np.full((size, size), 255, dtype=np.uint8)
    cv2.circle(grey, (size // 2, size // 2), size // 2 - 2, 0, -1)
    cv2.circle(grey, (size // 2, size // 2), inner, 255, -1)
    Image.fromarray(grey).save(folder / 'ring.png')
    middle = (size // 2 + (size // 2 - 2 + inner) / 2) * 0.001
    rewrite(folder / 'ring.yaml', {'image': 'ring.png', 'resolution': 0.001,
                                   'origin': [0.0, 0.0, 0.0],
                                   'start': [middle, size * 0.0005, math.pi / 2.0]})
    return folder / 'ring.yaml'


def test_thick_line_traces_in_bounded_time_and_a_load_has_a_deadline(tmp_path):
    path = write_ring_map(tmp_path / 'ring', 1500, 300)
    seconds, message, peak_mb, length = load_in_child(path)
    # Before: 6 s of thinning, growing with area times thickness.
    assert message is None and seconds < 10.0 and peak_mb < 400.0
    assert length == pytest.approx(2.0 * math.pi * (0.75 + 0.3) / 2.0, rel=0.02)
    with pytest.raises(TrackError, match='took over 0.01 s') as raised:
        load_track_yaml(path, timeout_s=0.01)
    assert str(path) in str(raised.value)


def line_pixels(track, path):
    """Tell for each centreline point whether it lies on a dark pixel of the map image."""
    document = yaml.safe_load(path.read_text())
    grey = np.asarray(Image.open(path.parent / document['image']))
    resolution, origin = document['resolution'], document['origin']
    cols = ((track.centreline[:, 0] - origin[0]) / resolution).astype(int)
    rows = grey.shape[0] - 1 - ((track.centreline[:, 1] - origin[1]) / resolution).astype(int)
    return grey[rows, cols] < 128


@pytest.mark.parametrize('name', ['acute_corners', 'acute_corners_round'])
def test_hand_drawn_loop_with_acute_corners_loads(name):
    # A two-harmonic wave meeting a straight side at 45 and 30 degrees, drawn with sharp
    # (mitred) and with round brush corners. Before: 'branches or crosses itself'.
    path = TRACKS / f'{name}.yaml'
    track = load_track_yaml(path)
    assert 3.7 < track.length < 4.3
    assert line_pixels(track, path).all()
    assert abs(math.remainder(track.start[2] - math.pi, 2.0 * math.pi)) < 1e-9
    # The start heads west along the bottom straight: the loop goes on that way.
    assert track.pose_at(0.2)[0] < track.start[0] - 0.15


@pytest.mark.parametrize('name, message', [
    ('dead_end', r'branches or crosses itself \(a dead end 0.3\d\d m long\)'),
    ('chord', 'branches or crosses itself .it encloses 2 separate areas'),
    ('figure_eight', 'branches or crosses itself .it encloses 2 separate areas'),
])
def test_hand_drawn_branches_and_crossings_are_refused(name, message):
    with pytest.raises(TrackError, match=message):
        load_track_yaml(TRACKS / f'{name}.yaml')


@pytest.fixture
def workspace(tmp_path, monkeypatch, valid_map):
    """Make a working directory holding tracks/map.yaml (+ png) and a secret beside it."""
    path, document, _ = valid_map
    root = tmp_path / 'work'
    (root / 'tracks').mkdir(parents=True)
    for name in ('map.yaml', 'map.png'):
        (path.parent / name).rename(root / 'tracks' / name)
    (tmp_path / 'secret.png').write_bytes((root / 'tracks' / 'map.png').read_bytes())
    monkeypatch.chdir(root)
    return root, document


def test_confined_loads_refuse_paths_out_of_the_folder(workspace, tmp_path):
    root, document = workspace
    assert load_track_yaml('tracks/map.yaml', confined=True).length > 1.0
    assert resolve_track('reversed:tracks/map.yaml', confined=True).name == 'reversed:map'
    # The same refusal whether the file exists or not: a peer learns nothing from it.
    refusals = set()
    for spec in (str(root / 'tracks' / 'map.yaml'), str(root / 'tracks' / 'absent.yaml'),
                 '../work/tracks/map.yaml', '../work/tracks/absent.yaml'):
        with pytest.raises(TrackError, match='refused') as raised:
            resolve_track(spec, confined=True)
        refusals.add(str(raised.value).replace(spec, 'SPEC'))
    (root / 'outside.yaml').symlink_to(tmp_path / 'elsewhere.yaml')
    with pytest.raises(TrackError, match='refused') as raised:
        resolve_track('outside.yaml', confined=True)
    refusals.add(str(raised.value).replace('outside.yaml', 'SPEC'))
    assert len(refusals) == 1
    for image in ('../../secret.png', str(tmp_path / 'secret.png'), '/etc/passwd',
                  '../../absent.png'):
        rewrite(root / 'tracks' / 'map.yaml', dict(document, image=image))
        with pytest.raises(TrackError, match="refused: .* inside its YAML's folder"):
            load_track_yaml('tracks/map.yaml', confined=True)
    # Unconfined (the command line, a node's start-up track), any path is the user's choice.
    rewrite(root / 'tracks' / 'map.yaml', dict(document, image=str(tmp_path / 'secret.png')))
    assert load_track_yaml(root / 'tracks' / 'map.yaml').length > 1.0
    rewrite(root / 'tracks' / 'map.yaml', dict(document, image='../../secret.png'))
    assert load_track_yaml('tracks/map.yaml').length > 1.0
