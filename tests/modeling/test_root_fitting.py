"""A flexible panel's rigid root fitting (docs/model.md "Flexible panels"): the straight assembly's
mass, CoM and inertia against the panel plus the fitting's point mass, the clamped frequencies
against the continuous beam of the remaining span, the refused inputs, and the rule's continuity
with the reference chain (a fitting of length 0 is the chain without one)."""

from __future__ import annotations

import numpy as np
import pytest

from solardeploy.modeling.array_tree import array_tree, panel_pieces
from solardeploy.modeling.checks import ConfigError
from solardeploy.modeling.config import load_config_for
from solardeploy.modeling.model_spec import ModelSpec
from solardeploy.modeling.parameters import ParameterSet
from solardeploy.modeling.topology import build_topology
from solardeploy.tests.modeling.test_flexible_panels import clamped_panel_frequencies

#: beta L of the clamped-free beam's first two bending modes
BETA_L = (1.8751040687119611, 4.6940911329741746)
SPAN_NORMAL = np.diag([1.0, 0.0, 1.0])


def _fitted(joints: int, root_length: float = 0.07, root_mass: float = 0.5, *sets: str):
    return load_config_for(panels=1, sets=[f"panel.flex.joints={joints}",
                                           f"panel.flex.root_length={root_length!r}",
                                           f"panel.flex.root_mass={root_mass!r}", "bus.fixed=true", *sets])


@pytest.mark.parametrize("joints", [1, 3, 4])
def test_the_assembly_is_the_panel_plus_the_fitting(joints):
    """Symbolic pieces (the derivation's) with numbers: total mass m + m_f, CoM (m L/2 + m_f r/2) /
    (m + m_f), inertia about it I + the parallel-axis terms of both, to 1e-12; the numeric pieces (the
    references') equal them."""
    cfg = _fitted(joints)
    params = ParameterSet(cfg.model_spec)
    topo = build_topology(params)
    values = dict(zip(params.symbols, params.values(cfg), strict=True))
    pieces = [b for b in topo.bodies[2:] if b.mass != 0]
    m, length = float(cfg.panel.mass), float(cfg.panel.length)
    r, m_f = 0.07, 0.5
    masses = np.array([float(b.mass.xreplace(values)) for b in pieces])
    lengths = np.array([float(b.length.xreplace(values)) for b in pieces])
    coms = np.array([float(b.com_from_start.xreplace(values)) for b in pieces])
    starts = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
    centres = starts + coms
    assert abs(lengths.sum() - length) < 1e-12
    assert abs(masses.sum() - (m + m_f)) < 1e-12
    com = float(np.dot(masses, centres) / masses.sum())
    expected_com = (m * length / 2 + m_f * r / 2) / (m + m_f)
    assert abs(com - expected_com) < 1e-12
    inertia = sum(np.array(b.inertia.xreplace(values), float) + mk * (c - com) ** 2 * SPAN_NORMAL
                  for b, mk, c in zip(pieces, masses, centres, strict=True))
    panel = np.array(cfg.panel.inertia, float)
    expected = panel + (m * (length / 2 - com) ** 2 + m_f * (r / 2 - com) ** 2) * SPAN_NORMAL
    assert np.max(np.abs(inertia - expected)) < 1e-12
    # the Hencky rule over the rest of the span: joints at r + (j + 1/2) (L - r) / M
    joint_at = np.cumsum(lengths)[:-1]
    span = length - r
    assert np.allclose(joint_at, r + (np.arange(joints) + 0.5) * span / joints, rtol=0, atol=1e-12)
    # the references' pieces are the same numbers
    numeric = panel_pieces(m, length, panel, joints, r, m_f)
    assert np.allclose([p.mass for p in numeric], masses, rtol=1e-14, atol=0)
    numeric_coms = [p.com if p.com is not None else p.length / 2 for p in numeric]
    assert np.allclose(numeric_coms, coms, rtol=1e-14, atol=0)
    tree = [j for j in array_tree(cfg) if j.mass > 0][1:]  # the panel's pieces (the yoke first)
    assert np.isclose(tree[0].com[1], coms[0], rtol=1e-14)


def test_a_fitting_of_zero_length_and_mass_is_the_reference_chain():
    """The fitting's rule at r = 0, m_f = 0 gives the reference chain's pieces (continuity: the
    default, root_length = 0, is the reference rule itself, expression for expression)."""
    cfg = load_config_for(panels=1, sets=["panel.flex.joints=3"])
    m, length, panel = float(cfg.panel.mass), float(cfg.panel.length), np.array(cfg.panel.inertia, float)
    plain, fitted = panel_pieces(m, length, panel, 3), panel_pieces(m, length, panel, 3, 0.0, 0.0)
    for a, b in zip(plain, fitted, strict=True):
        assert np.isclose(a.mass, b.mass, rtol=1e-15) and np.isclose(a.length, b.length, rtol=1e-15)
        assert np.allclose(a.inertia, b.inertia, rtol=1e-14, atol=1e-15)
        assert a.com is None
    assert np.isclose(fitted[0].com, fitted[0].length / 2, rtol=1e-15)  # the root piece's CoM at its middle
    assert cfg.model_name == "array1_stribeck_flex3" and not cfg.root_fitting


