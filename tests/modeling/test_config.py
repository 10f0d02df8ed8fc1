"""Configuration loading: the default equals the reference, and bad input is rejected by name."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from solardeploy.modeling.config import (
    ConfigError,
    flattened_sections,
    load_config,
    load_config_for,
    parse_toml,
)
from solardeploy.modeling.schema import default_toml

REFERENCE = Path(__file__).resolve().parents[1] / "data" / "reference.toml"
#: keys of the reference that are not built yet, with the tracker issue that builds them; each must
#: still be absent from the default (so that it is removed from here when it is built: the flexible
#: panels' root fitting, 50, the rig's gravity and the air, 49, are)
PENDING: dict[str, int] = {}


def _without_pending(data: dict) -> dict:
    """The reference in the schema's flat layout ([panel.flex] beside [panel]), pending keys left out."""
    out = {name: dict(table) for name, table in flattened_sections(data).items()}
    for dotted in PENDING:
        section, _, key = dotted.rpartition(".")
        out.get(section, {}).pop(key, None)
    return {name: table for name, table in out.items() if table}


def test_pending_reference_keys_are_not_built_yet():
    reference = flattened_sections(tomllib.loads(REFERENCE.read_text()))
    default = flattened_sections(tomllib.loads(default_toml()))
    for dotted in PENDING:
        section, _, key = dotted.rpartition(".")
        assert key in reference[section], f"{dotted} is not in the reference: remove it from PENDING"
        assert key not in default.get(section, {}), f"{dotted} is built: remove it from PENDING"


def test_default_equals_reference():
    reference = _without_pending(tomllib.loads(REFERENCE.read_text()))
    # every key the reference holds, equal; the default may hold more (e.g. [margins], scenario.extra)
    default = load_config().to_dict()
    assert {name: {k: default[name].get(k) for k in table} for name, table in reference.items()} == reference
    text = flattened_sections(tomllib.loads(default_toml()))
    assert {name: {k: text[name].get(k) for k in table} for name, table in reference.items()} == reference


def test_default_has_every_reference_section():
    reference = _without_pending(tomllib.loads(REFERENCE.read_text()))
    assert set(reference) <= set(flattened_sections(tomllib.loads(default_toml())))


def test_reference_copy_is_current(shared_dir):
    """The project's copy of the reference numbers equals ../shared/reference.toml where present."""
    shared = shared_dir / "reference.toml"
    if not shared.exists():
        pytest.skip("no ../shared/reference.toml beside this checkout (the copy is the reference)")
    assert tomllib.loads(REFERENCE.read_text()) == tomllib.loads(shared.read_text())


BAD = [
    ("[bus]\nmass = -1.0\n", "bus.mass"),
    ("[bus]\ninertia = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]]\n", "bus.inertia"),
    ("[bus]\ninertia = [[1.0, 0.5, 0], [0, 1.0, 0], [0, 0, 1.0]]\n", "bus.inertia[0,1]"),
    ("[yoke]\ninertia = [[0.1, 0, 0], [0, 0.1, 0], [0, 0, 5.0]]\n", "yoke.inertia"),
    ("[yoke]\nlength = nan\n", "yoke.length"),
    ("[panel]\ncount = 0\n", "panel.count"),
    ("[panel]\ncount = 1.5\n", "panel.count"),
    ("[panel]\nmasss = 10.0\n", "panel.masss"),
    ("[panels]\ncount = 3\n", "panels"),
    ("[panel]\nmass = \"ten\"\n", "panel.mass"),
    ("[latch]\nx1_offset = 0.0\nx2_offset = -0.005\n", "latch.x1_offset"),
    ("[latch]\nx3_offset = 0.01\n", "latch.x3_offset"),
    ("[friction]\nmu_static = 0.05\n", "friction.mu_static"),
    ("[friction]\nlaw = \"coulomb\"\n", "friction.law"),
    ("[hinges]\naxes = [[0, 0, 1], [0, 0, -1], [0, 0, 2], [0, 0, -1]]\n", "hinges.axes[2]"),
    ("[hinges]\ndeployed_angle = [1.57, 3.14]\n", "hinges.deployed_angle"),
    ("[control]\nkp = [40.0, 40.0]\n", "control.kp"),
    ("[friction]\npin_radius = inf\n", "friction.pin_radius"),
]


@pytest.mark.parametrize(("text", "key"), BAD)
def test_bad_file_rejected_naming_key(tmp_path, text, key):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_config(path)
    message = str(err.value)
    assert message.startswith(key), message
    assert "\n" not in message


