"""Paper-style figures comparing scenarios (PNG, matplotlib's Agg backend).

Every time-history figure has, beside the whole run, a latch-window panel: the time around the
scenarios' latch impacts (from 0.1 s before the first to 0.4 s after the last), where the loads,
the friction and the attitude kick happen. Scenarios are told apart by colour and line style
(where they overlap, the dashed line shows through the solid one); the summary's peaks are
marked on the load figures; hinges are named by the bodies they join (hinge 0 is bus-yoke, as in
``theta[0]``); the motorization ratio's axis spans the values drawn (up to RATIO_CAP times the
required ratio, beyond it marked at the edge). Layouts are constrained, so no label is cut
(:func:`text_outside_canvas` checks).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from solardeploy.modeling.config import MarginsConfig
from solardeploy.modeling.structure import Structure
from solardeploy.runtime.folder_files import Folder
from solardeploy.runtime.integrate import Trajectory
from solardeploy.runtime.metrics import Series, hinge_margins_of
from solardeploy.runtime.report.decimate import columns_for, envelope_indices

if TYPE_CHECKING:  # matplotlib is imported where a PNG is drawn, never for the report's SVG figures
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

Runs = Mapping[str, tuple[Trajectory, Series]]
#: one line style per scenario, in order (with matplotlib's colour cycle)
LINE_STYLES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1, 1, 1)))
#: and one marker per scenario
MARKERS = ("o", "s", "^", "x", "d")
#: the latch window: this long before the first latch event and after the last [s]
WINDOW_BEFORE, WINDOW_AFTER = 0.1, 0.4
#: the figures' resolution [dots per inch] (the decimation's pixel columns follow from it)
DPI = 100
#: the motorization-ratio axis reaches up to this many times the required ratio (larger values are
#: drawn at that edge and marked); below, it reaches the smallest value plotted
RATIO_CAP = 1000.0


def new_figure(rows: int, cols: int, size: tuple[float, float], sharex: bool | str = False,
               layout: str | None = "constrained") -> tuple[Figure, np.ndarray]:
    """A figure of axes on the Agg canvas (no pyplot: nothing global), with a constrained layout;
    ``layout=None``: none (the run's figures take :func:`fixed_layout`, at half the drawing cost)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout=layout, dpi=DPI)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(rows, cols, sharex=sharex, squeeze=False)


#: the fixed layout's allowances [inches]: beside each axes its y tick labels and label, under it its x
#: tick labels (and on the bottom row the x label), right of the last column half a tick label, and
#: the gaps around the measured titles
Y_LABELS_WIDTH, X_TICKS_HEIGHT, X_LABEL_HEIGHT, RIGHT, PAD = 0.95, 0.22, 0.24, 0.32, 0.12


def fixed_layout(fig: Figure) -> None:
    """Place the figure's grid of axes by measured titles and legend and fixed allowances for the
    tick labels, once, without the constrained layout's repeated tick and extent passes (which took
    half of each figure's drawing: 10.4 of 20.5 s over the nine figures of a run, profiled). The
    labels stay on the canvas and apart (:func:`text_outside_canvas`, :func:`overlapping_labels`)."""
    renderer = fig.canvas.get_renderer()
    width, height = fig.get_size_inches()

    def inches(text) -> float:
        if text is None or not text.get_visible() or not text.get_text().strip():
            return 0.0
        return text.get_window_extent(renderer).height / fig.dpi

    axes = [ax for ax in fig.axes if ax.get_subplotspec() is not None]
    rows, cols = axes[0].get_subplotspec().get_gridspec().get_geometry()
    titles = [0.0] * rows
    for ax in axes:
        row = ax.get_subplotspec().rowspan.start
        titles[row] = max(titles[row], inches(ax.title))
    top = PAD + inches(fig._suptitle) + PAD + titles[0] + (PAD if titles[0] else 0.0)
    legend = 0.0
    for box in fig.legends:
        legend = max(legend, box.get_window_extent(renderer).height / fig.dpi)
    bottom = X_TICKS_HEIGHT + X_LABEL_HEIGHT + PAD + legend + (PAD if legend else 0.0)
    labelled_above = any(ax.get_subplotspec().rowspan.start < rows - 1 and inches(ax.xaxis.label) > 0.0
                         for ax in axes)  # x labels on every row (the motorization figure's)
    gap = (X_TICKS_HEIGHT + (X_LABEL_HEIGHT if labelled_above else 0.0) + PAD + max(titles[1:], default=0.0)
           + PAD)
    axes_height = (height - top - bottom - (rows - 1) * gap) / rows
    axes_width = (width - Y_LABELS_WIDTH - RIGHT - (cols - 1) * Y_LABELS_WIDTH) / cols
    fig.subplots_adjust(left=Y_LABELS_WIDTH / width, right=1.0 - RIGHT / width, bottom=bottom / height,
                        top=1.0 - top / height, hspace=gap / axes_height if rows > 1 else 0.0,
                        wspace=Y_LABELS_WIDTH / axes_width if cols > 1 else 0.0)
    for box in fig.legends:  # centred in the bottom margin, under the x labels
        box.set_bbox_to_anchor((0.5, PAD / height), transform=fig.transFigure)


def _drawn_texts(fig: Figure) -> list:
    """The texts a saved figure shows: figure texts, titles, axis labels, annotations, legends,
    and the tick labels of the ticks inside each axis' view (the others are not drawn)."""
    texts = list(fig.texts)
    if fig._suptitle is not None:
        texts.append(fig._suptitle)
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        texts += [ax.title, ax._left_title, ax._right_title, ax.xaxis.label, ax.yaxis.label, *ax.texts]
        if ax.get_legend() is not None:
            texts += ax.get_legend().get_texts()
        for axis in (ax.xaxis, ax.yaxis):
            lo, hi = sorted(axis.get_view_interval())
            for tick in [*axis.get_major_ticks(), *axis.get_minor_ticks()]:
                if lo - 1e-9 * abs(hi - lo) <= tick.get_loc() <= hi + 1e-9 * abs(hi - lo):
                    texts += [t for t in (tick.label1, tick.label2) if t.get_visible()]
    for legend in fig.legends:
        texts += [*legend.get_texts(), legend.get_title()]
    return texts


def overlapping_labels(fig: Figure) -> list[str]:
    """Every pair of the figure's labels (titles, axis labels, annotations and figure texts; the
    tick labels and a legend's entries, laid out by matplotlib, are left out) whose drawn boxes
    intersect, as 'a / b'; empty when none does."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    labels = list(fig.texts) + ([fig._suptitle] if fig._suptitle is not None else [])
    for ax in fig.axes:
        if ax.get_visible():
            labels += [ax.title, ax.xaxis.label, ax.yaxis.label, *ax.texts]
    unique = list({id(t): t for t in labels}.values())  # the suptitle is among fig.texts too
    boxes = [(t.get_text(), t.get_window_extent(renderer)) for t in unique
             if t.get_visible() and t.get_text().strip()]
    return [f"{a!r} / {b!r}" for i, (a, box_a) in enumerate(boxes) for b, box_b in boxes[i + 1:]
            if box_a.overlaps(box_b)]


def text_outside_canvas(fig: Figure) -> list[str]:
    """Every text the figure draws (:func:`_drawn_texts`) that reaches outside its canvas, as
    'text: extent'; empty when no label is cut."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if getattr(fig, "is_svg", False):
        return fig.text_outside()
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    width, height = canvas.get_width_height()
    outside = []
    for text in _drawn_texts(fig):
        if not text.get_visible() or not text.get_text().strip():
            continue
        box = text.get_window_extent(renderer)
        if box.x0 < -0.5 or box.y0 < -0.5 or box.x1 > width + 0.5 or box.y1 > height + 0.5:
            outside.append(f"{text.get_text()!r}: {box}")
    return outside


def _style(i: int, x: np.ndarray) -> dict:
    """Scenario i's line over the abscissa ``x``: its colour (the cycle's), line style, and a marker
    every tenth of the x range, staggered per scenario, so that curves that coincide stay told
    apart. The markers are sample indices (found in O(n)): matplotlib's fractional ``markevery``
    measures the path and takes memory of samples x markers, gigabytes on a chattering curve."""
    x = np.asarray(x, dtype=float)
    marks: list[int] = []
    if x.size:
        rising = np.maximum.accumulate(x)
        span = rising[-1] - rising[0]
        at = rising[0] + span * np.arange(0.02 + 0.023 * i, 1.0, 0.1)
        marks = sorted(set(np.minimum(np.searchsorted(rising, at), x.size - 1).tolist())) if span > 0 else [0]
    return {"color": f"C{i % 10}", "ls": LINE_STYLES[i % len(LINE_STYLES)], "lw": 1.2 if i == 0 else 1.0,
            "marker": MARKERS[i % len(MARKERS)], "ms": 3.5, "markevery": marks, "markerfacecolor": "none"}


def _short(label: str) -> str:
    """'(2)' of '(2) friction, no control' (the label itself when it has no number)."""
    return label.split(" ", 1)[0] if label.startswith("(") else label


def _peak_list(ax: Axes, peaks: list[tuple[str, float, str]]) -> None:
    """The scenarios' peaks as a list in the axes' upper left corner, one line each in its colour:
    stacked, so no two labels overlap, whatever the values."""
    for j, (label, value, colour) in enumerate(peaks):
        ax.text(0.01, 0.97 - 0.12 * j, f"{_short(label)} peak {value:.4g}", transform=ax.transAxes,
                ha="left", va="top", fontsize=7, color=colour,
                bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.7, "pad": 0.5})


