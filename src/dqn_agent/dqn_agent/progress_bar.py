"""The status line of ``ros2 run dqn_agent train``: progress, speed and signs of a bad policy."""

import math
import sys
import time

from .training import TrainingSession


class ProgressBar:
    """One status line: a live bar on a terminal, a log line every 10 s otherwise."""

    def __init__(self, stream=sys.stderr, enabled: bool = True):
        self._stream = stream
        self._live = enabled and stream.isatty()
        self._enabled = enabled
        self._last_log = 0.0

    def show(self, session: TrainingSession) -> None:
        """Draw the current progress, after the session's notices (shown even without a bar)."""
        for notice in session.take_notices():
            self.message(notice)
        if not self._enabled:
            return
        progress, health = session.progress(), session.health
        share = progress.steps / max(progress.total_steps, 1)
        eta = '--:--' if not math.isfinite(progress.eta_s) else \
            time.strftime('%H:%M:%S', time.gmtime(progress.eta_s))
        line = (f'{share:6.1%} | step {progress.steps:,}/{progress.total_steps:,} | '
                f'ep {progress.episodes} | eps {progress.epsilon:.2f} | '
                f'avg R {progress.mean_reward:7.2f} | {progress.steps_per_s:5.1f} steps/s | '
                f'ETA {eta} | fwd {health.forward_share:.0%} | '
                f'progress {health.progress_m:.1f} m'
                + (f' | {progress.evaluation}' if progress.evaluation else ''))
        if self._live:
            width = 28
            filled = int(share * width)
            self._write('\r[' + '#' * filled + '.' * (width - filled) + '] ' + line + '\033[K')
        elif time.monotonic() - self._last_log >= 10.0:
            self._last_log = time.monotonic()
            self._write(line + '\n')
        if health.warning:
            self.message(f'WARNING: {health.warning}', throttle_s=60.0)

    def message(self, text: str, throttle_s: float = 0.0) -> None:
        """Print a message on its own line without breaking the bar."""
        now = time.monotonic()
        if throttle_s and now - getattr(self, '_last_message', -math.inf) < throttle_s:
            return
        self._last_message = now
        self._write(('\r\033[K' if self._live else '') + text + '\n')

    def _write(self, text: str) -> None:
        # A closed terminal (SIGHUP) must not stop the save that follows.
        try:
            self._stream.write(text)
            self._stream.flush()
        except OSError:
            pass
