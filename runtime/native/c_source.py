"""C text of CasADi functions for the runtime's own host libraries (never shipped).

The committed C of ``generated/`` is the product for C users and keeps CasADi's text (apart from
its (void) casts); the runtime's libraries are built for speed on this machine, so CasADi's
fmin/fmax become plain comparisons here.
"""

from __future__ import annotations

import re
import tempfile
from collections.abc import Iterable
from pathlib import Path

import casadi as ca

_MIN_MAX = {op: re.compile(rf"^(casadi_real casadi_{op}\(casadi_real x, casadi_real y\) \{{\n).*?^\}}",
                            re.MULTILINE | re.DOTALL) for op in ("fmin", "fmax")}


def comparison_min_max(source: str) -> str:
    """casadi_fmin/casadi_fmax as plain comparisons instead of C99 fmin/fmax.

    libm's fmin/fmax are out-of-line calls (their NaN rules keep compilers from emitting one
    min/max instruction), and CasADi's kernels call them hundreds of times: the simulation
    library measured 25-35% faster with comparisons. Results are identical for finite operands;
    a NaN operand propagates instead of being dropped (the integrator rejects non-finite values).
    """
    out = source
    for op, sign in (("fmin", "<"), ("fmax", ">")):
        out, count = _MIN_MAX[op].subn(rf"\1  return x {sign} y ? x : y;\n}}", out, count=1)
        if count != 1 and f"casadi_{op}(" in source:
            raise ValueError(f"casadi_{op} definition not found in the generated C")
    return out


def host_c_sources(functions: Iterable[ca.Function], stem: str) -> dict[str, str]:
    """C files of the functions (C symbols = the functions' names): ``<stem>_<function>.c`` and
    ``.h`` for each, so that they compile in parallel (compile time follows the size of the
    largest, forward_dynamics, not the sum), and ``<stem>.h`` including every header."""
    texts: dict[str, str] = {}
    with tempfile.TemporaryDirectory() as build:
        for function in functions:
            unit = f"{stem}_{function.name()}"
            generator = ca.CodeGenerator(f"{unit}.c", {"with_header": True})
            generator.add(function)
            generator.generate(build + "/")
            texts[f"{unit}.c"] = comparison_min_max(Path(build, f"{unit}.c").read_text())
            texts[f"{unit}.h"] = Path(build, f"{unit}.h").read_text()
    units = sorted(name for name in texts if name.endswith(".h"))
    texts[f"{stem}.h"] = "".join(f'#include "{name}"\n' for name in units)
    return texts
