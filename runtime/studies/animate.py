"""Animate a finished simulate folder: one scenario's deployment as a GIF or MP4 (the use-case
behind ``solardeploy animate``). The trajectory, configuration and summary are read through the
folder's run.json, each checked against its hash."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class AnimationResult:
    path: Path
    scenario: str
    frames: int
    duration_s: float  #: s of the deployment shown


def animate_run(folder: Path, out: Path, scenario: str | None = None, fps: int = 20,
                seconds_per_second: float = 4.0, progress=None) -> AnimationResult:
    """``out`` (.gif or .mp4) of ``scenario`` (default the first the run holds), at ``fps`` frames a
    second showing ``seconds_per_second`` seconds of the deployment each second; ValueError naming
    what is wrong (no finished simulate run, an unknown scenario, a bad suffix, no ffmpeg for .mp4)."""
    from solardeploy.modeling.config import config_from_text
    from solardeploy.modeling.name_tables import CONFIG_COPY_FILE
    from solardeploy.modeling.results import RunSummary
    from solardeploy.runtime.report.animation import write_animation
    from solardeploy.runtime.report.deployment_view import drawn_bodies, scene_of_run
    from solardeploy.runtime.report.record_schemas import SUMMARY, parse_json
    from solardeploy.runtime.run_folder import RunFolderBusyError, RunFolderError, check_output_file, open_run

    folder = Path(folder)
    if isinstance(fps, bool) or not isinstance(fps, int) or not 1 <= fps <= 120:
        raise ValueError(f"--fps = {fps!r}: must be an integer from 1 to 120 (frames per second)")
    try:  # before the work: the animation never replaces a file of the user's
        check_output_file(Path(out))
    except RunFolderBusyError as exc:
        raise ValueError(str(exc)) from None
    if not seconds_per_second > 0:
        raise ValueError(f"--speed = {seconds_per_second!r}: must be > 0 (seconds of deployment per second)")
    try:
        with open_run(folder) as run:
            if run.record.get("command") != "simulate":
                raise ValueError(f"solardeploy animate: {folder} holds a {run.record.get('command')!r} run; "
                                 "animate takes a simulate folder")
            summary = parse_json(folder / "summary.json", run.read("summary.json"), SUMMARY)
            names = [n for n in run.record.get("scenarios", []) if n in summary["scenarios"]]
            name = scenario or (names[0] if names else None)
            if name not in summary["scenarios"]:
                allowed = ", ".join(names) or "(none in the folder)"
                raise ValueError(f"--scenario {scenario!r}: allowed {allowed}")
            config = config_from_text(run.read(CONFIG_COPY_FILE).decode(), str(folder / CONFIG_COPY_FILE))
            summaries = {name: RunSummary.from_json(summary["scenarios"][name])}
            data = scene_of_run(run, config, summaries, {name: name}, limit=10**9)
    except RunFolderError as exc:
        raise ValueError(f"solardeploy animate: {exc}") from None
    if name not in data["scenarios"]:
        raise ValueError(f"solardeploy animate: {folder} holds no trajectory of {name!r} "
                         f"(trajectory_{name}.npz)")
    frames = data["scenarios"][name]
    t = frames["t"]
    step = max(1, round(seconds_per_second / fps / max(t[1] - t[0], 1e-12))) if len(t) > 1 else 1
    rows = list(range(0, len(t), step))
    if rows[-1] != len(t) - 1:
        rows.append(len(t) - 1)
    shown = {key: [frames[key][i] for i in rows] for key in ("t", "r", "quat", "theta")}
    path = write_animation(drawn_bodies(config), shown, name, Path(out), fps, progress)
    return AnimationResult(path, name, len(rows), float(t[-1]))
