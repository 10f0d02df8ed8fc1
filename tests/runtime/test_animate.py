"""solardeploy animate: a GIF of a recorded run, its frames moving; bad requests refused by name."""

from __future__ import annotations

import pytest
from PIL import Image, ImageChops

from solardeploy.tests.conftest import solardeploy_cli


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("animate")
    proc = solardeploy_cli("simulate", "--scenario", "friction", "--set", "scenario.duration=12", "--no-plots",
                           "--out", "run", cwd=folder)
    assert proc.returncode == 0, proc.stderr
    return folder


def test_a_gif_of_the_run_moves_from_stowed_to_latched(short_run):
    proc = solardeploy_cli("animate", "run", "--out", "deploy.gif", "--fps", "2", "--speed", "4", cwd=short_run)
    assert proc.returncode == 0, proc.stderr
    assert "wrote deploy.gif: friction, 7 frames, 12 s of deployment" in proc.stdout
    with Image.open(short_run / "deploy.gif") as gif:
        assert gif.n_frames == 7
        first = gif.convert("RGB")
        gif.seek(gif.n_frames - 1)
        last = gif.convert("RGB")
    assert ImageChops.difference(first, last).getbbox() is not None  # the array moved
    assert not list(short_run.glob(".deploy*"))  # no partial file left


@pytest.mark.parametrize("args, message", [
    (("--out", "deploy.avi"), "the suffix must be one of .gif, .mp4"),
    (("--out", "d.gif", "--scenario", "free"), "--scenario 'free': allowed friction")])
def test_a_bad_request_is_refused_by_name(short_run, args, message):
    proc = solardeploy_cli("animate", "run", *args, cwd=short_run)
    assert proc.returncode != 0 and message in proc.stderr, proc.stderr


@pytest.mark.parametrize("fps", ["0", "-3", "1000"])
def test_a_frame_rate_out_of_range_is_refused_by_name(short_run, fps):
    """--fps 0 raised ZeroDivisionError."""
    proc = solardeploy_cli("animate", "run", "--out", "f.gif", "--fps", fps, cwd=short_run)
    assert proc.returncode == 2 and f"--fps = {int(fps)}: must be an integer from 1 to 120" in proc.stderr
    assert "Traceback" not in proc.stderr and not (short_run / "f.gif").exists()


def test_an_existing_file_of_the_users_is_not_replaced(short_run):
    mine = short_run / "mine.gif"
    mine.write_bytes(b"the user's own picture")
    proc = solardeploy_cli("animate", "run", "--out", "mine.gif", cwd=short_run)
    assert proc.returncode == 2, proc.stderr
    assert "'mine.gif': exists, and solardeploy did not write it; it is not replaced" in proc.stderr
    assert mine.read_bytes() == b"the user's own picture"
