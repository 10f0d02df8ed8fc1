"""Extremum-preserving decimation of a time series for display (no plotting library).

A line chart shows one pixel column per slice of the time axis; within a column, the line reaches
from the column's smallest to its largest value and joins its first and last samples to the
neighbouring columns. Keeping exactly those four samples per column (first, last, minimum,
maximum: the M4 aggregation of Jugel et al., "M4: a visualization-oriented time series data
aggregation", PVLDB 7(10), 2014) draws the same picture as every sample, and every peak of the
plotted line is a peak of the data, exactly (the kept samples are data samples, not averages).
"""

from __future__ import annotations

import numpy as np

#: below this many samples per pixel column a series is drawn as it is (decimation gains nothing)
SAMPLES_PER_COLUMN = 4


def envelope_indices(t: np.ndarray, y: np.ndarray, columns: int) -> np.ndarray:
    """Indices (increasing) of the samples of y(t) to draw on ``columns`` pixel columns spanning
    t's range: per column the first, the last, the smallest and the largest sample. Every sample
    whose value is not finite is kept (a gap stays a gap). A series with fewer than
    SAMPLES_PER_COLUMN samples per column, or whose times are not non-decreasing, is kept whole.

    ``t`` [s] and ``y`` are 1-D of one length; ``columns`` >= 1."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.shape != y.shape or t.ndim != 1:
        raise ValueError(f"envelope_indices: t {t.shape} and y {y.shape} must be 1-D of one length")
    if not (isinstance(columns, int | np.integer) and columns >= 1):
        raise ValueError(f"envelope_indices: columns = {columns!r}: must be an integer >= 1")
    n = t.size
    if n <= SAMPLES_PER_COLUMN * columns or not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        return np.arange(n)
    span = t[-1] - t[0]
    if span <= 0:
        return np.arange(n)
    column = np.minimum(((t - t[0]) / span * columns).astype(np.int64), columns - 1)
    starts = np.flatnonzero(np.r_[True, column[1:] != column[:-1]])
    ends = np.r_[starts[1:] - 1, n - 1]
    finite = np.isfinite(y)
    # within each column the samples by value (non-finite ones last): its first is the minimum and
    # its last finite one the maximum
    order = np.lexsort((np.where(finite, y, np.inf), ~finite, column))
    ranked_column = column[order]
    group_start = np.flatnonzero(np.r_[True, ranked_column[1:] != ranked_column[:-1]])
    finite_count = np.add.reduceat(finite[order].astype(np.int64), group_start)
    has_finite = finite_count > 0
    minimum = order[group_start[has_finite]]
    maximum = order[(group_start + finite_count - 1)[has_finite]]
    keep = np.concatenate([starts, ends, minimum, maximum, np.flatnonzero(~finite)])
    return np.unique(keep)


def columns_for(width_inches: float, dpi: float, panels_across: int) -> int:
    """The pixel columns of one of ``panels_across`` axes side by side on a figure ``width_inches``
    wide at ``dpi`` (the figure's whole width per axes: an upper bound, never too few)."""
    return max(1, int(np.ceil(width_inches * dpi / max(panels_across, 1))))