def _figure_legend(fig: Figure, ax: Axes, note: str | None = None) -> None:
    """One legend for the figure, under it (outside every axes: it hides no curve or label), with
    ``note`` as its title; then the figure's layout (constrained, or :func:`fixed_layout`)."""
    handles, labels = ax.get_legend_handles_labels()
    if getattr(fig, "is_svg", False):  # laid out by itself (runtime/report/svg_figure.py)
        fig.legend(handles, labels, ncol=min(len(labels), 3), title=note)
        return
    if fig.get_layout_engine() is None:
        fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 3), fontsize=7, title=note,
                   title_fontsize=7)
        fixed_layout(fig)
        return
    legend = fig.legend(handles, labels, loc="outside lower center", ncol=min(len(labels), 3), fontsize=7,
                        title=note, title_fontsize=7)
    legend.set_in_layout(True)


def _title(ax: Axes, text: str) -> None:
    ax.set_title(text, fontsize=9)


def _plot_whole(ax: Axes, t: np.ndarray, y: np.ndarray, i: int, label: str, panels_across: int) -> Line2D:
    """Scenario i's series over the whole run, decimated to the axes' pixel columns by the
    extremum-preserving rule (runtime/report/decimate.py: every plotted peak is the data's)."""
    fig = ax.get_figure()
    idx = envelope_indices(t, y, columns_for(fig.get_figwidth(), DPI, panels_across))
    return ax.plot(t[idx], y[idx], label=label, **_style(i, t[idx]))[0]


