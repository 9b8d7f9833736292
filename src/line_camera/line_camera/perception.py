"""
The paper's line error and the DQN state, from one camera frame (numpy and OpenCV only).

The paper (Section 3, Figure 6) draws "the rectangle covering the line trajectory" in the camera
view: its centre x is the *setpoint*, the image centre x the *feedback*, and the error is
``X_setpoint - X_feedback`` in pixels of the 480 x 360 frame. In Figure 6 (a) and (b) the
rectangle spans the whole visible line, so where the line bends toward a corner the rectangle
grows toward that side and its centre moves toward the corner before the robot gets there;
in (c), a straight line, the rectangle is as wide as the line. We therefore take, by default,
the whole frame as the region of interest (``roi_top`` = 0, ``roi_bottom`` = 1): the
simulator's camera is tilted so that it sees only floor, a trapezoid from 3 to 38 cm ahead of
the lens. ``roi_top`` / ``roi_bottom`` narrow it to a band of rows if a camera sees beyond the
track.

Detection, in a copy of the region downscaled by ``downscale`` (``cv2.INTER_AREA``):

1. grey levels; a threshold by Otsu's method (or a fixed one) that splits the region into a
   dark class (the line) and a light class (the floor). Otsu follows the region's own
   brightness, so a darker or brighter scene, or a grey floor, moves the threshold with it;
2. a contrast floor: unless the light class is brighter than the dark one by at least
   ``min_contrast_levels`` grey levels *and* by the fraction ``min_contrast`` of its own mean
   (Weber contrast, which lighting scales away), there is no line, only a split of the floor's
   noise, and the line is reported lost;
3. 8-connected components of the dark class; components smaller than ``min_blob_area``
   (pixels of a 480-px-wide frame) are specks; the largest remaining component is the line.
   No component left: lost.

The rectangle is the component's bounding box, in source pixels. Positions are in continuous
pixel coordinates (pixel ``i`` spans ``[i, i + 1)``), so the feedback point of a 480-px-wide
frame is exactly 240; every x is reported scaled to ``reference_width`` px (480, the paper's
frame) whatever the camera's width. With the default ``downscale`` 4 (120 x 90 px, detection in
~0.2 ms) the rectangle's edges fall on multiples of 4 source px, so the setpoint is within
2 px of the line's centre on clean frames (on noisy synthetic lines: mean 0.6 px, at most
3.5 px; downscale 2 gives 0.5 and 3.5 px at twice the cost).

The image moment the VNS baseline uses (the line component's centroid m10/m00) comes from the
same components for free and is reported as ``centroid_x``.
"""

from dataclasses import dataclass
import math
from typing import Optional, Tuple

import cv2
from line_follow_contract.settings import ParameterError, setting, Settings
import numpy as np

THRESHOLD_METHODS = ('otsu', 'fixed')
# Side of the square DQN state by default (the paper's 84 x 84).
STATE_SIZE = 84


@dataclass(frozen=True)
class PerceptionConfig(Settings):
    """Settings of the line detection and of the DQN state (1:1 with line_camera's parameters)."""

    threshold: str = setting(
        'otsu', "line threshold: 'otsu' (follows the frame's own brightness) or 'fixed' "
        '(pixels darker than fixed_threshold)', choices=THRESHOLD_METHODS)
    fixed_threshold: int = setting(100, "grey level of the 'fixed' threshold", 0, 255)
    min_contrast: float = setting(
        0.3, 'no line unless the floor is brighter than the line by this fraction of the floor '
        'level (Weber contrast)', 0.0, 0.99)
    min_contrast_levels: float = setting(
        20.0, 'no line unless the floor is brighter than the line by this many grey levels',
        0.0, 255.0)
    min_blob_area: int = setting(
        200, 'smallest line component (px of a reference_width-wide frame); smaller dark '
        'specks are ignored', 1, 1_000_000)
    roi_top: float = setting(
        0.0, 'first row searched for the line, fraction of the height (0 = top)', 0.0, 1.0)
    roi_bottom: float = setting(
        1.0, 'end of the rows searched, fraction of the height (1 = bottom); above roi_top',
        0.0, 1.0)
    reference_width: int = setting(
        480, 'errors are reported in px of a frame this wide (the paper: 480)', 1, 100_000)
    state_size: int = setting(
        STATE_SIZE, 'side of the square mono8 DQN state (px)', 8, 1024)
    downscale: int = setting(
        4, 'detect the line at 1/downscale of the resolution (edges quantised to downscale '
        'px)', 1, 16)

    def check(self) -> None:
        """Reject an empty band of rows."""
        if self.roi_top >= self.roi_bottom:
            raise ParameterError('need roi_top < roi_bottom, got roi_top '
                                 f'{self.roi_top}, roi_bottom {self.roi_bottom}')


