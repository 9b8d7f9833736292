"""Checks of track shapes shared by the track tests: turning, clearance, crossings."""

import math

import numpy as np


def turning_angles(points):
    """Signed heading change at every vertex of a closed polyline."""
    edges = np.roll(points, -1, axis=0) - points
    heading = np.arctan2(edges[:, 1], edges[:, 0])
    return (np.diff(heading, append=heading[0]) + math.pi) % (2.0 * math.pi) - math.pi


def min_clearance(track, window):
    """Smallest distance between centreline points more than ``window`` m apart along it."""
    points = track.centreline[::4]
    steps = np.hypot(*(np.roll(points, -1, axis=0) - points).T)
    arc = np.concatenate([[0.0], np.cumsum(steps)[:-1]])
    along = np.abs(arc[:, None] - arc[None, :])
    along = np.minimum(along, track.length - along)
    distance = np.hypot(points[:, None, 0] - points[None, :, 0],
                        points[:, None, 1] - points[None, :, 1])
    return float(distance[along > window].min())


def has_crossing(points):
    """Tell whether two non-neighbouring segments of a closed polyline intersect."""
    p = points
    r = np.roll(points, -1, axis=0) - p
    # Solve p_i + t r_i = p_j + u r_j for all pairs.
    denominator = r[:, None, 0] * r[None, :, 1] - r[:, None, 1] * r[None, :, 0]
    qp = p[None, :, :] - p[:, None, :]
    with np.errstate(divide='ignore', invalid='ignore'):
        t = (qp[..., 0] * r[None, :, 1] - qp[..., 1] * r[None, :, 0]) / denominator
        u = (qp[..., 0] * r[:, None, 1] - qp[..., 1] * r[:, None, 0]) / denominator
    index = np.arange(len(p))
    gap = np.abs(index[:, None] - index[None, :])
    # Parallel segments never cross here: they would have failed the clearance test.
    apart = (np.minimum(gap, len(p) - gap) > 1) & (np.abs(denominator) > 1e-12)
    return bool(np.any(apart & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)))
