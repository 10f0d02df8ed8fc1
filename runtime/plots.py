"""Paper-style figures comparing scenarios on shared axes (PNG, matplotlib's Agg backend)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from runtime.integrate import Trajectory
from runtime.metrics import Series

Runs = Mapping[str, tuple[Trajectory, Series]]


def _grid(n: int, title: str) -> tuple[plt.Figure, np.ndarray]:
    cols = min(n, 2)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(6.2 * cols, 3.0 * rows), sharex=True, squeeze=False)
    fig.suptitle(title)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    return fig, axes.flat


def _save(fig: plt.Figure, path: Path) -> Path:
    for ax in fig.axes:
        if ax.get_visible():
            ax.grid(True, alpha=0.3)
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.08, top=0.9, wspace=0.28, hspace=0.35)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _per_hinge(runs: Runs, path: Path, title: str, ylabel: str, values) -> Path:
    n_h = next(iter(runs.values()))[0].tau_friction.shape[1]
    fig, axes = _grid(n_h, title)
    for k, ax in enumerate(axes[:n_h]):
        for label, (tr, s) in runs.items():
            ax.plot(tr.t, values(tr, s)[:, k], label=label, lw=1)
        ax.set_title(f"hinge {k + 1}")
        ax.set_ylabel(ylabel)
    axes[0].legend(fontsize=7)
    for ax in axes[max(0, n_h - 2):n_h]:
        ax.set_xlabel("t [s]")
    return _save(fig, path)


def _per_axis(runs: Runs, path: Path, title: str, ylabel: str, values) -> Path:
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 7.0), sharex=True)
    fig.suptitle(title)
    for i, ax in enumerate(axes):
        for label, (tr, s) in runs.items():
            ax.plot(tr.t, values(tr, s)[:, i], label=label, lw=1)
        ax.set_ylabel(f"{ylabel} {'xyz'[i]}")
    axes[0].legend(fontsize=7)
    axes[-1].set_xlabel("t [s]")
    return _save(fig, path)


def plot_all(runs: Runs, out_dir: Path) -> list[Path]:
    """Write every figure; returns their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [
        _per_hinge(runs, out_dir / "hinge_angles.png", "Hinge angles", "theta [deg]",
                   lambda tr, s: np.degrees(tr.x[:, 7:7 + tr.tau_friction.shape[1]])),
        _per_axis(runs, out_dir / "bus_attitude.png", "Bus attitude error (rotation vector)", "e [deg]",
                  lambda tr, s: np.degrees(s.attitude_error)),
        _per_axis(runs, out_dir / "control_torque.png", "Control torque on the bus", "tau_c [N m]",
                  lambda tr, s: tr.tau_c),
        _per_hinge(runs, out_dir / "friction_torque.png", "Hinge friction torque", "T_f [N m]",
                   lambda tr, s: tr.tau_friction),
        _per_hinge(runs, out_dir / "hinge_radial_load.png", "Hinge radial load |F_r|", "[N]",
                   lambda tr, s: s.radial_load),
        _per_hinge(runs, out_dir / "hinge_bending_moment.png", "Hinge bending moment |M_b|", "[N m]",
                   lambda tr, s: s.bending_moment),
    ]
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 7.5), sharex=True)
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
    paths.append(_save(fig, out_dir / "energy_momentum.png"))
    return paths