@dataclass(frozen=True)
class LineMeasurement:
    """
    The line as one frame shows it.

    ``seen``: a line was found; ``error_px``: ``setpoint_x - feedback_x`` (positive: the line is
    right of the image centre), NaN when lost; ``setpoint_x``: centre x of the rectangle
    covering the line, NaN when lost; ``feedback_x``: the image centre x; ``rect``: the
    rectangle ``(x, y, w, h)`` in source pixels, None when lost; ``centroid_x``: the line's
    centroid x (image moment m10/m00), NaN when lost. All x values in px of a
    ``reference_width``-wide frame.
    """

    seen: bool
    error_px: float
    setpoint_x: float
    feedback_x: float
    rect: Optional[Tuple[int, int, int, int]]
    centroid_x: float = math.nan

    @property
    def centroid_error_px(self) -> float:
        """Return ``centroid_x - feedback_x``: the image-moment error (NaN when lost)."""
        return self.centroid_x - self.feedback_x


def to_gray(image: np.ndarray) -> np.ndarray:
    """Return an rgb ``(H, W, 3)`` or grey ``(H, W)`` / ``(H, W, 1)`` uint8 image as grey."""
    if image.dtype != np.uint8:
        raise ValueError(f'expected a uint8 image, got {image.dtype}')
    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] == 1:
        return image[:, :, 0]
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    raise ValueError(f'expected an (H, W, 3) rgb or (H, W) grey image, got shape {image.shape}')


