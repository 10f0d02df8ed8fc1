"""The deployment in 3-D: the bus, yoke and panels as boxes of their configured sizes, moved by a
run's trajectory. One scene (geometry and frames, plain numbers) feeds the report's interactive
view (a self-contained canvas renderer, no network, no library) and ``solardeploy animate``
(matplotlib's animation writers).

Geometry (docs/model.md topology, numbers from the configuration: modeling/array_tree.py): the
bus is a box of ``bus.size`` about its CoM; each hinge k moves its child body, whose frame sits at
H_k and turns by Rot(a_k, theta_k - deployed_k) from its parent's; a panel is a box of
``panel.thickness`` (x) x ``panel.length`` (along its span, +y for wing 1, -y for wing 2) x
``panel.width`` (z) from its hinge; the yoke a 6 cm square bar of ``yoke.length``. Positions are
in N (the bus CoM's trajectory r and its attitude quat; a clamped bus sits at the origin).
"""

from __future__ import annotations

import html
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources

import numpy as np

from solardeploy.modeling.array_tree import array_tree
from solardeploy.modeling.config import Config
from solardeploy.runtime.report.record_schemas import read_trajectory
from solardeploy.runtime.rotations import axis_rotation, quaternion_rotation

#: m, the yoke's drawn cross-section (the configuration gives its length alone)
YOKE_BAR = 0.06
#: frames a scenario keeps in the report's view at most (every n-th sample of the trajectory)
VIEW_FRAMES = 400
#: the events the view marks on its time line
MARKED_EVENTS = ("engaged", "overloaded", "fell_back", "relatched")


@dataclass(frozen=True)
class DrawnBody:
    """A body drawn as a box: its parent body (-1: none, the bus), the hinge that moves it (-1: the
    bus), that hinge's point from the parent's frame (parent axes, m), axis and deployed angle,
    and the box's centre and half edge lengths in the body's frame (m)."""

    name: str
    parent: int
    hinge: int
    offset: tuple[float, float, float]
    axis: tuple[float, float, float]
    deployed: float
    center: tuple[float, float, float]
    half: tuple[float, float, float]


def _per_panel(value, count: int) -> list[float]:
    return [float(v) for v in value] if isinstance(value, list | tuple) else [float(value)] * count


