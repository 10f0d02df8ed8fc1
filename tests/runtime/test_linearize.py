"""`solardeploy linearize`: the locked array's linear model against an independent code (Pinocchio's
centroidal composite inertia of the same tree), its files and its refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg

from solardeploy.modeling.config import load_config, load_config_for
from solardeploy.runtime.linear_model import linearize_locked
from solardeploy.runtime.model_store import find_model, parameter_vector
from solardeploy.runtime.studies.linearize import LinearizeRequest, linearize_into_folder
from solardeploy.tests.conftest import solardeploy_cli

pin = pytest.importorskip("pinocchio", reason="pinocchio (test extra) is not installed")


def _pinocchio_inertia(cfg, theta):
    from solardeploy.validation.pinocchio_tree import pinocchio_configuration, pinocchio_tree

    model = pinocchio_tree(cfg)
    data = model.createData()
    q = pinocchio_configuration(cfg, np.asarray(theta))
    pin.ccrba(model, data, q, np.zeros(model.nv))
    return data.Ig.mass, np.array(data.Ig.inertia)


@pytest.mark.parametrize("angles", ["deployed", "half"])
def test_the_torque_input_block_is_the_inverse_system_inertia_pinocchio_gives(angles):
    """B's rotational block is J^-1, J the system's inertia about its CoM with the hinges locked,
    here from Pinocchio's centroidal composite rigid-body inertia of the same tree (bus attitude
    identity: world axes are bus axes); A is the double integrator of a rigid body."""
    cfg = load_config()
    model = find_model(cfg)
    deployed = np.asarray(cfg.hinges.deployed_angle)
    theta = deployed if angles == "deployed" else 0.5 * deployed
    lin = linearize_locked(model, parameter_vector(cfg, model), theta)
    mass, inertia = _pinocchio_inertia(cfg, theta)
    assert lin.mass == pytest.approx(mass, rel=1e-12)
    assert np.allclose(lin.inertia, inertia, rtol=1e-11, atol=1e-9)
    assert np.allclose(lin.B[3:], np.linalg.inv(inertia), rtol=1e-10, atol=1e-15)
    assert np.array_equal(lin.A[:3, 3:], np.eye(3)) and not np.any(lin.A[3:]) and not np.any(lin.B[:3])
    moments = sorted(m.principal_moment for m in lin.modes)
    assert np.allclose(moments, np.linalg.eigvalsh(inertia), rtol=1e-10)
    assert all(m.frequency_hz == 0.0 and m.damping_ratio is None for m in lin.modes)


def test_linearize_writes_its_files_and_matlab_reads_the_names(tmp_path):
    import scipy.io

    cfg = load_config()
    result = linearize_into_folder(LinearizeRequest(cfg, tmp_path / "lin"))
    mat = scipy.io.loadmat(tmp_path / "lin" / "linear.mat")
    for name in ("A", "B", "C", "D"):
        assert np.array_equal(mat[name], getattr(result.linear, name))
    assert [str(s[0]) for s in mat["states"].ravel()] == list(result.linear.states)
    modes = json.loads((tmp_path / "lin" / "modes.json").read_text())
    assert len(modes["modes"]) == 3 and modes["modes"][0]["damping_ratio"] is None
    record = json.loads((tmp_path / "lin" / "run.json").read_text())
    assert record["status"] == "complete" and set(record["files"]) == {"linear.npz", "linear.mat", "modes.json",
                                                                        "config.toml"}
    with np.load(tmp_path / "lin" / "linear.npz") as npz:
        assert np.array_equal(npz["B"], result.linear.B)


def test_a_clamped_bus_or_wrong_angles_are_refused_before_anything_is_written(tmp_path):
    out = solardeploy_cli("linearize", "--set", "bus.fixed=true", "--out", str(tmp_path / "a"), cwd=tmp_path)
    assert out.returncode == 2 and "bus.fixed = true" in out.stderr and not (tmp_path / "a").exists()
    out = solardeploy_cli("linearize", "--at", "angles=[1, 2]", "--out", str(tmp_path / "b"), cwd=tmp_path)
    assert out.returncode == 2 and "4 finite hinge angles" in out.stderr and not (tmp_path / "b").exists()


@pytest.mark.slow  # the two-wing model is generated and compiled here (cold cache: about 25 s)
def test_two_wings_linearize_to_one_locked_body(tmp_path):
    from solardeploy.pipeline import ensure_model

    two = load_config_for(wings=2)  # two wings: one locked body, its inertia symmetric positive definite
    request = LinearizeRequest(two, tmp_path / "c", model_provider=ensure_model)
    inertia = linearize_into_folder(request).linear.inertia
    assert np.allclose(inertia, inertia.T) and np.all(np.linalg.eigvalsh(inertia) > 0)


@pytest.mark.slow
def test_the_flexible_modes_are_those_of_pinocchios_mass_matrix_and_the_joint_springs():
    """Flexible panels, hinges locked: the linear model's flexible modes (undamped frequencies
    sqrt(lambda) of K against the reduced mass) equal those of Pinocchio's crba on the same segmented
    tree, with the translation eliminated by zero momentum; each damping ratio is the stiffness-
    proportional one, zeta_i = zeta omega_i / omega_1 (docs/model.md), to first order."""
    from solardeploy.pipeline import ensure_model
    from solardeploy.runtime.studies.linearize import flexible_rates
    from solardeploy.validation.pinocchio_tree import pinocchio_joint_configuration, pinocchio_tree, tree_order

    cfg = load_config_for(None, sets=["panel.flex.joints=2"])
    model = ensure_model(cfg)
    stiffness, damping = flexible_rates(cfg)
    theta = np.asarray(cfg.hinges.deployed_angle)
    lin = linearize_locked(model, parameter_vector(cfg, model), theta, (stiffness, damping))
    flexible = [m for m in lin.modes if m.kind == "flexible"]
    assert len(flexible) == len(stiffness) and len(lin.modes) == 3 + len(stiffness)
    pm = pinocchio_tree(cfg)
    n_h = cfg.hinge_count
    q = pinocchio_joint_configuration(cfg, np.r_[theta, np.zeros(len(stiffness))])
    m = pin.crba(pm, pm.createData(), q)
    m = np.triu(m) + np.triu(m, 1).T
    order = np.array(tree_order(cfg))
    flex_rows = 6 + np.flatnonzero(order >= n_h)  # Pinocchio's flexible joints, ours in order[...] - n_h
    keep = np.r_[3:6, flex_rows]
    reduced = m[np.ix_(keep, keep)] - m[:3, keep].T @ np.linalg.solve(m[:3, :3], m[:3, keep])
    k = np.zeros(len(keep))
    k[3:] = stiffness[order[order >= n_h] - n_h]
    w2 = scipy.linalg.eigh(np.diag(k), reduced, eigvals_only=True)
    expected = np.sqrt(np.clip(w2[3:], 0.0, None)) / (2 * np.pi)
    # with stiffness-proportional damping each eigenvalue pair's |lambda| is the undamped frequency
    assert np.allclose(sorted(f.frequency_hz for f in flexible), expected, rtol=1e-8)
    ratio = damping[0] / stiffness[0]  # c = (2 zeta / omega_1) k on every joint
    for f in flexible:
        assert f.damping_ratio == pytest.approx(ratio * 2 * np.pi * f.frequency_hz / 2, rel=1e-6)
