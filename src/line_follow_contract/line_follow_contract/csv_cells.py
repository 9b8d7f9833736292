"""
How every CSV file of the workspace writes a value: one rule, so one reader reads them all.

``episodes.csv``, ``eval.csv``, ``monitor.csv``, the monitor's summaries and the report's
``results.csv`` all write a number the way :func:`csv_cell` does: NaN (a value nobody could
know: no ground truth, no update yet, a lap never completed) as ``nan``, which ``float()``
reads back; other floats with 6 significant digits; integers and booleans as integers.
"""

import math


def csv_cell(value) -> str:
    """Return the CSV text of ``value``: ``nan``, 6 significant digits, an integer, or str."""
    if isinstance(value, int):
        return str(int(value))
    if isinstance(value, float):
        return 'nan' if math.isnan(value) else f'{value:.6g}'
    return str(value)
