#!/usr/bin/env python3
"""
Draw the generalization suite's six map_server tracks (a PNG and a YAML file each).

The tracks are bean_thin (a smooth bean-shaped loop with a 1.5 cm line), zigzag (sharp
90-degree corners), hairpins (three tight U-turns), acute_join (a 150-degree turn), schain
(chains of alternating bends) and long_straights (4-metre straights, a 4 cm line), used by
``line_error_monitor.suite`` as ``shipped:NAME``. Their outputs are committed in
``src/fwmr_sim/tracks``; this tool redraws them byte for byte (tests/test_suite_tracks.py
checks it), so a change to a track starts here.

    python tools/draw_suite_tracks.py            # rewrite src/fwmr_sim/tracks
    python tools/draw_suite_tracks.py OUT_DIR    # write the twelve files into OUT_DIR
"""

import argparse
import math
from pathlib import Path
import sys
from typing import NamedTuple, Sequence

import cv2
from fwmr_sim.track import SAMPLE_SPACING, Track
import numpy as np

TRACKS_DIR = Path(__file__).resolve().parent.parent / 'src' / 'fwmr_sim' / 'tracks'
# A light grey floor and a dark grey line, as a printed track looks to a camera, not pure
# black on white.
FLOOR_VALUE = 238
LINE_VALUE = 24
MARGIN = 0.3
# The note every YAML file carries below its own comment.
YAML_NOTE = ("# Drawn for the report's generalization suite (line_error_monitor.suite); a "
             'map_server\n# map: dark pixels are the line.\n')


class SuiteTrack(NamedTuple):
    """One track to draw: its centreline, line, start pose and the files' description."""

    name: str
    centreline: np.ndarray
    line_width: float
    start: tuple[float, float, float]
    comment: str
    resolution: float = SAMPLE_SPACING
    stains: int = 0
    stain_seed: int = 0


def densify(points: Sequence, closed: bool = True, step: float = SAMPLE_SPACING) -> np.ndarray:
    """Return the polyline through ``points`` with a point at least every ``step`` m."""
    vertices = np.asarray(points, float)
    if closed:
        vertices = np.vstack([vertices, vertices[:1]])
    dense = []
    for begin, end in zip(vertices[:-1], vertices[1:]):
        count = max(1, int(np.ceil(np.linalg.norm(end - begin) / step)))
        fraction = np.arange(count)[:, None] / count
        dense.append(begin + fraction * (end - begin))
    return np.vstack(dense)


def fillet(vertices: Sequence, radius: float | Sequence[float],
           step: float = SAMPLE_SPACING) -> np.ndarray:
    """
    Round every corner of a closed polygon with a circular arc; return the dense loop.

    ``radius`` is one radius for every corner or one per vertex; a corner of radius 0 stays
    sharp. (fwmr_sim.track_pieces.filleted_polygon lays the same arcs, but sampled by arc
    length its points, and so the committed images, come out a little different.)
    """
    corners = np.asarray(vertices, float)
    count = len(corners)
    radii = np.broadcast_to(np.asarray(radius, float), (count,))
    points = []
    for i in range(count):
        before, corner, after = corners[i - 1], corners[i], corners[(i + 1) % count]
        to_before = (before - corner) / np.linalg.norm(before - corner)
        to_after = (after - corner) / np.linalg.norm(after - corner)
        corner_radius = radii[i]
        if corner_radius <= 0:
            points.append(corner)
            continue
        half_angle = math.acos(np.clip(to_before @ to_after, -1, 1)) / 2
        tangent_length = corner_radius / math.tan(half_angle)
        arc_begin = corner + to_before * tangent_length
        arc_end = corner + to_after * tangent_length
        bisector = (to_before + to_after) / np.linalg.norm(to_before + to_after)
        centre = corner + bisector * corner_radius / math.sin(half_angle)
        begin_angle = math.atan2(arc_begin[1] - centre[1], arc_begin[0] - centre[0])
        end_angle = math.atan2(arc_end[1] - centre[1], arc_end[0] - centre[0])
        sweep = (end_angle - begin_angle + math.pi) % (2 * math.pi) - math.pi
        arc_points = max(2, int(abs(sweep) * corner_radius / step))
        for fraction in np.linspace(0, 1, arc_points):
            angle = begin_angle + sweep * fraction
            points.append(centre + corner_radius * np.array([math.cos(angle), math.sin(angle)]))
    return densify(points)


