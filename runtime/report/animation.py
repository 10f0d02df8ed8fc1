"""``solardeploy animate``: the deployment of a recorded run as a GIF or MP4 for slides, the boxes
of the report's 3-D view (runtime/report/deployment_view.py) drawn by matplotlib's 3-D axes and written
by its animation writers (Pillow for .gif; ffmpeg, where installed, for .mp4)."""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from solardeploy.runtime.report.deployment_view import DrawnBody, body_poses, box_corners

#: the writers by suffix, and what each needs
WRITERS = {".gif": "pillow", ".mp4": "ffmpeg"}
_FACES = ((0, 2, 6, 4), (1, 5, 7, 3), (0, 4, 5, 1), (2, 3, 7, 6), (0, 1, 3, 2), (4, 6, 7, 5))


def _colour(name: str) -> str:
    return "#bea05a" if name == "bus" else ("#78788a" if "yoke" in name else "#284696")


def write_animation(bodies: list[DrawnBody], frames: Mapping[str, list], title: str, out: Path, fps: int = 20,
                    progress: Callable[[int, int], None] | None = None) -> Path:
    """Render every frame of one scenario's ``frames`` (t, r, quat, theta, as the scene holds them)
    to ``out`` (.gif or .mp4), written under a temporary name and renamed into place; ValueError
    naming what is missing (the suffix, ffmpeg for .mp4)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    suffix = out.suffix.lower()
    if suffix not in WRITERS:
        raise ValueError(f"--out {out}: the suffix must be one of {', '.join(WRITERS)}")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise ValueError(f"--out {out}: an .mp4 needs ffmpeg on the PATH (not found here); "
                         "write a .gif instead")
    if not (isinstance(fps, int) and 1 <= fps <= 100):
        raise ValueError(f"--fps = {fps!r}: allowed 1 to 100")
    n = len(frames["t"])
    corners = np.array([[box_corners(b, p) for b, p in zip(bodies, body_poses(bodies, frames["r"][i],
                                                                           frames["quat"][i],
                                                                           frames["theta"][i]), strict=True)]
                        for i in range(n)])  # (frames, bodies, 8, 3)
    lo, hi = corners.reshape(-1, 3).min(axis=0), corners.reshape(-1, 3).max(axis=0)
    mid, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 1e-3)
    fig = plt.figure(figsize=(8, 6), dpi=100)
    ax = fig.add_subplot(projection="3d")
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x_N [m]")
    ax.set_ylabel("y_N [m]")
    ax.set_zlabel("z_N [m]")
    boxes = [Poly3DCollection([], facecolor=_colour(b.name), edgecolor="k", linewidth=0.4, alpha=0.95)
             for b in bodies]
    for box in boxes:
        ax.add_collection3d(box)
    label = ax.set_title("")

    def draw(i: int):
        for box, c in zip(boxes, corners[i], strict=True):
            box.set_verts([[c[j] for j in face] for face in _FACES])
        label.set_text(f"{title}   t = {frames['t'][i]:.2f} s")
        if progress:
            progress(i + 1, n)
        return [*boxes, label]

    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(f".{out.stem}.{os.getpid()}.partial{suffix}")
    try:
        movie = animation.FuncAnimation(fig, draw, frames=n, blit=False)
        movie.save(str(partial), writer=WRITERS[suffix], fps=fps)
        partial.replace(out)
    finally:
        partial.unlink(missing_ok=True)
        plt.close(fig)
    return out