def drawn_bodies(cfg: Config) -> list[DrawnBody]:
    """The bus, then the body of each joint in tree order (parents first): each hinge's, and with
    flexible panels each panel piece and each flexible joint's massless link (drawn as nothing);
    a body's ``hinge`` is its joint's coordinate in [theta; flex]."""
    wings, panels = cfg.wings.count, cfg.panel.count
    widths = _per_panel(cfg.panel.width, wings * panels)
    thicknesses = _per_panel(cfg.panel.thickness, wings * panels)
    size = np.array(cfg.bus.size, float)
    bodies = [DrawnBody("bus", -1, -1, (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 0.0, (0.0, 0.0, 0.0),
                        tuple(size / 2))]
    j = e = 0
    for joint in array_tree(cfg):
        side = -1.0 if joint.wing else 1.0
        if joint.kind == "hinge":
            j = joint.index % (panels + 1)
            e = joint.wing * panels + j - 1
        if j == 0:
            name, half = "yoke", (YOKE_BAR / 2, joint.length / 2, YOKE_BAR / 2)
        elif joint.kind == "bend":  # the massless link of a flexible joint: nothing to draw
            name, half = f"panel {j} joint", (0.0, 0.0, 0.0)
        else:  # a panel, or a piece of a flexible one
            name, half = f"panel {j}", (thicknesses[e] / 2, joint.length / 2, widths[e] / 2)
        if wings > 1:
            name = f"wing {joint.wing + 1} {name}"
        bodies.append(DrawnBody(name, 0 if joint.parent < 0 else joint.parent + 1, joint.coordinate,
                                tuple(joint.offset), tuple(joint.axis / np.linalg.norm(joint.axis)),
                                joint.deployed, (0.0, side * joint.length / 2, 0.0), half))
    return bodies


def body_poses(bodies: Sequence[DrawnBody], r: Sequence[float], quat: Sequence[float],
               theta: Sequence[float]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each body's frame origin (N, m) and rotation (body to N) for the bus CoM at r (N, m), the
    bus attitude quat (w, x, y, z; bus to N) and the hinge angles theta (rad)."""
    poses: list[tuple[np.ndarray, np.ndarray]] = []
    for b in bodies:
        if b.parent < 0:
            poses.append((np.asarray(r, float), quaternion_rotation(quat)))
            continue
        p_parent, r_parent = poses[b.parent]
        poses.append((p_parent + r_parent @ np.asarray(b.offset),
                      r_parent @ axis_rotation(b.axis, float(theta[b.hinge]) - b.deployed)))
    return poses


def box_corners(body: DrawnBody, pose: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """(8, 3): the box's corners in N (m), corner i at the centre + (+-hx, +-hy, +-hz), the signs of
    i's bits 0, 1, 2 (0: minus)."""
    p, rot = pose
    signs = np.array([[1 if i & 1 else -1, 1 if i & 2 else -1, 1 if i & 4 else -1] for i in range(8)], float)
    local = np.asarray(body.center) + signs * np.asarray(body.half)
    return p + local @ rot.T


def columns_of(columns: Sequence[str], data: np.ndarray, n_hinges: int) -> dict[str, np.ndarray]:
    """t, r, quat and theta of a trajectory table (the npz's ``columns``, headers with units, and
    ``data``); a clamped bus (no r, quat columns) at the origin with identity attitude; theta holds
    the joint coordinates [theta; flex] (the hinge angles for rigid panels)."""
    index = {str(c).split(" [")[0]: i for i, c in enumerate(columns)}
    n = len(data)

    def take(names: list[str], default: list[float]) -> np.ndarray:
        if all(name in index for name in names):
            return data[:, [index[name] for name in names]]
        return np.tile(default, (n, 1))

    # with flexible panels the flexible rotations follow (state order): theta holds [theta; flex]
    flex = [name for name in index if name.startswith(("flex_bend[", "flex_twist["))]
    return {"t": data[:, index["t"]], "r": take([f"r[{i}]" for i in range(3)], [0.0, 0.0, 0.0]),
            "quat": take([f"quat_{c}" for c in "wxyz"], [1.0, 0.0, 0.0, 0.0]),
            "theta": data[:, [index[f"theta[{k}]"] for k in range(n_hinges)] + [index[name] for name in flex]]}


def _frames(run: Mapping[str, np.ndarray], limit: int) -> dict:
    n = len(run["t"])
    stride = max(1, int(np.ceil(n / limit)))
    rows = list(range(0, n, stride))
    if rows[-1] != n - 1:
        rows.append(n - 1)  # the end is always shown
    return {key: np.asarray(run[key])[rows].tolist() for key in ("t", "r", "quat", "theta")}


def scene(cfg: Config, runs: Mapping[str, Mapping[str, np.ndarray]],
          events: Mapping[str, Sequence[tuple[float, int, str]]], titles: Mapping[str, str],
          limit: int = VIEW_FRAMES) -> dict:
    """The view's data: the drawn bodies, and per scenario (its t, r, quat, theta: :func:`columns_of`)
    its frames (at most ``limit``: every n-th sample and the last), marked events and title."""
    bodies = drawn_bodies(cfg)
    out = {"bodies": [{"name": b.name, "parent": b.parent, "hinge": b.hinge, "offset": list(b.offset),
                       "axis": list(b.axis), "deployed": b.deployed, "center": list(b.center),
                       "half": list(b.half)} for b in bodies], "scenarios": {}}
    for name, run in runs.items():
        marked = [{"t": float(te), "hinge": int(k), "kind": kind} for te, k, kind in events.get(name, ())
                  if kind in MARKED_EVENTS]
        out["scenarios"][name] = {"title": titles.get(name, name), "events": marked, **_frames(run, limit)}
    return out


def scene_of_run(run, config: Config, summaries: Mapping, titles: Mapping[str, str],
                 limit: int = VIEW_FRAMES) -> dict:
    """The scene of a recorded simulate run (a :class:`~solardeploy.runtime.run_folder.RecordedRun`):
    every scenario of ``summaries`` (RunSummary by name) whose trajectory (npz) the folder holds,
    each file read through the run's record (its hash checked)."""

    runs, events = {}, {}
    for name, summary in summaries.items():
        file = f"trajectory_{name}.npz"
        if file not in run.record.get("files", {}):
            continue
        columns, values = read_trajectory(run.folder / file, run.read(file))
        runs[name] = columns_of(columns, values, int(summary.hinges))
        events[name] = [(e["t_s"], e["hinge"], e["event"]) for e in (summary.events or [])]
    return scene(config, runs, events, titles, limit)


#: the characters JSON inside an HTML <script> escapes so that no name can end the block, open a
#: comment ("<!--" makes the rest of the page script text under the HTML parsing rules) or break a
#: line for a JavaScript parser: <, >, & and U+2028 / U+2029, each as its \u escape (still JSON)
_INERT = {"<": "\\u003c", ">": "\\u003e", "&": "\\u0026", "\u2028": "\\u2028", "\u2029": "\\u2029"}


def inert_json(data: object) -> str:
    """``data`` as JSON that is inert inside an HTML ``<script>`` element (the same value to
    JSON.parse)."""
    text = json.dumps(data, separators=(",", ":"))
    for char, escaped in _INERT.items():
        text = text.replace(char, escaped)
    return text


def view_html(data: dict) -> str:
    """The report's section: the canvas, its controls, the scene as JSON and the renderer (the
    page's own script, runtime/report/deployment_view.js; no network); '' for a scene without scenarios."""
    if not data["scenarios"]:
        return ""
    script = (resources.files("solardeploy.runtime.report").joinpath("deployment_view.js")
              .read_text(encoding="utf-8"))
    payload = inert_json(data)
    options = "".join(f'<option value="{html.escape(name)}">{html.escape(s["title"])}</option>'
                      for name, s in data["scenarios"].items())
    return (
        '<h2>The deployment in 3-D</h2>'
        '<div id="deployment-view-box"><canvas id="deployment-view" width="960" height="540"></canvas>'
        '<input id="dv-time" type="range" min="0" max="0" value="0" step="1">'
        '<canvas id="deployment-timeline" width="960" height="18"></canvas>'
        '<div class="controls"><button id="dv-play" type="button">play</button> '
        '<span id="dv-clock">t = 0 s</span> speed <select id="dv-speed"><option>0.5</option>'
        '<option selected>1</option><option>2</option><option>5</option><option>10</option></select> '
        f'scenario <select id="dv-scenario">{options}</select></div>'
        '<p class="note">Drag to turn the view. Bus, yoke and panels as boxes of their configured sizes; '
        'ticks on the time line: latch engagements (and overloads, fall-backs, re-latches).</p></div>'
        f'<script type="application/json" id="deployment-data">{payload}</script>'
        f"<script>{script}</script>")