def _plot_window(ax: Axes, t: np.ndarray, y: np.ndarray, i: int, label: str,
                 window: tuple[float, float] | None, panels_across: int) -> Line2D:
    """Scenario i's series in the latch window at full resolution (every sample in it, and one
    either side so the line reaches the window's edges); without a window as the whole run's."""
    if window is None:
        return _plot_whole(ax, t, y, i, label, panels_across)
    first = max(int(np.searchsorted(t, window[0], side="left")) - 1, 0)
    last = min(int(np.searchsorted(t, window[1], side="right")) + 1, t.size)
    return ax.plot(t[first:last], y[first:last], label=label, **_style(i, t[first:last]))[0]


def _save(fig: Figure, folder: Folder, name: str) -> Path:
    if getattr(fig, "is_svg", False):
        return folder.write_text(svg_name(name), fig.to_svg())
    for ax in fig.axes:
        if ax.get_visible():
            ax.grid(True, alpha=0.3)
    return folder.write(name, lambda fh: fig.savefig(fh, format="png", dpi=DPI,
                                                     pil_kwargs={"compress_level": 3}))


def latch_window(runs: Runs, hinge: int | None = None) -> tuple[float, float] | None:
    """The time window around the latch events of ``hinge`` (every hinge: None) over the runs."""
    times = []
    for tr, _ in runs.values():
        lt = tr.latch_time if hinge is None else tr.latch_time[hinge:hinge + 1]
        times += [float(t) for t in lt if np.isfinite(t)]
    if not times:
        return None
    return max(0.0, min(times) - WINDOW_BEFORE), max(times) + WINDOW_AFTER


