"""The deploying array inside Basilisk (AVS Lab's astrodynamics framework, the ``bsk`` wheel):
a Basilisk module whose dynamics are solardeploy's C core, so that Basilisk's navigation and
flight-software modules fly the spacecraft while the array deploys.

Install: ``pip install bsk`` (or the checkout's extra, ``pip install ".[basilisk]"``) (checked with bsk 2.12.1).

:class:`DeployingArray` is a Python ``SysModel``. It owns the whole spacecraft's dynamics (bus +
array, free-floating); do not add a Basilisk ``Spacecraft`` for the same vehicle.

Messages
    ``cmdTorqueInMsg`` (``CmdTorqueBodyMsg``, in): ``torqueRequestBody``, N m, body frame B: the
    control torque on the bus, clipped per axis to ``actuator_limit`` (default the configuration's
    ``control.torque_limit``: the actuator's limit, as the project's own control laws saturate);
    unlinked, the torque is zero.
    ``scStateOutMsg`` (``SCStatesMsg``, out): ``r_BN_N`` [m], ``v_BN_N`` [m/s], ``sigma_BN``
    (MRPs, the short set: |sigma| <= 1, ``MRPSwitchCount`` counts the switches), ``omega_BN_B``
    [rad/s]; ``r_CN_N`` and ``v_CN_N`` (the system CoM) are left 0: Basilisk's attitude modules
    do not read them, and the system CoM is the bus's plus the array's, which this module does not
    resolve.
    ``hingeOutMsgs[k]`` (``HingedRigidBodyMsg``, out): ``theta`` [rad], ``thetaDot`` [rad/s] of
    hinge k (numbered from 0, as everywhere in solardeploy).
    The module also records, at every update, the time, hinge angles and rates, latch states,
    held peak loads and the applied torque (:meth:`DeployingArray.history`).

Frames and conventions (docs/model.md): Basilisk's N is the inertial frame and B the body frame;
the project's bus frame is B, with its origin at the bus CoM, so ``r_BN_N`` is the project's r (N
axes) and ``omega_BN_B`` its omega (bus axes); ``v_BN_N`` is the project's v (bus axes) turned
into N. The project's quaternion (w, x, y, z), bus to N, is Basilisk's Euler-parameter set of
[BN] (beta_0 = w), so sigma_BN = (x, y, z) / (1 + w), taken with the opposite sign of the
quaternion when w < 0 (the shadow set).

Task order: add the module to a dynamics task with a higher priority than the flight software's
(or a task of its own that runs first). At time t_k it reads the torque the flight software wrote
at t_(k-1), holds it over [t_(k-1), t_k] while the core integrates (its adaptive method and error
control; the state at t_k from its dense output, so the trajectory does not depend on the task
rate), and writes the state at t_k, which the flight software reads in the same tick. That is the
ordering of the project's sampled control laws (control.sample_time): the law at the state of t_k,
held until t_(k+1).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

try:
    from Basilisk.architecture import messaging, sysModel
except ImportError as missing:  # pragma: no cover - exercised where bsk is absent
    raise ImportError("solardeploy.basilisk needs Basilisk (the bsk wheel): "
                      "pip install bsk") from missing

from solardeploy.modeling.config import Config, load_config_for
from solardeploy.pipeline import ensure_model
from solardeploy.runtime.core_handle import CoreHandle
from solardeploy.runtime.integrator_options import IntegratorOptions
from solardeploy.runtime.rotations import quaternion_rotation
from solardeploy.runtime.scenarios import SCENARIOS

#: the history the module records at each update: name -> what it holds
HISTORY = {
    "t": "s, the update's time",
    "theta": "rad, hinge angles (n_hinges)",
    "theta_dot": "rad/s, hinge rates (n_hinges)",
    "latch_engaged": "1 while the hinge's latch holds (n_hinges)",
    "radial_load_peak": "N, largest |F_r| per hinge since the previous update (refined between steps)",
    "bending_moment_peak": "N m, largest |M_b| per hinge since the previous update",
    "torque": "N m, the torque applied over the interval that ended here, bus axes (after the limit)",
    "sigma_BN": "MRPs written to scStateOutMsg",
    "omega_BN_B": "rad/s written to scStateOutMsg",
}


def quaternion_to_mrp(quat: Sequence[float]) -> tuple[np.ndarray, bool]:
    """(sigma_BN, shadow): the short MRP set of the project's quaternion (w, x, y, z; bus to N, the
    Euler parameters of [BN]) and whether it is the quaternion's shadow set (w < 0)."""
    w, v = float(quat[0]), np.asarray(quat[1:4], dtype=float)
    norm = math.sqrt(w * w + float(v @ v))
    w, v = w / norm, v / norm
    if w < 0.0:
        return -v / (1.0 - w), True
    return v / (1.0 + w), False


