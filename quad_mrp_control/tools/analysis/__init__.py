"""Analysis of a recorded flight: read a bag (or the core's log), compute metrics, draw the paper's figures.

* :mod:`.series`: :func:`series_from_bag`, :func:`series_from_core_log` → :class:`Series`
* :mod:`.metrics`: pure functions on arrays, :func:`compute_metrics`, :func:`run_summary` (the
  figures of every run summary: the scenario CLI's, the launcher's, analyze's, by one key set)
* :mod:`.figures`: :func:`make_figures` (PNG files modelled on the paper's Figs. 5–12)

The command line is :mod:`quad_mrp_control.analyze`.
"""

from .metrics import compute_metrics, derived, run_summary
from .series import BagError, Channel, Series, series_from_bag, series_from_core_log

__all__ = [
    "BagError",
    "Channel",
    "Series",
    "compute_metrics",
    "derived",
    "run_summary",
    "series_from_bag",
    "series_from_core_log",
]