def test_message_names_value_and_allowed(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[bus]\nmass = -3.5\n")
    with pytest.raises(ConfigError, match=r"bus\.mass = -3\.5: must be > 0"):
        load_config(path)


def test_syntax_error_is_config_error():
    with pytest.raises(ConfigError, match="not valid TOML"):
        parse_toml("[bus\nmass = 1", "x.toml")


def test_override_keeps_other_defaults(tmp_path):
    path = tmp_path / "lugre.toml"
    path.write_text('[friction]\nlaw = "lugre"\n[bus]\nmass = 900.0\n')
    cfg = load_config(path)
    assert cfg.friction.law == "lugre"
    assert cfg.bus.mass == 900.0
    assert cfg.yoke.length == 0.80


def test_a_file_that_changes_the_panel_count_resizes_the_defaults(tmp_path):
    path = tmp_path / "five.toml"
    path.write_text("[panel]\ncount = 5\n")
    cfg = load_config(path)
    assert cfg.hinge_count == 6
    assert len(cfg.hinges.deployed_angle) == len(cfg.scenario.initial_angles) == 6
    axes = [a[2] for a in cfg.hinges.axes]
    assert axes[1:] == [-1.0, 1.0, -1.0, 1.0, -1.0]  # the accordion fold continues


def test_every_wrong_per_hinge_array_is_named_at_once(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[panel]\ncount = 5\n[hinges]\naxes = [[0.0, 0.0, 1.0]]\ndeployed_angle = [1.0, 2.0]\n")
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert "hinges.axes (1 entries)" in str(err.value) and "hinges.deployed_angle (2 entries)" in str(err.value)
    assert "--panels" in str(err.value)


def test_simulate_takes_the_panel_count(tmp_path):
    import json
    import subprocess
    import sys

    (tmp_path / "short.toml").write_text("[scenario]\nduration = 1.0\n")
    proc = subprocess.run([sys.executable, "-m", "solardeploy", "simulate", "--config", "short.toml",
                           "--panels", "2", "--scenario", "free", "--no-plots", "--out", "out"],
                          cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["model"] == "array2_stribeck" and summary["scenarios"]["free"]["hinges"] == 3


def test_the_new_keys_at_their_defaults_leave_the_reference_as_it_was():
    """Against numbers recorded with the code before the configuration schema and the new keys
    (tests/data/pre_schema_reference.json, commit e9e6c76): forward_dynamics of the default
    configuration at seeded random states to rounding (the expressions are regrouped, 1e-14), and
    the friction deployment at rtol 1e-10: latch times to 1e-11 relative, the held peak radial
    loads to 2e-6 (a peak is refined between the steps the rounding moves; measured 3e-7)."""
    import json

    import numpy as np

    from solardeploy.pipeline import ensure_model
    from solardeploy.runtime.integrate import IntegratorOptions
    from solardeploy.runtime.model_store import parameter_vector
    from solardeploy.runtime.scenarios import SCENARIOS, run_scenario

    before = json.loads((REFERENCE.parent / "pre_schema_reference.json").read_text())
    cfg = load_config()
    model = ensure_model(cfg)
    p = parameter_vector(cfg, model)
    fd = model.function("forward_dynamics")
    for x, tau, rate in zip(before["states"], before["tau_c"], before["x_dot"], strict=True):
        now = np.asarray(fd(np.array(x), np.array(tau), p)[0]).ravel()
        assert np.max(np.abs(now - rate)) <= 1e-14 * max(1.0, np.max(np.abs(rate)))
    # the recorded run is the paper's latch law (latch.model = "paper" keeps it exactly)
    paper = load_config_for(sets=['latch.model="paper"'])
    tr = run_scenario(paper, SCENARIOS["friction"], IntegratorOptions(rtol=1e-10, atol=1e-12))
    assert np.allclose(tr.latch_time, before["friction_latch_time_s"], rtol=1e-11, atol=0)
    assert np.allclose(tr.step_peaks["radial_load"], before["friction_peak_radial_load_N"], rtol=2e-6, atol=0)
    # the pawl, the default since issue 36: hinges 1 and 2 engage before any hinge falls back below
    # x2, so their latch times are the paper law's; hinge 1's dip at 11.186 s (it holds now) moves
    # hinge 0's engagement from 11.40423 s to 11.40402 s and hinge 3's from 11.30155 s to 11.30169 s;
    # the peak radial loads are set by the first impacts, before any dip, and stay
    pawl = run_scenario(cfg, SCENARIOS["friction"], IntegratorOptions(rtol=1e-10, atol=1e-12))
    assert np.allclose(pawl.latch_time[1:3], before["friction_latch_time_s"][1:3], rtol=1e-11, atol=0)
    assert np.allclose(pawl.latch_time[[0, 3]], [11.40402, 11.30169], atol=1e-5)
    assert np.allclose(pawl.step_peaks["radial_load"], before["friction_peak_radial_load_N"], rtol=2e-6, atol=0)