def _zoom(ax: Axes, window: tuple[float, float] | None, tr_end: float) -> None:
    if window is None:
        ax.text(0.5, 0.5, "no latch event", transform=ax.transAxes, ha="center", va="center", fontsize=8)
        return
    lo, hi = window[0], min(window[1], tr_end)
    ax.set_xlim(lo, hi)
    ys = [line.get_ydata()[(line.get_xdata() >= lo) & (line.get_xdata() <= hi)] for line in ax.get_lines()]
    ys = [y for y in ys if y.size]
    if ys:
        low, high = float(min(y.min() for y in ys)), float(max(y.max() for y in ys))
        pad = 0.05 * (high - low) or 0.05 * max(abs(high), 1e-12)
        ax.set_ylim(low - pad, high + pad)
    _title(ax, f"latch window {lo:.2f}-{hi:.2f} s")


def _mark_engagements(ax: Axes, runs: Runs, hinge: int | None, level: float | None = None) -> None:
    """The latch window's marks: each run's engagement time of ``hinge`` (every hinge: None), a
    dotted line in the run's colour, and with ``level`` the engagement angle x2 [deg] (dashed);
    the window's limits are kept."""
    x_lim, y_lim = ax.get_xlim(), ax.get_ylim()
    for i, (tr, _) in enumerate(runs.values()):
        times = tr.latch_time if hinge is None else tr.latch_time[hinge:hinge + 1]
        for t in times[np.isfinite(times)]:
            ax.axvline(float(t), color=f"C{i}", ls=":", lw=0.8)
    if level is not None:
        ax.axhline(level, color="0.3", ls="--", lw=0.7)
        ax.annotate("x2 (engages)", (x_lim[0], level), xytext=(2, 2), textcoords="offset points", fontsize=6,
                    color="0.3")
    ax.set_xlim(x_lim)
    ax.set_ylim(y_lim)


def per_hinge_figure(runs: Runs, *, title: str, ylabel: str, values, peaks: bool = False,
                     levels: Callable[[Series], np.ndarray] | None = None,
                     canvas: Callable = new_figure) -> Figure:
    """One row per hinge: the whole run (left) and its latch window (right, the engagement times
    marked; with ``levels``, a per-hinge level such as the engagement angle too); with two wings the
    wings side by side, a row per hinge position (wing 1's two columns, then wing 2's)."""
    structure = _structure(runs)
    n_h, wings = structure.n_hinges, structure.wings
    rows = structure.hinges_per_wing
    fig, axes = canvas(rows, 2 * wings, (11.0 * wings, 2.3 * rows + 0.6), layout=None)
    fig.suptitle(title)
    end = min(float(tr.t[-1]) for tr, _ in runs.values())
    for k in range(n_h):
        w, row = divmod(k, rows)
        whole, zoom = axes[row][2 * w], axes[row][2 * w + 1]
        listed = []
        window = latch_window(runs, k)
        for i, (label, (tr, s)) in enumerate(runs.items()):
            y = values(tr, s)[:, k]
            lines = (_plot_whole(whole, tr.t, y, i, label, 2 * wings),
                     _plot_window(zoom, tr.t, y, i, label, window, 2 * wings))
            if peaks:
                j = int(np.argmax(y))
                for ax, line in zip((whole, zoom), lines, strict=True):
                    ax.plot(tr.t[j], y[j], marker="v", ms=5, color=line.get_color(), ls="none")
                listed.append((label, float(np.max(y)), lines[0].get_color()))
        if listed:
            _peak_list(whole, listed)
            low, high = whole.get_ylim()
            whole.set_ylim(low, high + 0.12 * len(listed) * (high - low))  # room for the list above the curves
        _title(whole, structure.label(k))
        whole.set_ylabel(ylabel)
        _zoom(zoom, window, end)
        first = next(iter(runs.values()))[1]
        _mark_engagements(zoom, runs, k, float(levels(first)[k]) if levels else None)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    _figure_legend(fig, axes[0][0])
    return fig


