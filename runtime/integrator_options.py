"""The integrator's options (a light module: the command line reads its defaults without loading
the runtime).

The default tolerance, rtol 1e-6 with atol 1e-8, with the ``auto`` method: measured against
DOPRI5 at rtol 1e-10 on every scenario of the default configuration, the LuGre law and 1 and 7
panels, it moves first-latch times by at most 5e-5 s and peak attitudes by at most 3e-6 deg, 20
and 30 times inside the bounds the tests hold the tolerance-independence of the results to
(1 ms, 1e-4 deg), at 0.36 of the wall time of DOPRI5 at rtol 1e-8 on the default deployment
(tests/runtime/test_integrators.py; solardeploy bench --section simulation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: the integration methods of simulate.c, by name: their SD_METHOD_* numbers
METHODS = {"dopri5": 0, "ros34pw2": 1, "auto": 2}


@dataclass(frozen=True)
class IntegratorOptions:
    """Method, error control and limits of the integrator (SI units)."""

    rtol: float = 1e-6
    atol: float = 1e-8
    h_init: float = 1e-4
    h_max: float = 0.05
    h_min: float = 1e-12
    max_steps: int = 5_000_000
    output_step: float = 0.01  #: s, spacing of the returned samples (dense output)
    method: str = "auto"  #: one of METHODS

    def check(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"integrator.method = {self.method!r}: allowed {', '.join(METHODS)}")
        for name in ("rtol", "atol", "h_init", "h_max", "h_min", "output_step"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"integrator.{name} = {value!r}: must be a positive finite number")
        if self.max_steps < 1:
            raise ValueError(f"integrator.max_steps = {self.max_steps!r}: must be >= 1")
