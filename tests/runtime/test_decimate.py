"""The figures' extremum-preserving decimation (runtime/report/decimate.py): on a chattering
series and on a real latch window, every plotted peak is the data's, exactly."""

from __future__ import annotations

import numpy as np
import pytest

from solardeploy.runtime.report.decimate import SAMPLES_PER_COLUMN, envelope_indices


def _column_extremes(t, y, columns, idx):
    column = np.minimum(((t - t[0]) / (t[-1] - t[0]) * columns).astype(int), columns - 1)
    for c in np.unique(column):
        in_column = column == c
        kept = in_column[idx]
        yield c, y[in_column], y[idx][kept]


def test_a_chattering_series_keeps_every_column_extreme_and_both_ends():
    """400001 samples of a sine with a +-1e4 chatter and isolated spikes, on 500 columns: at most 4
    samples a column; in every column the kept samples' minimum and maximum are the data's, exactly;
    the first and last samples stay; non-finite samples stay (gaps)."""
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 40.0, 400001)
    y = np.sin(t) + 1e4 * (-1.0) ** np.arange(t.size) * (rng.random(t.size) < 0.01)
    y[rng.integers(0, t.size, 20)] = rng.normal(0, 1e6, 20)
    y[12345] = np.nan
    idx = envelope_indices(t, y, 500)
    assert np.all(np.diff(idx) > 0) and idx[0] == 0 and idx[-1] == t.size - 1
    assert idx.size <= SAMPLES_PER_COLUMN * 500 + 1
    assert 12345 in idx
    finite = np.isfinite(y)
    assert np.nanmax(y[idx]) == y[finite].max() and np.nanmin(y[idx]) == y[finite].min()
    for c, data, kept in _column_extremes(t, y, 500, idx):
        data, kept = data[np.isfinite(data)], kept[np.isfinite(kept)]
        assert kept.max() == data.max() and kept.min() == data.min(), c


def test_a_short_or_unordered_series_is_kept_whole_and_bad_arguments_are_named():
    t = np.linspace(0.0, 1.0, 100)
    assert np.array_equal(envelope_indices(t, np.cos(t), 500), np.arange(100))
    assert np.array_equal(envelope_indices(t[::-1].copy(), np.cos(t), 2), np.arange(100))
    with pytest.raises(ValueError, match="columns = 0: must be an integer >= 1"):
        envelope_indices(t, t, 0)
    with pytest.raises(ValueError, match="must be 1-D of one length"):
        envelope_indices(t, t[:5], 10)


@pytest.mark.parametrize("kind", ["svg", "png"])
def test_the_load_figure_plots_the_peaks_of_the_data_and_the_latch_window_in_full(kind):
    """The default friction run's hinge radial-load figure (4001 samples on 550 columns: decimated),
    as the report's SVG and as matplotlib's PNG: each whole-run line's maximum and minimum equal the
    series', exactly, with fewer samples than the series; each latch-window line holds every sample
    of the series in the window."""
    from solardeploy.modeling.config import load_config
    from solardeploy.runtime.integrate import IntegratorOptions
    from solardeploy.runtime.metrics import derived_series
    from solardeploy.runtime.model_store import find_model
    from solardeploy.runtime.report.figures import FIGURES, latch_window, new_figure
    from solardeploy.runtime.report.svg_figure import new_svg_figure
    from solardeploy.runtime.scenarios import SCENARIOS, run_scenario, scenario_parameters

    cfg = load_config()
    model = find_model(cfg)
    sc = SCENARIOS["friction"]
    tr = run_scenario(cfg, sc, IntegratorOptions())
    runs = {sc.title: (tr, derived_series(model, scenario_parameters(cfg, model, sc), tr))}
    fig = FIGURES["hinge_radial_load.png"](runs, cfg.margins, new_svg_figure if kind == "svg" else new_figure)
    data = tr["radial_load_peak"]
    for k in range(model.n_hinges):
        whole, zoom = fig.axes[2 * k], fig.axes[2 * k + 1]
        line = next(ln for ln in whole.get_lines() if ln.get_label() == sc.title)
        assert len(line.get_ydata()) < len(tr.t)
        assert line.get_ydata().max() == data[:, k].max() and line.get_ydata().min() == data[:, k].min()
        lo, hi = latch_window(runs, k)
        inside = (tr.t >= lo) & (tr.t <= hi)
        window_line = next(ln for ln in zoom.get_lines() if ln.get_label() == sc.title)
        x = np.asarray(window_line.get_xdata())
        assert set(tr.t[inside]) <= set(x)
        assert np.asarray(window_line.get_ydata()).max() >= data[inside, k].max()
