"""Paper-style figures comparing scenarios on shared axes (PNG, matplotlib's Agg backend)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from functools import partial
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from solardeploy.modeling.config import MarginsConfig
from solardeploy.runtime.integrate import Trajectory
from solardeploy.runtime.metrics import Series, hinge_margins_of

Runs = Mapping[str, tuple[Trajectory, Series]]


def _figure(rows: int, cols: int, size: tuple[float, float]) -> tuple[Figure, np.ndarray]:
    """A figure of shared-x axes on the Agg canvas (no pyplot: nothing global, cheaper to import)."""
    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(rows, cols, sharex=True, squeeze=False)


def _title(ax: Axes, text: str) -> None:
    # a fixed y skips matplotlib's automatic title placement, which costs ~30 ms per axes
    ax.set_title(text, y=1.0, pad=3, fontsize=9)


def _grid(n: int, title: str) -> tuple[Figure, np.ndarray]:
    cols = min(n, 2)
    rows = (n + cols - 1) // cols
    fig, axes = _figure(rows, cols, (6.2 * cols, 3.0 * rows))
    fig.suptitle(title)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    return fig, axes.flat


def _save(fig: Figure, path: Path) -> Path:
    for ax in fig.axes:
        if ax.get_visible():
            ax.grid(True, alpha=0.3)
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.08, top=0.9, wspace=0.28, hspace=0.35)
    fig.savefig(path, dpi=100, pil_kwargs={"compress_level": 3})
    return path


def _per_hinge(runs: Runs, path: Path, *, title: str, ylabel: str, values) -> Path:
    n_h = next(iter(runs.values()))[0].tau_friction.shape[1]
    fig, axes = _grid(n_h, title)
    for k, ax in enumerate(axes[:n_h]):
        for label, (tr, s) in runs.items():
            ax.plot(tr.t, values(tr, s)[:, k], label=label, lw=1)
        _title(ax, f"hinge {k + 1}")
        ax.set_ylabel(ylabel)
    axes[0].legend(fontsize=7)
    for ax in axes[max(0, n_h - 2):n_h]:
        ax.set_xlabel("t [s]")
    return _save(fig, path)


def _per_axis(runs: Runs, path: Path, *, title: str, ylabel: str, values) -> Path:
    fig, axes = _figure(3, 1, (7.5, 7.0))
    axes = axes[:, 0]
    fig.suptitle(title)
    for i, ax in enumerate(axes):
        for label, (tr, s) in runs.items():
            ax.plot(tr.t, values(tr, s)[:, i], label=label, lw=1)
        ax.set_ylabel(f"{ylabel} {'xyz'[i]}")
    axes[0].legend(fontsize=7)
    axes[-1].set_xlabel("t [s]")
    return _save(fig, path)


def _energy_momentum(runs: Runs, path: Path) -> Path:
    fig, axes = _figure(3, 1, (7.5, 7.5))
    axes = axes[:, 0]
    fig.suptitle("Energy and momentum")
    for label, (tr, s) in runs.items():
        axes[0].plot(tr.t, s.kinetic + s.potential, label=f"{label}: T + V", lw=1)
        axes[1].plot(tr.t, np.linalg.norm(s.linear_momentum, axis=1), label=label, lw=1)
        axes[2].plot(tr.t, np.linalg.norm(s.angular_momentum, axis=1), label=label, lw=1)
    axes[0].set_ylabel("T + V [J]")
    axes[1].set_ylabel("|p| [kg m/s]")
    axes[2].set_ylabel("|H_cm| [kg m^2/s]")
    axes[2].set_xlabel("t [s]")
    axes[0].legend(fontsize=7)
    return _save(fig, path)


def _hinge_angles(tr: Trajectory, s: Series) -> np.ndarray:
    return np.degrees(s.hinge_angle)


#: every figure: file name and how to draw it
FIGURES: tuple[tuple[str, Callable[[Runs, Path], Path]], ...] = (
    ("hinge_angles.png", partial(_per_hinge, title="Hinge angles", ylabel="theta [deg]",
                                 values=_hinge_angles)),
    ("bus_attitude.png", partial(_per_axis, title="Bus attitude error (rotation vector)", ylabel="e [deg]",
                                 values=lambda tr, s: np.degrees(s.attitude_error))),
    ("control_torque.png", partial(_per_axis, title="Control torque on the bus", ylabel="tau_c [N m]",
                                   values=lambda tr, s: tr.tau_c)),
    ("friction_torque.png", partial(_per_hinge, title="Hinge friction torque", ylabel="T_f [N m]",
                                    values=lambda tr, s: tr.tau_friction)),
    # the loads as peaks held over each sample interval: the latch impacts last milliseconds and
    # would fall between the samples of the plain series
    ("hinge_radial_load.png", partial(_per_hinge, title="Hinge radial load |F_r| (peak per 0.01 s interval)",
                                      ylabel="[N]", values=lambda tr, s: tr.radial_load_held)),
    ("hinge_axial_load.png", partial(_per_hinge, title="Hinge axial load |F_a| (peak per 0.01 s interval)",
                                     ylabel="[N]", values=lambda tr, s: tr.axial_load_held)),
    ("hinge_bending_moment.png", partial(_per_hinge,
                                         title="Hinge bending moment |M_b| (peak per 0.01 s interval)",
                                         ylabel="[N m]", values=lambda tr, s: tr.bending_moment_held)),
    ("energy_momentum.png", _energy_momentum),
)


def _motorization(runs: Runs, path: Path, margins: MarginsConfig) -> Path:
    """The motorization ratio along each hinge's travel (start to first latch), log scale, with
    the required ratio."""
    n_h = next(iter(runs.values()))[0].tau_friction.shape[1]
    fig, axes = _grid(n_h, "Motorization ratio along the travel (drive / factored resistance)")
    for label, (tr, s) in runs.items():
        for k, m in enumerate(hinge_margins_of(tr, s, margins)):
            finite = np.isfinite(m.ratio)
            if finite.any():
                axes[k].semilogy(np.degrees(m.theta[finite]), m.ratio[finite], label=label, lw=1)
    for k, ax in enumerate(axes[:n_h]):
        ax.axhline(margins.required_ratio, color="k", ls="--", lw=1, label="required")
        _title(ax, f"hinge {k + 1}")
        ax.set_ylabel("ratio")
        ax.set_xlabel("theta [deg]")
    axes[0].legend(fontsize=7)
    return _save(fig, path)


def figure_jobs(runs: Runs, out_dir: Path, margins: MarginsConfig | None = None) -> list[Callable[[], Path]]:
    """One zero-argument job per figure, each writing its PNG into ``out_dir`` (with ``margins``,
    the motorization margin figure too)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = [partial(draw, runs, out_dir / name) for name, draw in FIGURES]
    if margins is not None:
        jobs.append(partial(_motorization, runs, out_dir / "motorization_margin.png", margins))
    return jobs
