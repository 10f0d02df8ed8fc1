"""The tuned gains as the [control] section ``solardeploy simulate --config`` reads."""

from __future__ import annotations

import numpy as np

from solardeploy.modeling.config import Config
from solardeploy.modeling.schema import parse_name


def controller_toml(config: Config, params: list[str], gains: np.ndarray) -> str:
    """The [control] section with the tuned values, as ``solardeploy simulate --config`` reads it."""
    # every key of [control] (the schema's, in its order), the tuned entries replaced
    values = {key: list(v) if isinstance(v, list | tuple) else v
              for key, v in config.to_dict()["control"].items()}
    for name, v in zip(params, gains, strict=True):
        parsed = parse_name(name)
        if parsed is None or parsed[0] != "control" or parsed[1] not in values:
            raise ValueError(f"{name!r}: not an entry of [control]")
        _, key, index = parsed
        if index:
            values[key][index[0]] = float(v)
        else:
            values[key] = float(v)
    lines = ["# tuned by `solardeploy tune`", "[control]"]
    for key, v in values.items():
        lines.append(f"{key} = [{', '.join(repr(float(x)) for x in v)}]" if isinstance(v, list)
                     else f"{key} = {float(v)!r}")
    return "\n".join(lines) + "\n"
