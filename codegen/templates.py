"""Every emitted file that is not CasADi's C is a Jinja template (``codegen/templates/*.j2``): the
C package's headers (``<model>_sim.h``, ``<model>_parameters.h``, ``sim_tables.h`` and ``.c``, the
identity functions), its Makefile, CMakeLists.txt and README.md, the FMU's modelDescription.xml,
``fmu_model.h`` and its clone declarations, rendered from the model's manifest entry: the text is
read as it will be written, and the Python only supplies the values. Rendering is deterministic (no dates, no
unordered iteration)."""

from __future__ import annotations

from functools import cache
from typing import Any
from xml.sax.saxutils import quoteattr

import jinja2


def c_identifier(name: str) -> str:
    """A manifest name as the tail of a C macro: ``bus.inertia[0,1]`` -> ``BUS_INERTIA_0_1``."""
    out = "".join(ch.upper() if ch.isalnum() else "_" for ch in name)
    while "__" in out:
        out = out.replace("__", "_")
    return out.strip("_")


def c_double(value: float) -> str:
    """A double as a C literal that reads back to the same value (Python's repr)."""
    return repr(float(value))


def c_string(text: str) -> str:
    """A C string literal of ``text``."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _code(value: object) -> str:
    """`value`, as Markdown code."""
    return f"`{value}`"


def _signature(entry: dict[str, Any]) -> str:
    """'name(in[6x4], ...) -> (out[...], ...)' of a manifest function entry."""
    def fmt(items: list[dict[str, Any]]) -> str:
        return ", ".join(f"{io['name']}[{io['shape'][0]}x{io['shape'][1]}]" for io in items)
    return f"{entry['name']}({fmt(entry['inputs'])}) -> ({fmt(entry['outputs'])})"


@cache
def _environment() -> jinja2.Environment:
    env = jinja2.Environment(loader=jinja2.PackageLoader("solardeploy.codegen", "templates"),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True, trim_blocks=True,
                             lstrip_blocks=True, autoescape=False)
    env.filters["code"] = _code
    env.filters["c_identifier"] = c_identifier
    env.filters["c_double"] = c_double
    env.filters["c_string"] = c_string
    env.filters["signature"] = _signature
    env.filters["quoteattr"] = quoteattr
    return env


def render(template: str, **values: Any) -> str:
    """The text of ``templates/<template>.j2`` with ``values``."""
    return _environment().get_template(f"{template}.j2").render(**values)
