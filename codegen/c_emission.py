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
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

import casadi as ca

from solardeploy.codegen.library_files import function_source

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


def with_name(function: ca.Function, name: str) -> ca.Function:
    """The same function under another name (its C symbol). An SX function's graph is traced
    anew, which gives the same instructions in the same order; an MX function's body is copied,
    its calls of other functions kept as calls."""
    if function.is_a("MXFunction"):
        inputs = function.mx_in()
        outputs = function.call(inputs, True, False)  # always inline this level, never its callees
    else:
        inputs = function.sx_in()
        outputs = function.call(inputs)
    return ca.Function(name, inputs, outputs, function.name_in(), function.name_out())


def _generated(functions: Iterable[ca.Function], file_name: str, prefix: str) -> tuple[str, str]:
    """CasADi's (C, header) for ``functions`` in one file, made warning-free."""
    gen = ca.CodeGenerator(file_name, {"with_header": True, "prefix": prefix})
    for function in functions:
        gen.add(function)
    stem = file_name[:-2]
    with tempfile.TemporaryDirectory() as tmp:
        gen.generate(tmp + "/")
        c_text = Path(tmp, f"{stem}.c").read_text()
        h_text = Path(tmp, f"{stem}.h").read_text()
    return comparison_min_max(silence_unused_parameters(c_text)), h_text


def emit_c(functions: Mapping[str, ca.Function], name: str) -> tuple[str, str]:
    """(``<name>.c``, ``<name>.h``) text for the functions, in the mapping's order."""
    return _generated(functions.values(), f"{name}.c", f"{name}_")


def emit_c_files(functions: Mapping[str, ca.Function], name: str,
                 file_of: Callable[[str], str] | None = None) -> tuple[dict[str, str], str]:
    """The functions as several C files and one header: ({file name: C text}, ``<name>.h``).

    ``file_of`` maps a key of ``functions`` to the name of its file (default: the model's layout,
    :func:`~solardeploy.codegen.library_files.function_source`). Each file is generated on its
    own (so it compiles on its own); ``<name>.c`` keeps the prefix ``<name>_`` of its internal
    symbols and the CasADi version functions the header declares, any other file ``<stem>_``
    (its static helpers are its own; it also defines ``<stem>__casadi_version`` and the size
    functions, which no header declares). The header is the one of all functions in one file,
    in the mapping's order."""
    groups: dict[str, list[ca.Function]] = {}
    for key, function in functions.items():
        file_name = file_of(key) if file_of else function_source(name, key)
        groups.setdefault(file_name, []).append(function)
    files = {file_name: _generated(group, file_name, f"{file_name[:-2]}_")[0]
             for file_name, group in groups.items()}
    return files, emit_c(functions, name)[1]
