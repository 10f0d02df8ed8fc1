"""The example arrays under examples/arrays/: each is a configuration that simulate --config runs,
and each deploys."""

from __future__ import annotations

import json

import pytest

from solardeploy.modeling.config import load_config
from solardeploy.tests.conftest import solardeploy_cli, source_checkout


def _examples():
    checkout = source_checkout()
    if checkout is None:
        return []
    return sorted((checkout / "examples" / "arrays").glob("*.toml"))


@pytest.mark.parametrize("path", _examples(), ids=lambda p: p.stem)
def test_an_example_array_simulates_and_deploys(path, tmp_path):
    cfg = load_config(path)  # valid as written
    proc = solardeploy_cli("simulate", "--config", str(path), "--scenario", "friction", "--no-plots",
                           "--out", "run", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())["scenarios"]["friction"]
    assert summary["all_latched_and_stay_latched"], (cfg.model_name, summary["latch_failure"])


def test_the_examples_are_found():
    if source_checkout() is None:
        pytest.skip("examples/ is in the source checkout only")
    assert {p.stem for p in _examples()} >= {"reference", "hinge_specification", "ground_test"}


def test_the_ground_test_is_the_hinge_specification_array_on_its_rig():
    """ground_test.toml is hinge_specification.toml with the bus clamped, and nothing else changed."""
    checkout = source_checkout()
    if checkout is None:
        pytest.skip("examples/ is in the source checkout only")
    folder = checkout / "examples" / "arrays"
    ground = load_config(folder / "ground_test.toml").to_dict()
    flight = load_config(folder / "hinge_specification.toml").to_dict()
    assert ground["bus"].pop("fixed") is True and flight["bus"].pop("fixed") is False
    assert ground == flight