def mrp_to_quaternion(sigma: Sequence[float]) -> np.ndarray:
    """The quaternion (w, x, y, z; bus to N) of the MRP set sigma_BN."""
    s = np.asarray(sigma, dtype=float)
    s2 = float(s @ s)
    return np.concatenate([[(1.0 - s2) / (1.0 + s2)], 2.0 * s / (1.0 + s2)])


def _configuration(config: Config | str | Path | None, friction: str | None, sets: Sequence[str]) -> Config:
    if isinstance(config, Config):
        if friction is not None or sets:
            raise ValueError("friction and sets apply to a configuration file: with a Config object, "
                             "set them in it")
        return config
    return load_config_for(config, friction_law=friction, sets=sets)


class DeployingArray(sysModel.SysModel):
    """The spacecraft (bus + deploying array) of a solardeploy configuration as a Basilisk module.

    ``config``: a TOML path (read over the default, as ``--config``), a :class:`Config`, or None
    (the default array); ``friction`` (a law, as ``--friction``) and ``sets`` (``KEY=VALUE``
    items, as ``--set``) apply to a path or the default. ``scenario``: the project scenario whose
    parameters and start state the module takes (its control law is not used: the torque is the
    flight software's); it must be uncontrolled (``friction`` or ``free``). ``duration`` [s]: the
    run's end (default the configuration's scenario.duration); the module refuses to go past it.
    ``initial_sigma_BN`` (MRPs) and ``initial_omega_BN_B`` [rad/s]: the bus's start attitude and
    rate (default: identity, at rest). ``options``: the integrator's (default simulate's).
    ``actuator_limit`` [N m per axis]: the clip of the commanded torque (default
    control.torque_limit; ``math.inf`` for none). A clamped bus (``bus.fixed``) is refused: there
    is no attitude to fly."""

    def __init__(self, config: Config | str | Path | None = None, *, friction: str | None = None,
                 sets: Sequence[str] = (), scenario: str = "friction", duration: float | None = None,
                 initial_sigma_BN: Sequence[float] | None = None,
                 initial_omega_BN_B: Sequence[float] | None = None,
                 options: IntegratorOptions | None = None, actuator_limit: float | None = None) -> None:
        super().__init__()
        self.config = _configuration(config, friction, sets)
        if self.config.bus.fixed:
            raise ValueError("bus.fixed = true (a ground test: the bus is clamped): there is no attitude for "
                             "Basilisk to fly; use a free-floating configuration")
        if scenario not in SCENARIOS:
            raise ValueError(f"scenario = {scenario!r}: allowed {', '.join(SCENARIOS)}")
        if SCENARIOS[scenario].control != "none":
            raise ValueError(f"scenario = {scenario!r} closes the loop with the project's "
                             f"{SCENARIOS[scenario].control} law; in Basilisk the flight software does: choose "
                             f"an uncontrolled one (friction, free)")
        self.model = ensure_model(self.config)
        self.setup = SCENARIOS[scenario].setup(self.config, self.model)
        self.duration = float(self.setup.duration if duration is None else duration)
        if not (math.isfinite(self.duration) and self.duration > 0.0):
            raise ValueError(f"duration = {duration!r}: must be a finite time > 0 s")
        self.options = options or IntegratorOptions()
        limit = self.config.control.torque_limit if actuator_limit is None else float(actuator_limit)
        if not limit > 0.0:
            raise ValueError(f"actuator_limit = {actuator_limit!r}: must be > 0 N m (math.inf for none)")
        self.actuator_limit = limit
        self.x0 = self.setup.x0.copy()
        self._set_start(initial_sigma_BN, initial_omega_BN_B)
        n_h = self.model.n_hinges
        self.cmdTorqueInMsg = messaging.CmdTorqueBodyMsgReader()
        self.scStateOutMsg = messaging.SCStatesMsg()
        self.hingeOutMsgs = [messaging.HingedRigidBodyMsg() for _ in range(n_h)]
        self.core: CoreHandle | None = None
        self._history: dict[str, list] = {name: [] for name in HISTORY}
        self._switches = 0
        self._shadow = False
        self._schedule: list[tuple[float, np.ndarray]] = []

    def _set_start(self, sigma: Sequence[float] | None, omega: Sequence[float] | None) -> None:
        blocks = self.model.block_ranges
        if sigma is not None:
            s = np.asarray(sigma, dtype=float)
            if s.shape != (3,) or not np.all(np.isfinite(s)):
                raise ValueError(f"initial_sigma_BN = {sigma!r}: must be 3 finite MRPs")
            a, b = blocks["quat"]
            self.x0[a:b] = mrp_to_quaternion(s)
        if omega is not None:
            w = np.asarray(omega, dtype=float)
            if w.shape != (3,) or not np.all(np.isfinite(w)):
                raise ValueError(f"initial_omega_BN_B = {omega!r}: must be 3 finite rates (rad/s, body axes)")
            a, b = blocks["omega"]
            self.x0[a:b] = w

    # -- Basilisk's calls ----------------------------------------------------------------------------
    def Reset(self, CurrentSimNanos: int) -> None:
        """A new run from the start state at t = 0 (Basilisk's InitializeSimulation)."""
        if CurrentSimNanos != 0:
            raise ValueError(f"Reset at {CurrentSimNanos * 1e-9} s: the module's runs start at t = 0")
        if self.core is not None:
            self.core.close()
        stages = list(self.setup.schedule)
        self.core = CoreHandle(self.model, stages[0][1] if stages else self.setup.p, self.x0, self.duration,
                               options=self.options)
        self._schedule = [(t, stages[i + 1][1] if i + 1 < len(stages) else self.setup.p)
                          for i, (t, _) in enumerate(stages)]
        self._history = {name: [] for name in HISTORY}
        self._switches, self._shadow = 0, quaternion_to_mrp(self._quat(self.x0))[1]
        self._state_payload = messaging.SCStatesMsgPayload()  # written anew each update, made once
        self._hinge_payloads = [messaging.HingedRigidBodyMsgPayload() for _ in self.hingeOutMsgs]

    def UpdateState(self, CurrentSimNanos: int) -> None:
        """Hold the commanded torque from the core's time to this update's, integrate, write the state."""
        if self.core is None:
            raise RuntimeError("UpdateState before Reset: add the module to a task and call "
                               "InitializeSimulation")
        t = CurrentSimNanos * 1e-9
        if t > self.duration * (1.0 + 1e-12):
            raise ValueError(f"t = {t} s is past the module's duration = {self.duration} s (set duration=...)")
        tau = np.zeros(3)
        if self.cmdTorqueInMsg.isLinked() and self.cmdTorqueInMsg.isWritten():
            tau = np.asarray(self.cmdTorqueInMsg().torqueRequestBody, dtype=float)
        tau = np.clip(tau, -self.actuator_limit, self.actuator_limit)
        self.core.set_torque(tau)
        while self._schedule and self._schedule[0][0] <= t:  # a stuck root hinge released (wings.release_delay)
            t_change, p_after = self._schedule.pop(0)
            self.core.advance(t_change)
            self.core.set_parameters(p_after)
        self.core.advance(min(t, self.duration))
        self._write(CurrentSimNanos, tau)

    # -- results -----------------------------------------------------------------------------------
    def history(self) -> dict[str, np.ndarray]:
        """What the module recorded at each update (HISTORY names), as arrays (one row per update)."""
        return {name: np.array(rows) for name, rows in self._history.items()}

    def latch_times(self) -> np.ndarray:
        """Each hinge's first engagement [s] so far (nan until it engaged)."""
        return self._core().latch_times()

    def events(self) -> list[tuple[float, int, str]]:
        """The core's event log so far: (t [s], hinge, kind)."""
        return self._core().events()

    # -- helpers -------------------------------------------------------------------------------------
    def _core(self) -> CoreHandle:
        if self.core is None:
            raise RuntimeError("the module has not been reset (InitializeSimulation) yet")
        return self.core

    def _quat(self, x: np.ndarray) -> np.ndarray:
        a, b = self.model.block_ranges["quat"]
        return x[a:b]

    def _write(self, nanos: int, tau: np.ndarray) -> None:
        core = self._core()
        x = core.state()
        blocks = self.model.block_ranges
        quat = self._quat(x)
        sigma, shadow = quaternion_to_mrp(quat)
        if shadow != self._shadow:
            self._switches += 1
            self._shadow = shadow
        rot = quaternion_rotation(quat)
        payload = self._state_payload
        payload.r_BN_N = x[slice(*blocks["r"])].tolist()
        payload.v_BN_N = (rot @ x[slice(*blocks["v"])]).tolist()
        payload.sigma_BN = sigma.tolist()
        payload.omega_BN_B = x[slice(*blocks["omega"])].tolist()
        payload.MRPSwitchCount = self._switches
        self.scStateOutMsg.write(payload, nanos, self.moduleID)
        theta, theta_dot = x[slice(*blocks["theta"])], x[slice(*blocks["theta_dot"])]
        for k, (msg, hinge) in enumerate(zip(self.hingeOutMsgs, self._hinge_payloads, strict=True)):
            hinge.theta, hinge.thetaDot = float(theta[k]), float(theta_dot[k])
            msg.write(hinge, nanos, self.moduleID)
        out = core.outputs(("latch_engaged", "radial_load_peak", "bending_moment_peak"))
        row: dict[str, Any] = {"t": nanos * 1e-9, "theta": theta.copy(), "theta_dot": theta_dot.copy(),
                               "latch_engaged": out["latch_engaged"],
                               "radial_load_peak": out["radial_load_peak"],
                               "bending_moment_peak": out["bending_moment_peak"], "torque": tau.copy(),
                               "sigma_BN": sigma, "omega_BN_B": x[slice(*blocks["omega"])]}
        for name, value in row.items():
            self._history[name].append(value)
