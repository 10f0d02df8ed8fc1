"""`solardeploy linearize` on the rig (a clamped bus): the modes of a modal survey against hand
formulas and the measured clamped-panel frequencies (docs/measured.md)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from solardeploy.modeling.config import load_config_for
from solardeploy.runtime.studies.linearize import LinearizeRequest, linearize_into_folder
from solardeploy.tests.conftest import solardeploy_cli


def _rig(generated_model, tmp_path, sets, free: str, at: str = "deployed"):
    config = load_config_for(None, sets=["bus.fixed=true", *sets])
    return linearize_into_folder(LinearizeRequest(config, tmp_path / "lin", at, free,
                                                  model_provider=generated_model)), config


def _values(generated_model, config):
    """p's entries of the configuration by dotted name (a scalar key is one entry per panel there)."""
    from solardeploy.runtime.model_store import parameter_vector

    model = generated_model(config)
    p = parameter_vector(config, model)
    return lambda name: float(p[model.parameter_position(name)])


def test_the_tip_panel_free_on_its_spring_is_a_torsion_pendulum(generated_model, tmp_path):
    """Hinges 0-2 locked, hinge 3 free, no cable loops: one mode, f = sqrt(k / I_h) / 2 pi with I_h
    the tip panel's inertia about its hinge line (I_zz + m (L/2)^2: its centre of mass at mid-length,
    docs/model.md), a rotary damper's zeta = c / (2 sqrt(k I_h)), and its effective mass along x
    (the direction its centre of mass moves) (m L/2)^2 / I_h, none along y or z."""
    result, config = _rig(generated_model, tmp_path, ["ccl.cable_stiffness=0.0", "friction.viscous=0.2"], "3")
    (mode,) = result.linear.modes
    value = _values(generated_model, config)
    m, length = value("panel.mass[2]"), value("panel.length[2]")
    k, c = value("springs.k_drive[3]"), value("friction.viscous[3]")
    i_hinge = value("panel.inertia[2,2,2]") + m * (length / 2) ** 2
    assert mode.frequency_hz == pytest.approx(math.sqrt(k / i_hinge) / (2 * math.pi), rel=1e-12)
    assert mode.damping_ratio == pytest.approx(c / (2 * math.sqrt(k * i_hinge)), rel=1e-12)
    assert mode.effective_mass[0] == pytest.approx((m * length / 2) ** 2 / i_hinge, rel=1e-10)
    assert abs(mode.effective_mass[1]) < 1e-20 and abs(mode.effective_mass[2]) < 1e-20
    assert mode.dominant == ["theta[3]"] and mode.kind == "elastic"
    document = json.loads((tmp_path / "lin" / "modes.json").read_text())
    assert document["free_hinges"] == [3] and document["modes"][0]["effective_mass_kg"][0] > 0


def test_the_effective_masses_of_every_free_hinge_sum_to_what_the_free_hinges_carry(generated_model, tmp_path):
    """Hinges 1-3 free: three modes whose effective masses along x sum to L M_r^-1 L^T, which is
    at most the three panels' and the yoke's mass; the frequencies are sorted and positive."""
    from solardeploy.runtime.model_store import parameter_vector

    result, config = _rig(generated_model, tmp_path, [], "1,2,3")
    modes = result.linear.modes
    assert len(modes) == 3 and all(m.kind == "elastic" for m in modes)
    frequencies = [m.frequency_hz for m in modes]
    assert frequencies == sorted(frequencies) and frequencies[0] > 0
    flight = load_config_for(None)
    free_model = generated_model(flight)
    theta = np.asarray(config.hinges.deployed_angle)
    m_free = np.asarray(free_model.function("mass_matrix")(theta, parameter_vector(flight, free_model)))
    coupling = m_free[np.ix_(range(6), [7, 8, 9])]
    carried = np.diag(coupling @ np.linalg.solve(m_free[7:10, 7:10], coupling.T))
    total = np.sum([m.effective_mass for m in modes], axis=0)
    assert np.allclose(total, carried, rtol=1e-9, atol=1e-9)
    value = _values(generated_model, config)
    assert total[0] <= sum(value(f"panel.mass[{j}]") for j in range(3)) + value("yoke.mass")


def test_nothing_to_linearise_and_free_hinges_in_flight_are_refused(tmp_path):
    out = solardeploy_cli("linearize", "--set", "bus.fixed=true", "--out", str(tmp_path / "a"), cwd=tmp_path)
    assert out.returncode == 2 and "no degrees of freedom" in out.stderr and not (tmp_path / "a").exists()
    out = solardeploy_cli("linearize", "--free", "1", "--out", str(tmp_path / "b"), cwd=tmp_path)
    assert out.returncode == 2 and "clamped bus" in out.stderr and not (tmp_path / "b").exists()
    out = solardeploy_cli("linearize", "--set", "bus.fixed=true", "--free", "7", "--out", str(tmp_path / "c"),
                          cwd=tmp_path)
    assert out.returncode == 2 and "from 0 to 3" in out.stderr and not (tmp_path / "c").exists()


@pytest.mark.slow  # two flexible one-panel models (clamped and free-floating) are generated here
def test_the_clamped_flexible_panel_has_the_frequencies_docs_measured_lists(generated_model, tmp_path):
    """One flexible panel (M = 2) clamped with its hinges locked: bending 9.6149 and 79.888 Hz,
    torsion 12.964 Hz (docs/measured.md, from the mass matrix and the joints' stiffness)."""
    config = load_config_for(None, panels=1, sets=["bus.fixed=true", "panel.flex.joints=2"])
    result = linearize_into_folder(LinearizeRequest(config, tmp_path / "lin", model_provider=generated_model))
    frequencies = np.array([m.frequency_hz for m in result.linear.modes])
    assert len(frequencies) == 4  # two joints, each bending and twisting
    for measured in (9.6149, 12.964, 79.888):  # the table's five digits
        assert np.min(np.abs(frequencies / measured - 1)) < 1e-4, (measured, frequencies)