def per_panel_figure(runs: Runs, *, title: str, ylabel: str, values, peaks: bool = False,
                     canvas: Callable = new_figure) -> Figure:
    """Flexible panels: one row per panel, the whole run (left) and the latch window of the panel's
    hinge (right, its engagement times marked); ``values(tr)`` gives one column per panel."""
    structure = _structure(runs)
    panel_hinges = structure.panel_hinges
    fig, axes = canvas(len(panel_hinges), 2, (11.0, 2.3 * len(panel_hinges) + 0.6), layout=None)
    fig.suptitle(title)
    end = min(float(tr.t[-1]) for tr, _ in runs.values())
    for row, k in enumerate(panel_hinges):
        whole, zoom = axes[row]
        listed = []
        window = latch_window(runs, k)
        for i, (label, (tr, _)) in enumerate(runs.items()):
            y = values(tr)[:, row]
            line = _plot_whole(whole, tr.t, y, i, label, 2)
            _plot_window(zoom, tr.t, y, i, label, window, 2)
            if peaks:
                j = int(np.argmax(np.abs(y)))
                whole.plot(tr.t[j], y[j], marker="v", ms=5, color=line.get_color(), ls="none")
                listed.append((label, float(np.max(np.abs(y))), line.get_color()))
        if listed:
            _peak_list(whole, listed)
            low, high = whole.get_ylim()
            whole.set_ylim(low, high + 0.12 * len(listed) * (high - low))
        _title(whole, f"{structure.panel_label(k)} (hinge {k})")
        whole.set_ylabel(ylabel)
        _zoom(zoom, window, end)
        _mark_engagements(zoom, runs, k)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    _figure_legend(fig, axes[0][0])
    return fig