def test_the_clamped_frequencies_are_the_remaining_spans():
    """With a fitting of 10 % of the span, the clamped panel's first two bending and first torsion
    frequencies are those of the continuous beam of span L - r clamped at the fitting's end, within
    the Hencky rule's error at M = 8 (0.35 %, 1.19 %, -0.16 % without a fitting): the fitting is rigid."""
    cfg = _fitted(8, 0.14, 0.0)
    m, length = float(cfg.panel.mass), float(cfg.panel.length)
    ei, gj = float(cfg.panel_flex.bending_stiffness), float(cfg.panel_flex.torsion_stiffness)
    i_span = float(np.array(cfg.panel.inertia)[1, 1])
    span = length - 0.14
    bending = [b**2 / (2 * np.pi) * np.sqrt(ei / (m / length * span**4)) for b in BETA_L]
    torsion = 1 / (4 * span) * np.sqrt(gj / (i_span / length))
    b, t = clamped_panel_frequencies(8, ("panel.flex.root_length=0.14",))
    errors = (b[0] / bending[0] - 1, b[1] / bending[1] - 1, t[0] / torsion - 1)
    assert np.allclose(errors, [0.0035, 0.0119, -0.0016], atol=5e-4), errors
    # a rigid fitting raises every frequency against the panel without one (a shorter span)
    b0, t0 = clamped_panel_frequencies(8, ("panel.flex.root_length=1e-9",))
    assert b[0] > 1.2 * b0[0] and t[0] > 1.05 * t0[0]


@pytest.mark.parametrize(("sets", "name"), [
    (["panel.flex.joints=2", "panel.flex.root_length=1.4"], "panel.flex.root_length"),
    (["panel.flex.joints=2", "panel.flex.root_length=-0.1"], "panel.flex.root_length"),
    (["panel.flex.joints=2", "panel.flex.root_mass=-1"], "panel.flex.root_mass"),
    (["panel.flex.root_length=0.07"], "panel.flex.root_length"),
])
def test_bad_root_fittings_are_refused_by_name(sets, name):
    with pytest.raises(ConfigError) as err:
        load_config_for(sets=sets)
    assert str(err.value).startswith(name), str(err.value)


def test_a_fitted_model_has_a_name_and_parameters_of_its_own():
    cfg = load_config_for(sets=["panel.flex.joints=2", "panel.flex.root_length=0.07"])
    assert cfg.model_name == "array3_stribeck_flex2_root" and cfg.root_fitting
    params = ParameterSet(cfg.model_spec)
    plain = ParameterSet(ModelSpec.of(1, 3, cfg.friction.law, flex_joints=2))
    assert set(params.names) - set(plain.names) == {"panel.flex.root_length", "panel.flex.root_mass"}
    assert "panel.flex.root_length" not in plain


@pytest.mark.slow  # generates the M = 2 model with a root fitting on first use
def test_the_stiff_limit_with_a_fitting_is_the_rigid_panel():
    """EI and GJ x 1e4 at M = 2 with a fitting of 5 % of the span (its own mass only): the rigid
    panels' latch times within 2e-4 s and the root hinge's peak radial load within 1 % (the friction
    scenario)."""
    from solardeploy.pipeline import ensure_model
    from solardeploy.runtime.scenarios import SCENARIOS, evaluate_scenario

    rigid = evaluate_scenario(load_config_for(), SCENARIOS["friction"]).summary
    cfg = load_config_for(sets=["panel.flex.joints=2", "panel.flex.root_length=0.07",
                                "panel.flex.bending_stiffness=7.2e7", "panel.flex.torsion_stiffness=4e7"])
    ensure_model(cfg)
    stiff = evaluate_scenario(cfg, SCENARIOS["friction"]).summary
    assert max(abs(a - b) for a, b in zip(stiff.first_latch_time, rigid.first_latch_time, strict=True)) < 2e-4
    assert abs(stiff.peak_radial_load[0] / rigid.peak_radial_load[0] - 1) < 0.01


@pytest.mark.slow  # a whole derivation (7 s)
def test_derive_takes_the_flexible_structure_and_the_fitting(tmp_path):
    """`solardeploy derive` derives the model the configuration names (it derived the rigid one
    for a flexible configuration before): its speeds and parameter count are the fitted flexible
    model's."""
    import re

    from solardeploy.modeling.schema import parameter_names
    from solardeploy.tests.conftest import solardeploy_cli

    proc = solardeploy_cli("derive", "--set", "panel.flex.joints=1", "--set", "panel.flex.root_length=0.07",
                           cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "deriving array3_stribeck_flex1_root" in proc.stderr
    found = re.search(r"(\d+) generalized speeds, \d+ named intermediates, (\d+) parameters", proc.stdout)
    assert found, proc.stdout
    assert int(found[1]) == 6 + 4 + 2 * 3  # bus, hinges, a bend and a twist per panel
    fitted = ModelSpec.of(1, 3, "stribeck", flex_joints=1, root_fitting=True)
    assert int(found[2]) == len(parameter_names(fitted))
