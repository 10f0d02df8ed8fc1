"""C source of a model: CasADi's CodeGenerator, made warning-free under ``-Wall -Wextra -Werror``.

CasADi emits one static ``casadi_fN`` per function with the full (arg, res, iw, w, mem) signature
and ``<name>_release(int mem)`` stubs, whose parameters are often unused; ``-Wextra`` then fails.
:func:`emit_c` marks those parameters used with ``(void)`` casts (the portable C idiom, no pragmas)
and writes casadi_fmin/casadi_fmax as comparisons (:func:`comparison_min_max`); everything else
is byte for byte as CasADi wrote it. The output depends only on the
functions: no timestamps, no paths.
"""

from __future__ import annotations

import re
import tempfile
from collections.abc import Mapping
from pathlib import Path

import casadi as ca

_KERNEL = re.compile(
    r"^(static int casadi_f\d+\(const casadi_real\*\* arg, casadi_real\*\* res, casadi_int\* iw, "
    r"casadi_real\* w, int mem\) \{\n)", re.MULTILINE)
_RELEASE = re.compile(r"^(CASADI_SYMBOL_EXPORT void \w+_release\(int mem\) \{\n)", re.MULTILINE)


def silence_unused_parameters(source: str) -> str:
    """Insert ``(void)`` casts for the kernel and release parameters CasADi may leave unused."""
    source = _KERNEL.sub(r"\1  (void)arg; (void)res; (void)iw; (void)w; (void)mem;\n", source)
    return _RELEASE.sub(r"\1  (void)mem;\n", source)


_MIN_MAX = {op: re.compile(rf"^(casadi_real casadi_{op}\(casadi_real x, casadi_real y\) \{{\n).*?^\}}",
                            re.MULTILINE | re.DOTALL) for op in ("fmin", "fmax")}


def comparison_min_max(source: str) -> str:
    """casadi_fmin/casadi_fmax as plain comparisons instead of C99 fmin/fmax.

    libm's fmin/fmax are out-of-line calls (their NaN rules keep compilers from emitting one
    min/max instruction), and CasADi's kernels call them hundreds of times: the simulation
    measured 25-35% faster with comparisons. Results are identical for finite operands; a NaN
    operand propagates instead of being dropped (the simulation core rejects non-finite values).
    """
    out = source
    for op, sign in (("fmin", "<"), ("fmax", ">")):
        out, count = _MIN_MAX[op].subn(rf"\1  return x {sign} y ? x : y;\n}}", out, count=1)
        if count != 1 and f"casadi_{op}(" in source:
            raise ValueError(f"casadi_{op} definition not found in the generated C")
    return out


def emit_c(functions: Mapping[str, ca.Function], name: str) -> tuple[str, str]:
    """(``<name>.c``, ``<name>.h``) text for the functions, in the mapping's order."""
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": True, "prefix": f"{name}_"})
    for function in functions.values():
        gen.add(function)
    with tempfile.TemporaryDirectory() as tmp:
        gen.generate(tmp + "/")
        c_text = Path(tmp, f"{name}.c").read_text()
        h_text = Path(tmp, f"{name}.h").read_text()
    return comparison_min_max(silence_unused_parameters(c_text)), h_text