def area_downscale(gray: np.ndarray, factor: int) -> np.ndarray:
    """
    Return ``gray`` shrunk by an integer ``factor`` with ``cv2.INTER_AREA`` (block means).

    Even factors go through exact 2 x 2 halvings, which OpenCV runs ~7x faster than one
    general INTER_AREA resize; the result differs from it by rounding only.
    """
    while factor % 2 == 0 and min(gray.shape[:2]) >= 2:
        gray = cv2.resize(gray, (gray.shape[1] // 2, gray.shape[0] // 2),
                          interpolation=cv2.INTER_AREA)
        factor //= 2
    if factor > 1:
        height, width = gray.shape[:2]
        gray = cv2.resize(gray, (max(1, width // factor), max(1, height // factor)),
                          interpolation=cv2.INTER_AREA)
    return gray


def preprocess_state(image: np.ndarray, size: int = STATE_SIZE) -> np.ndarray:
    """
    Return the DQN state: the frame in grey, resized to ``(size, size)`` uint8 (INTER_AREA).

    In two INTER_AREA stages: exact halvings while the frame stays at least twice the state's
    size (480 x 360 -> 240 x 180), then one resize to the state. A third of the cost of one
    resize from the full frame; the two differ by 0.3 grey levels on average (at most ~20 at
    the line's edges, where the two resamplings weigh the edge pixels differently).
    """
    gray = to_gray(image)
    halvings = 0
    while min(gray.shape[0], gray.shape[1]) >> (halvings + 1) >= 2 * size:
        halvings += 1
    return cv2.resize(area_downscale(gray, 1 << halvings), (size, size),
                      interpolation=cv2.INTER_AREA)


def _otsu_classes(gray: np.ndarray) -> Tuple[float, float, float]:
    """Return Otsu's threshold and the mean grey level of the dark and of the light class."""
    threshold, _ = cv2.threshold(gray, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    return (threshold,) + _class_means(gray, threshold)


def _class_means(gray: np.ndarray, threshold: float) -> Tuple[float, float]:
    """Return the mean grey level of the pixels <= ``threshold`` and of those above it."""
    histogram = cv2.calcHist([gray], [0], None, [256], [0, 256]).ravel()
    levels = np.arange(256, dtype=np.float64)
    split = int(threshold) + 1
    dark_count, light_count = histogram[:split].sum(), histogram[split:].sum()
    dark = (histogram[:split] @ levels[:split]) / dark_count if dark_count else math.nan
    light = (histogram[split:] @ levels[split:]) / light_count if light_count else math.nan
    return float(dark), float(light)


def _lost(feedback_x: float) -> LineMeasurement:
    return LineMeasurement(seen=False, error_px=math.nan, setpoint_x=math.nan,
                           feedback_x=feedback_x, rect=None, centroid_x=math.nan)


def measure_gray(gray: np.ndarray, config: PerceptionConfig) -> LineMeasurement:
    """Measure the line in a grey ``(H, W)`` uint8 frame (see the module docstring)."""
    height, width = gray.shape
    scale = config.reference_width / width
    feedback_x = width / 2.0 * scale
    top = min(int(round(config.roi_top * height)), height - 1)
    bottom = max(int(round(config.roi_bottom * height)), top + 1)
    roi = gray[top:bottom]
    factor = max(1, min(config.downscale, roi.shape[0], width))
    roi = area_downscale(roi, factor)
    if config.threshold == 'otsu':
        threshold, dark, light = _otsu_classes(roi)
    else:
        threshold = config.fixed_threshold - 1
        dark, light = _class_means(roi, threshold)
    if not (light - dark >= config.min_contrast_levels
            and light - dark >= config.min_contrast * light):
        return _lost(feedback_x)
    _, mask = cv2.threshold(roi, threshold, 255, cv2.THRESH_BINARY_INV)
    count, _, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if count < 2:
        return _lost(feedback_x)
    line = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    min_area = config.min_blob_area / (scale * scale * factor * factor)
    if stats[line, cv2.CC_STAT_AREA] < min_area:
        return _lost(feedback_x)
    x, y, w, h = (int(value) * factor for value in stats[line, :4])
    setpoint_x = (x + w / 2.0) * scale
    centroid_x = (centroids[line, 0] + 0.5) * factor * scale
    return LineMeasurement(seen=True, error_px=setpoint_x - feedback_x, setpoint_x=setpoint_x,
                           feedback_x=feedback_x, rect=(x, y + top, w, h),
                           centroid_x=float(centroid_x))


def measure_line(image: np.ndarray, config: PerceptionConfig = PerceptionConfig()
                 ) -> LineMeasurement:
    """Measure the line in an rgb ``(H, W, 3)`` or grey ``(H, W)`` uint8 frame."""
    return measure_gray(to_gray(image), config)


class LinePerception:
    """The perception of one camera: a config, and one frame in, measurement and state out."""

    def __init__(self, config: PerceptionConfig = PerceptionConfig()):
        self.config = config

    def process(self, image: np.ndarray) -> Tuple[LineMeasurement, np.ndarray]:
        """Return the line measurement and the DQN state of an rgb or grey frame."""
        gray = to_gray(image)
        return measure_gray(gray, self.config), preprocess_state(gray, self.config.state_size)


RECT_COLOUR = (0, 255, 0)
SETPOINT_COLOUR = (255, 0, 0)
FEEDBACK_COLOUR = (0, 128, 255)
CENTROID_COLOUR = (255, 0, 255)


def annotate(rgb: np.ndarray, measurement: LineMeasurement,
             config: PerceptionConfig = PerceptionConfig()) -> np.ndarray:
    """
    Return a copy of an rgb frame with the measurement drawn on it, as in the paper's Figure 6.

    Green: the rectangle covering the line; red: the setpoint (its centre x); blue: the
    feedback point (the image centre); magenta: the line's centroid; the error in px as text.
    """
    image = np.ascontiguousarray(rgb).copy()
    height, width = image.shape[:2]
    to_source = width / config.reference_width
    centre_y = height // 2

    def column(x: float) -> int:
        return int(round(x * to_source))

    feedback = column(measurement.feedback_x)
    cv2.line(image, (feedback, 0), (feedback, height - 1), FEEDBACK_COLOUR, 1)
    cv2.circle(image, (feedback, centre_y), 5, FEEDBACK_COLOUR, -1)
    if not measurement.seen:
        cv2.putText(image, 'line lost', (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7,
                    SETPOINT_COLOUR, 2)
        return image
    x, y, w, h = measurement.rect
    cv2.rectangle(image, (x, y), (x + w - 1, y + h - 1), RECT_COLOUR, 2)
    cv2.circle(image, (column(measurement.setpoint_x), centre_y), 6, SETPOINT_COLOUR, -1)
    cv2.drawMarker(image, (column(measurement.centroid_x), centre_y), CENTROID_COLOUR,
                   cv2.MARKER_CROSS, 14, 2)
    cv2.putText(image, f'error {measurement.error_px:+.0f} px', (8, 24),
                cv2.FONT_HERSHEY_SIMPLEX, 0.7, SETPOINT_COLOUR, 2)
    return image
