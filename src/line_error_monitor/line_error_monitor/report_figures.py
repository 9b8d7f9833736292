"""
The figures of ``ros2 run line_error_monitor report``, drawn without pyplot.

Figure 9 of the paper (training curves from a ``dqn_agent`` ``episodes.csv``), Figure 10a/b
(the signed error over time per controller), Figure 10c (the driven trajectories over the track
raster), and the per-track outcomes of a suite.
"""

import math
from pathlib import Path
from typing import Dict, List, Sequence

from fwmr_sim.track import Track
from line_error_monitor.evaluation import EvaluationResult
from line_error_monitor.suite import TrackOutcome
from matplotlib.figure import Figure
import numpy as np

DPI = 100
RASTER_RESOLUTION = 0.005


def plot_training(log: Dict[str, np.ndarray], path: Path) -> None:
    """Figure 9: (a) n_step per episode, (b) reward and average reward, (c) progress."""
    panels = 3 if np.isfinite(log.get('progress_m', [math.nan])).any() else 2
    figure = Figure(figsize=(10, 2.6 * panels), dpi=DPI)
    axes = figure.subplots(panels, 1, sharex=True)
    episode = log['episode']
    axes[0].plot(episode, log['n_step'], lw=0.8)
    axes[0].set_ylabel('n_step')
    axes[0].set_title('(a) n_step per episode')
    axes[1].plot(episode, log['reward'], lw=0.6, alpha=0.6, label='reward')
    axes[1].plot(episode, log['average_reward'], lw=1.5, label='average reward')
    axes[1].set_ylabel('reward')
    axes[1].set_title('(b) reward and average reward per episode')
    axes[1].legend(loc='best')
    if panels == 3:
        axes[2].plot(episode, log['progress_m'], lw=0.8, color='tab:green')
        axes[2].set_ylabel('progress m')
        axes[2].set_title('(c) progress along the track per episode')
    axes[-1].set_xlabel('episode')
    _save(figure, path)


def plot_errors(track_name: str, results: Sequence[EvaluationResult], path: Path) -> None:
    """Figure 10a/b: the signed image error over time, one panel per controller."""
    figure = Figure(figsize=(10, 0.6 + 2.4 * len(results)), dpi=DPI)
    axes = figure.subplots(len(results), 1, sharex=True, squeeze=False)
    for axis, result in zip(axes[:, 0], results):
        trace = result.trace.arrays()
        for episode in np.unique(trace['episode']):
            rows = trace['episode'] == episode
            axis.plot(trace['time_s'][rows], trace['error_px'][rows], lw=0.7)
            lost = rows & ~trace['seen'].astype(bool)
            axis.plot(trace['time_s'][lost], np.full(lost.sum(), -235.0), '|', color='red',
                      label='line lost' if episode == 0 and lost.any() else None)
        for threshold in (80, 120, 220):
            axis.axhline(threshold, color='grey', lw=0.5, ls='--')
            axis.axhline(-threshold, color='grey', lw=0.5, ls='--')
        axis.set_ylim(-240, 240)
        axis.set_ylabel('error px')
        summary = result.summary
        axis.set_title(f"{result.controller} on {track_name}: RMSE {summary['rmse_px']:.1f} px, "
                       f"MSE {summary['mse_m2']:.2e} m^2, progress {summary['progress_m']:.1f} m")
        if axis.get_legend_handles_labels()[0]:
            axis.legend(loc='upper right')
    axes[-1, 0].set_xlabel('sim time since episode start (s)')
    _save(figure, path)


def plot_trajectory(track: Track, results: Sequence[EvaluationResult], path: Path) -> None:
    """Figure 10c: each controller's driven path (base_link) over the track raster."""
    image, (origin_x, origin_y) = track.rasterize(RASTER_RESOLUTION, antialias=True)
    height, width = image.shape
    figure = Figure(figsize=(8, 8), dpi=DPI)
    axis = figure.subplots()
    axis.imshow(image, cmap='gray', vmin=0, vmax=255, origin='upper', extent=(
        origin_x, origin_x + width * RASTER_RESOLUTION, origin_y,
        origin_y + height * RASTER_RESOLUTION))
    for result in results:
        trace = result.trace.arrays()
        axis.plot(trace['x'], trace['y'], lw=1.2, label=result.controller)
    start_x, start_y, start_yaw = track.start
    axis.annotate('', xy=(start_x + 0.25 * math.cos(start_yaw),
                          start_y + 0.25 * math.sin(start_yaw)),
                  xytext=(start_x, start_y), arrowprops={'arrowstyle': '->', 'color': 'red'})
    axis.plot(start_x, start_y, 'o', color='red', label='start')
    axis.set_aspect('equal')
    axis.set_xlabel('x m')
    axis.set_ylabel('y m')
    axis.set_title(f'driven trajectory on {track.name} (length {track.length:.1f} m)')
    axis.legend(loc='best')
    _save(figure, path)


def _save(figure: Figure, path: Path) -> None:
    # The object-oriented API (no pyplot): no global backend or figure registry to manage.
    figure.tight_layout()
    figure.savefig(path, dpi=DPI)


def plot_suite(outcomes: Dict[str, List[TrackOutcome]], path: Path) -> None:
    """Plot the suite's per-track outcomes: progress (lapped or not), RMSE px per controller."""
    tracks = [outcome.track for outcome in next(iter(outcomes.values()))]
    figure = Figure(figsize=(max(10.0, 0.45 * len(tracks)), 8), dpi=DPI)
    progress_axis, rmse_axis = figure.subplots(2, 1, sharex=True)
    positions = np.arange(len(tracks))
    width = 0.8 / len(outcomes)
    for index, (controller, rows) in enumerate(outcomes.items()):
        offset = positions - 0.4 + width * (index + 0.5)
        colour = f'C{index}'
        lapped = np.array([row.laps_finished == row.episodes for row in rows])
        share = np.array([row.progress_share for row in rows])
        progress_axis.bar(offset[lapped], share[lapped], width, color=colour,
                          label=f'{controller} (lapped)')
        progress_axis.bar(offset[~lapped], share[~lapped], width, color='white',
                          edgecolor=colour, hatch='//', label=f'{controller} (not lapped)')
        # A cross marks every unfinished lap, so one that made no progress shows too.
        progress_axis.plot(offset[~lapped], share[~lapped], 'x', color=colour)
        rmse_axis.bar(offset, [row.rmse_px for row in rows], width, color=colour,
                      label=controller)
    progress_axis.set_ylim(0.0, 1.5)  # room for the two legend rows above the bars
    progress_axis.set_ylabel('progress (share of a lap)')
    progress_axis.set_title('(a) progress per track; hatched: the lap was not finished')
    # One column per controller (lapped above not lapped): a row of them all runs off the page.
    progress_axis.legend(loc='upper center', fontsize='small', ncol=len(outcomes))
    rmse_axis.set_ylabel('RMSE px')
    rmse_axis.set_title('(b) RMSE of the image error per track (seen frames)')
    rmse_axis.margins(y=0.2)  # room for the legend above the bars
    rmse_axis.legend(loc='upper center', fontsize='small', ncol=len(outcomes))
    rmse_axis.set_xticks(positions)
    rmse_axis.set_xticklabels(tracks, rotation=70, ha='right', fontsize='small')
    _save(figure, path)
