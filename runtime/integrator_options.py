"""The integrator's options (a light module: the command line reads its defaults without loading
the runtime).

The default tolerance is rtol 1e-6 with atol 1e-8 and the ``auto`` method; what it costs and how
close it comes to tighter ones: docs/measured.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from solardeploy.modeling.name_tables import (
    ERROR_CONTROLS,
    FIXED_STEP_METHODS,
    FIXED_STEP_RANGE,
    INTEGRATOR_METHODS,
)
from solardeploy.runtime.request_fields import check_fields

#: the relative tolerances the integrator can meet: double precision ends near 1e-16, and the
#: error estimate of a step needs a few digits above that; past 0.1 there is no accuracy at all
RTOL_RANGE = (1e-13, 0.1)
ATOL_MIN = 1e-300  #: atol must be positive (1e-2 rtol by default)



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
    method: str = "auto"  #: one of INTEGRATOR_METHODS (modeling/name_tables.py)
    step: float = 0.0  #: s, the step of a fixed method (rk4, frame); 0 for the adaptive ones
    #: the states the adaptive methods' error norm covers: one of ERROR_CONTROLS (modeling/name_tables.py)
    error_control: str = "all"

    def check(self) -> None:
        ERROR_CONTROLS.get(self.error_control, "integrator.error_control (--error-control)")
        if INTEGRATOR_METHODS.get(self.method).fixed_step:
            low, high = FIXED_STEP_RANGE
            if not (isinstance(self.step, int | float) and low <= self.step <= high):
                raise ValueError(f"integrator.step (--step) = {self.step!r}: the fixed method {self.method} "
                                 f"takes a step from {low!r} s to {high!r} s (e.g. --step 0.001)")
            if self.output_step < self.step * (1 - 1e-9):
                raise ValueError(f"integrator.output_step = {self.output_step!r}: must not be shorter than the "
                                 f"fixed step {self.step!r} s")
        elif self.step != 0.0:
            raise ValueError(f"integrator.step (--step) = {self.step!r}: only the fixed methods "
                             f"({', '.join(FIXED_STEP_METHODS)}) take a step; {self.method} chooses its own")
        for name in ("rtol", "atol", "h_init", "h_max", "h_min", "output_step"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"integrator.{name} = {value!r}: must be a positive finite number")
        if not RTOL_RANGE[0] <= self.rtol <= RTOL_RANGE[1]:
            raise ValueError(f"integrator.rtol (--rtol) = {self.rtol!r}: allowed {RTOL_RANGE[0]:g} to "
                             f"{RTOL_RANGE[1]:g} (below, rounding error exceeds the tolerance: no step passes)")
        if not self.atol >= ATOL_MIN:
            raise ValueError(f"integrator.atol = {self.atol!r}: must be >= {ATOL_MIN:g}")
        if not self.h_min < self.h_max:
            raise ValueError(f"integrator.h_min = {self.h_min!r}: must be < h_max = {self.h_max!r}")
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int) or self.max_steps < 1:
            raise ValueError(f"integrator.max_steps = {self.max_steps!r}: must be an integer >= 1")

    def __post_init__(self) -> None:
        check_fields(self)  # TypeError / ValueError naming the field, as the standard library's types