def heading_at(points: np.ndarray, index: int) -> float:
    """Return the heading (rad) from point ``index`` of a polyline to the next one."""
    step = points[index + 1] - points[index]
    return math.atan2(step[1], step[0])


def stain_floor(image: np.ndarray, count: int, seed: int, resolution: float) -> np.ndarray:
    """Darken the floor (not the line) of ``image`` with ``count`` soft round stains."""
    rng = np.random.default_rng(seed)
    height, width = image.shape
    shade = np.zeros((height, width), np.float32)
    rows, cols = np.ogrid[:height, :width]
    for _ in range(count):
        centre_x, centre_y = rng.uniform(0, width), rng.uniform(0, height)
        radius = rng.uniform(0.05, 0.2) / resolution
        depth = rng.uniform(8, 22)
        squared_distance = (cols - centre_x) ** 2 + (rows - centre_y) ** 2
        shade += depth * np.exp(-squared_distance / (2 * radius * radius))
    floor_mask = image > (FLOOR_VALUE + LINE_VALUE) / 2
    return np.where(floor_mask, np.clip(image - shade, 0, 255), image).astype(np.uint8)


def map_yaml(track: SuiteTrack, origin: tuple[float, float]) -> str:
    """Return the map_server YAML text of a drawn track whose image has ``origin``."""
    x, y, yaw = track.start
    return (f'# {track.comment}\n{YAML_NOTE}'
            f'image: {track.name}.png\nmode: trinary\nresolution: {track.resolution}\n'
            f'origin: [{origin[0]:.4f}, {origin[1]:.4f}, 0.0]\nnegate: 0\n'
            'occupied_thresh: 0.65\nfree_thresh: 0.25\n'
            f'start: [{x:.4f}, {y:.4f}, {yaw:.4f}]\nline_width: {track.line_width}\n')


def draw(track: SuiteTrack, out_dir: Path) -> Track:
    """Write ``NAME.png`` and ``NAME.yaml`` of a suite track into ``out_dir``."""
    line = Track(track.name, track.centreline, line_width=track.line_width, start=track.start)
    image, origin = line.rasterize(track.resolution, margin=MARGIN, floor_value=FLOOR_VALUE,
                                   line_value=LINE_VALUE, antialias=True)
    if track.stains:
        image = stain_floor(image, track.stains, track.stain_seed, track.resolution)
    cv2.imwrite(str(out_dir / f'{track.name}.png'), image)
    (out_dir / f'{track.name}.yaml').write_text(map_yaml(track, origin), encoding='utf-8')
    return line


def bean_thin() -> SuiteTrack:
    """Return the issue's smooth bean-shaped loop with a 1.5 cm line."""
    t = np.linspace(0, 2 * math.pi, 1200, endpoint=False)
    radius = 1.0 + 0.28 * np.cos(2 * t) - 0.12 * np.sin(t)
    bean = np.stack([1.25 * radius * np.cos(t), 0.9 * radius * np.sin(t) + 0.35 * np.cos(t) ** 2],
                    axis=1)
    # The bottom of the loop, heading +x.
    start = 900
    # A finer raster than the others: at 5 mm a 1.5 cm line would be only 3 px wide.
    return SuiteTrack('bean_thin', bean, 0.015, (*bean[start], heading_at(bean, start)),
                      'A smooth bean-shaped loop drawn with a 1.5 cm line (training lines are '
                      '2.5 cm: issue 16).', resolution=0.0025, stains=6, stain_seed=1)


