"""The emitted text files whose shape is prose, markup or a build script (the C package's Makefile,
CMakeLists.txt and README.md, the FMU's modelDescription.xml) are Jinja templates
(``codegen/templates/*.j2``), rendered from the model's manifest entry: the text is read as it will
be written, and the Python only supplies the values. Rendering is deterministic (no dates, no
unordered iteration)."""

from __future__ import annotations

from functools import cache
from typing import Any
from xml.sax.saxutils import quoteattr

import jinja2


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
    env.filters["signature"] = _signature
    env.filters["quoteattr"] = quoteattr
    return env


def render(template: str, **values: Any) -> str:
    """The text of ``templates/<template>.j2`` with ``values``."""
    return _environment().get_template(f"{template}.j2").render(**values)
