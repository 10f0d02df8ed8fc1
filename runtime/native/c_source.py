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
    """{``<stem>.c``, ``<stem>.h``} for the functions (C symbols = the functions' names)."""
    generator = ca.CodeGenerator(f"{stem}.c", {"with_header": True})
    for function in functions:
        generator.add(function)
    with tempfile.TemporaryDirectory() as build:
        generator.generate(build + "/")
        texts = {name: Path(build, name).read_text() for name in (f"{stem}.c", f"{stem}.h")}
    texts[f"{stem}.c"] = comparison_min_max(texts[f"{stem}.c"])
    return texts