def zigzag() -> SuiteTrack:
    """Return a zigzag of sharp 90-degree corners along the top of a rectangle."""
    corners = [(0.0, 0.0), (3.0, 0.0), (3.0, 1.6), (2.5, 1.6), (2.5, 1.0), (2.0, 1.0),
               (2.0, 1.6), (1.5, 1.6), (1.5, 1.0), (1.0, 1.0), (1.0, 1.6), (0.5, 1.6),
               (0.5, 1.0), (0.0, 1.0)]
    return SuiteTrack('zigzag', densify(corners), 0.025, (1.0, 0.0, 0.0),
                      'A zigzag of sharp 90-degree corners (no fillets) above a straight.',
                      stains=4, stain_seed=2)


def hairpins() -> SuiteTrack:
    """Return three tight hairpins whose neighbouring lines are 0.6 m apart."""
    corners = [(0.0, 0.0), (3.0, 0.0), (3.0, 2.0), (2.4, 2.0), (2.4, 0.6), (1.8, 0.6),
               (1.8, 2.0), (1.2, 2.0), (1.2, 0.6), (0.6, 0.6), (0.6, 2.0), (0.0, 2.0)]
    # Each U-turn is two 0.3 m corners 0.6 m apart, a half circle; the outer corners are 0.25 m.
    radii = [0.25, 0.25, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.25]
    return SuiteTrack('hairpins', fillet(corners, radii), 0.025, (1.5, 0.0, 0.0),
                      'Three tight hairpins (U-turns of 0.3 m radius, neighbouring lines 0.6 m '
                      'apart).')


def acute_join() -> SuiteTrack:
    """Return a loop whose curve meets a straight at about 30 degrees (a 150-degree turn)."""
    corners = [(0.0, 0.0), (3.2, 0.0), (0.4, 1.6), (-0.4, 1.0)]
    # The acute corner stays sharp: that turn is the point of the track.
    radii = [0.5, 0.0, 0.35, 0.5]
    return SuiteTrack('acute_join', fillet(corners, radii), 0.03, (1.0, 0.0, 0.0),
                      'A rounded loop whose straight meets the return leg at about 30 degrees '
                      '(a sharp 150-degree\n# turn where the line leaves the camera view).',
                      stains=3, stain_seed=4)


def schain() -> SuiteTrack:
    """Return an S-chain: long sides of alternating bends joined by half circles."""
    t = np.linspace(0, 1, 720, endpoint=False)
    wave = 0.15 * (1 - np.cos(6 * math.pi * t))
    bottom = np.stack([3.6 * t, -wave], 1)
    top = np.stack([3.6 * (1 - t), 1.6 + wave], 1)
    angle = np.linspace(-math.pi / 2, math.pi / 2, 250, endpoint=False)
    right_end = np.stack([3.6 + 0.8 * np.cos(angle), 0.8 + 0.8 * np.sin(angle)], 1)
    left_end = np.stack([-0.8 * np.cos(angle), 0.8 - 0.8 * np.sin(angle)], 1)
    loop = np.vstack([bottom, right_end, top, left_end])
    start = 120
    return SuiteTrack('schain', loop, 0.02, (*loop[start], heading_at(loop, start)),
                      'An S-chain: both long sides are chains of alternating bends (0.3 m deep), '
                      'half-turns at the\n# ends.', stains=4, stain_seed=5)


def long_straights() -> SuiteTrack:
    """Return long 4-metre straights joined by 0.45 m half-turns, with a 4 cm line."""
    corners = [(0.0, 0.0), (5.0, 0.0), (5.0, 1.2), (0.0, 1.2)]
    return SuiteTrack('long_straights', fillet(corners, 0.45), 0.04, (1.0, 0.0, 0.0),
                      'Long 4-metre straights joined by 0.45 m half-turns, drawn with a 4 cm '
                      'line.')


SUITE = (bean_thin, zigzag, hairpins, acute_join, schain, long_straights)


def main(argv=None) -> int:
    """Draw every suite track into the output folder."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('out_dir', metavar='OUT_DIR', type=Path, nargs='?', default=TRACKS_DIR,
                        help='folder to write the PNG and YAML files into (default: '
                        'src/fwmr_sim/tracks)')
    args = parser.parse_args(argv)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    for make_track in SUITE:
        track = make_track()
        line = draw(track, args.out_dir)
        print(f'{track.name}: {line.length:.2f} m, written to {args.out_dir}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