def _root_section(tr: Trajectory, name: str) -> np.ndarray:
    """A per-section panel series at each panel's root (section 0)."""
    values = tr[name]
    return values[:, :: values.shape[1] // tr["panel_tip_deflection"].shape[1]]


def per_axis_figure(runs: Runs, *, title: str, ylabel: str, values, canvas: Callable = new_figure) -> Figure:
    """One row per bus axis x, y, z: the whole run (left) and the latch window of every hinge (right)."""
    fig, axes = canvas(3, 2, (11.0, 7.2), layout=None)
    fig.suptitle(title)
    end = min(float(tr.t[-1]) for tr, _ in runs.values())
    window = latch_window(runs)
    for a in range(3):
        whole, zoom = axes[a]
        for i, (label, (tr, s)) in enumerate(runs.items()):
            y = values(tr, s)[:, a]
            _plot_whole(whole, tr.t, y, i, label, 2)
            _plot_window(zoom, tr.t, y, i, label, window, 2)
        whole.set_ylabel(f"{ylabel} {'xyz'[a]}")
        _zoom(zoom, window, end)
        _mark_engagements(zoom, runs, None)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    _figure_legend(fig, axes[0][0])
    return fig


def _fixed_bus(runs: Runs) -> bool:
    """The runs' bus is clamped (bus.fixed: the state has no bus blocks)."""
    tr = next(iter(runs.values()))[0]
    quat = tr.state_blocks.get("quat")
    return quat is None or quat.stop == quat.start


def energy_momentum_figure(runs: Runs, canvas: Callable = new_figure) -> Figure:
    """T + V, |p| and |H_cm| over time. A free-floating bus conserves p (and H_cm without control):
    what they show is the integrator's error, largest at the latch impacts, given in the titles; on
    a clamped bus (a ground test) they are the array's, changed by the rig's force and moment."""
    fig, axes = canvas(3, 1, (9.0, 8.0), sharex=True, layout=None)
    axes = axes[:, 0]
    fig.suptitle("Energy and momentum")
    drift_p, drift_h = 0.0, 0.0
    for i, (label, (tr, s)) in enumerate(runs.items()):
        p = np.linalg.norm(s.linear_momentum, axis=1)
        h = np.linalg.norm(s.angular_momentum, axis=1)
        drift_p = max(drift_p, float(p.max()))
        if not np.any(tr["tau_c"]):  # without control H_cm is conserved too
            drift_h = max(drift_h, float(h.max()))
        for ax, y in zip(axes, (s.kinetic + s.potential, p, h), strict=True):
            _plot_whole(ax, tr.t, y, i, label, 1)
    axes[0].set_ylabel("T + V [J]")
    axes[1].set_ylabel("|p| [kg m/s]")
    axes[2].set_ylabel("|H_cm| [kg m^2/s]")
    _title(axes[0], "total energy (falls by the friction, latch and control work, and the flexible "
                    "panels' damping)")
    if _fixed_bus(runs):
        _title(axes[1], f"linear momentum of the array (the bus is clamped): the rig's impulse on it, "
                        f"at most {drift_p:.2g} kg m/s")
        _title(axes[2], "angular momentum of the array about its CoM: changed by the rig's moment")
    else:
        _title(axes[1], f"linear momentum, conserved (free-floating): its largest value, "
                        f"{drift_p:.2g} kg m/s,\nis the integrator's error at the latch impacts")
        _title(axes[2], f"angular momentum about the system CoM: conserved without control (at most "
                        f"{drift_h:.2g} kg m^2/s),\nchanged by the control torque with it")
    axes[2].set_xlabel("t [s]")
    _figure_legend(fig, axes[0])
    return fig


def _hinge_angles(tr: Trajectory, s: Series) -> np.ndarray:
    return np.degrees(s.hinge_angle)


#: every figure: file name and how to make it from the runs and the margins configuration
FIGURES: dict[str, Callable[..., Figure]] = {
    "hinge_angles.png": lambda runs, m, canvas=new_figure: per_hinge_figure(
        runs, title="Hinge angles", ylabel="theta [deg]", values=_hinge_angles,
        levels=lambda s: np.degrees(s.engage_angle), canvas=canvas),
    "bus_attitude.png": lambda runs, m, canvas=new_figure: per_axis_figure(
        runs, title="Bus attitude error (rotation vector)", ylabel="e [deg]",
        values=lambda tr, s: np.degrees(s.attitude_error), canvas=canvas),
    "control_torque.png": lambda runs, m, canvas=new_figure: per_axis_figure(
        runs, title="Control torque on the bus", ylabel="tau_c [N m]", values=lambda tr, s: tr["tau_c"],
        canvas=canvas),
    "friction_torque.png": lambda runs, m, canvas=new_figure: per_hinge_figure(
        runs, title="Hinge friction torque", ylabel="T_f [N m]", values=lambda tr, s: tr["tau_friction"],
        canvas=canvas),
    # the loads as peaks held over each sample interval: the latch impacts last milliseconds and
    # would fall between the samples of the plain series
    "hinge_radial_load.png": lambda runs, m, canvas=new_figure: per_hinge_figure(
        runs, title="Hinge radial load |F_r| (peak per 0.01 s interval)", ylabel="[N]",
        values=lambda tr, s: tr["radial_load_peak"], peaks=True, canvas=canvas),
    "hinge_axial_load.png": lambda runs, m, canvas=new_figure: per_hinge_figure(
        runs, title="Hinge axial load |F_a| (peak per 0.01 s interval)", ylabel="[N]",
        values=lambda tr, s: tr["axial_load_peak"], peaks=True, canvas=canvas),
    "hinge_bending_moment.png": lambda runs, m, canvas=new_figure: per_hinge_figure(
        runs, title="Hinge bending moment |M_b| (peak per 0.01 s interval)", ylabel="[N m]",
        values=lambda tr, s: tr["bending_moment_peak"], peaks=True, canvas=canvas),
    "panel_deflection.png": lambda runs, m, canvas=new_figure: per_panel_figure(
        runs, title="Flexible panels: out-of-plane tip deflection", ylabel="[mm]",
        values=lambda tr: 1e3 * tr["panel_tip_deflection"], peaks=True, canvas=canvas),
    "panel_root_bending_moment.png": lambda runs, m, canvas=new_figure: per_panel_figure(
        runs, title="Flexible panels: root bending moment about a_k (peak per 0.01 s interval)", ylabel="[N m]",
        values=lambda tr: _root_section(tr, "panel_bending_moment_peak"), peaks=True, canvas=canvas),
    "energy_momentum.png": lambda runs, m, canvas=new_figure: energy_momentum_figure(runs, canvas=canvas),
    "motorization_margin.png": lambda runs, m, canvas=new_figure: motorization_figure(runs, m, canvas=canvas),
}


def svg_name(name: str) -> str:
    """The SVG file of a figure named by its PNG ('hinge_angles.png' -> 'hinge_angles.svg')."""
    return name.removesuffix(".png") + ".svg"


def _draw(name: str, runs: Runs, margins: MarginsConfig, folder: Folder, svg: bool = False) -> Path:
    """Figure ``name`` written into ``folder``: as its PNG (matplotlib), or with ``svg`` as SVG text
    drawn by runtime/report/svg_figure.py (no plotting library: the report's figures)."""
    if svg:
        from solardeploy.runtime.report.svg_figure import new_svg_figure

        return _save(FIGURES[name](runs, margins, new_svg_figure), folder, name)
    return _save(FIGURES[name](runs, margins), folder, name)


def motorization_figure(runs: Runs, margins: MarginsConfig, canvas: Callable = new_figure) -> Figure:
    """The motorization ratio along each hinge's travel (start to first latch), log scale, the
    required ratio dashed. The axis spans the plotted values and the required ratio (above
    RATIO_CAP times the required ratio, values are drawn at that edge and marked ^); a run without
    friction (no resistance: an unbounded ratio) is left out, and a note says so."""
    n_h = next(iter(runs.values()))[0]["tau_friction"].shape[1]
    cols = min(n_h, 2)
    rows = (n_h + cols - 1) // cols
    fig, axes = canvas(rows, cols, (5.6 * cols, 2.9 * rows + 0.9), layout=None)
    axes = axes.flat
    for ax in axes[n_h:]:
        ax.set_visible(False)
    fig.suptitle("Motorization ratio along the travel (drive / factored resistance)")
    required = margins.required_ratio
    cap = RATIO_CAP * required
    left_out, curves = [], []
    for i, (label, (tr, s)) in enumerate(runs.items()):
        if not np.any(tr["tau_friction"]):
            left_out.append(label)
            continue
        for k, m in enumerate(hinge_margins_of(tr, s, margins)):
            finite = ~np.isnan(m.ratio)
            if finite.any():
                curves.append((i, label, k, np.degrees(m.theta[finite]), m.ratio[finite]))
    shown = [r[np.isfinite(r)] for *_, r in curves]
    values = np.concatenate(shown) if shown else np.array([required])
    lo = min(float(values.min()), required) / 1.6
    above = any(np.any(r > cap) for *_, r in curves)  # drawn at the cap (an infinite ratio too)
    hi = 1.6 * (cap if above else max(float(values.max()), required))
    for i, label, k, x, r in curves:
        line = axes[k].semilogy(x, np.minimum(r, cap), label=label, **_style(i, x))[0]
        beyond = r > cap
        if beyond.any():
            axes[k].plot(x[beyond], np.full(int(beyond.sum()), cap), marker="^", ms=3, ls="none",
                         color=line.get_color())
    for k, ax in enumerate(axes[:n_h]):
        ax.axhline(required, color="k", ls="--", lw=1, label="required")
        ax.set_ylim(lo, hi)
        _title(ax, _structure(runs).label(k))
        ax.set_ylabel("ratio (above the cap: ^)")
        ax.set_xlabel("theta [deg]")
    note = (f"left out: {', '.join(left_out)} (no friction: nothing resists the drive, the ratio is unbounded)"
            if left_out else None)
    _figure_legend(fig, axes[0], note)
    return fig


def _structure(runs: Runs) -> Structure:
    """The runs' structure (one configuration: every run's the same)."""
    tr, series = next(iter(runs.values()))
    base = Structure.from_hinges(tr["tau_friction"].shape[1], series.wings)
    if "panel_tip_deflection" not in tr.outputs:
        return base
    joints = tr["panel_bending_moment"].shape[1] // tr["panel_tip_deflection"].shape[1] - 1
    return Structure(base.wings, base.panels, base.fixed_base, joints)


#: the figures of the bus's motion and control, which a clamped bus (bus.fixed, a ground test) has none of
BUS_FIGURES = ("bus_attitude.png", "control_torque.png")
#: the figures of flexible panels, which rigid panels have none of
PANEL_FIGURES = ("panel_deflection.png", "panel_root_bending_moment.png")


def figure_jobs(runs: Runs, folder: Folder, margins: MarginsConfig, fixed_base: bool = False,
                formats: tuple[str, ...] = ("svg",)) -> list[Callable[[], Path]]:
    """One zero-argument job per figure of :data:`FIGURES` (without :data:`BUS_FIGURES` for a
    clamped bus) and format ("svg": the report's, drawn without a plotting library; "png":
    matplotlib's, for slides), each writing its file into ``folder``."""
    flexible = "panel_tip_deflection" in next(iter(runs.values()))[0].outputs
    names = [name for name in FIGURES
             if not (fixed_base and name in BUS_FIGURES) and (flexible or name not in PANEL_FIGURES)]
    return [partial(_draw, name, runs, margins, folder, kind == "svg") for kind in formats for name in names]
