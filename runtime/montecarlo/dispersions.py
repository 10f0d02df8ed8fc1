"""Dispersions of the parameters for Monte Carlo sweeps: a validated TOML table, sampled per run.

A dispersion file has one ``[dispersions."<name>"]`` table per dispersed parameter, ``<name>``
being a parameter's dotted name as in the manifest (``friction.mu_static``,
``hinges.deployed_angle[2]``), or an array's name without index (``hinges.deployed_angle``), which
disperses every entry of it independently:

    [dispersions."friction.mu_static"]
    distribution = "normal"      # normal | uniform
    sigma = 0.10                 # normal: standard deviation
    truncate = 3.0               # normal: optional, at +-truncate sigma
    relative = true              # sigma / low / high relative to the nominal (default false)

    [dispersions."latch.x1_offset"]
    distribution = "uniform"
    low = -0.002                 # uniform: offsets from the nominal value
    high = 0.002

Relative dispersions scale the nominal: value = nominal (1 + delta); absolute ones add to it:
value = nominal + delta. Every dispersion is checked against the configuration's own validation
at the extremes it can produce (the truncation or uniform bounds; +-8 sigma for an untruncated
normal), so a distribution that can give a non-physical value is refused by name before any run.

The random numbers of run i come from ``SeedSequence(seed, spawn_key=(i,))`` (the i-th child of
``SeedSequence(seed).spawn``) alone, drawn in the sorted order of the dispersed entries: a run's
sample does not depend on the scheduler, the worker count or the batch size.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from solardeploy.modeling.config import Config, ConfigError, config_from_dict, parse_toml, read_toml_file
from solardeploy.modeling.schema import base_name, field, is_matrix, mirrored_inertia, parse_name

#: the extremes an untruncated normal is checked at, in standard deviations
UNTRUNCATED_CHECK_SIGMAS = 8.0
#: the narrowest truncation, in standard deviations: its support holds 4 % of the normal, so a draw
#: takes 25 tries on average (rejection sampling keeps every seed's samples as they were)
MIN_TRUNCATE = 0.05
DISTRIBUTIONS = ("normal", "uniform")


@dataclass(frozen=True)
class Dispersion:
    """One dispersed parameter entry (by its manifest name)."""

    name: str
    distribution: str
    relative: bool
    sigma: float = 0.0
    truncate: float | None = None
    low: float = 0.0
    high: float = 0.0

    def delta(self, rng: np.random.Generator) -> float:
        """One draw of the offset (absolute, or relative to the nominal)."""
        if self.distribution == "uniform":
            return float(rng.uniform(self.low, self.high))
        if self.sigma == 0.0:
            return 0.0
        while True:  # truncation by rejection: exact, and deterministic for a given generator
            z = float(rng.standard_normal())
            if self.truncate is None or abs(z) <= self.truncate:
                return self.sigma * z

    def extremes(self) -> tuple[float, float]:
        """The smallest and largest offsets the distribution can produce (as checked)."""
        if self.distribution == "uniform":
            return self.low, self.high
        reach = self.truncate if self.truncate is not None else UNTRUNCATED_CHECK_SIGMAS
        return -reach * self.sigma, reach * self.sigma

    def value(self, nominal: float, delta: float) -> float:
        return nominal * (1.0 + delta) if self.relative else nominal + delta


def _number(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{key} = {value!r}: must be a finite number")
    return float(value)


def _entries_of(name: str, parameter_names: Sequence[str]) -> list[str]:
    if name in parameter_names:
        return [name]
    found = [n for n in parameter_names if n.startswith(f"{name}[")]
    if not found or parse_name(name) is None:
        raise ConfigError(f"dispersions.{name!r}: not a parameter of the model (known: "
                          f"{', '.join(sorted({base_name(n) for n in parameter_names}))})")
    return found


def parse_dispersions(data: Mapping[str, Any], parameter_names: Sequence[str]) -> list[Dispersion]:
    """The dispersions of a TOML mapping, validated: names, distributions, keys, bounds."""
    unknown_top = sorted(set(data) - {"dispersions"})
    if unknown_top:
        raise ConfigError(f"{unknown_top[0]}: unknown section of a dispersion file (allowed: dispersions)")
    table = data.get("dispersions", {})
    if not isinstance(table, Mapping):
        raise ConfigError(f"dispersions = {table!r}: must be a table of parameter tables")
    out: dict[str, Dispersion] = {}
    for name, spec in table.items():
        key = f"dispersions.{name!r}"
        if not isinstance(spec, Mapping):
            raise ConfigError(f"{key} = {spec!r}: must be a table (distribution = ...)")
        dist = spec.get("distribution")
        if dist not in DISTRIBUTIONS:
            raise ConfigError(f"{key}.distribution = {dist!r}: allowed {', '.join(DISTRIBUTIONS)}")
        shape_keys = {"sigma", "truncate"} if dist == "normal" else {"low", "high"}
        allowed = {"distribution", "relative"} | shape_keys
        extra = sorted(set(spec) - allowed)
        if extra:
            raise ConfigError(f"{key}.{extra[0]} = {spec[extra[0]]!r}: unknown key for a {dist} "
                              f"dispersion (allowed: {', '.join(sorted(allowed))})")
        relative = spec.get("relative", False)
        if not isinstance(relative, bool):
            raise ConfigError(f"{key}.relative = {relative!r}: must be true or false")
        if dist == "normal":
            if "sigma" not in spec:
                raise ConfigError(f"{key}.sigma is missing: a normal dispersion needs it")
            sigma = _number(f"{key}.sigma", spec["sigma"])
            if sigma < 0:
                raise ConfigError(f"{key}.sigma = {sigma!r}: must be >= 0")
            truncate = spec.get("truncate")
            if truncate is not None:
                truncate = _number(f"{key}.truncate", truncate)
                if not truncate >= MIN_TRUNCATE:
                    support = math.erf(truncate / math.sqrt(2.0)) if truncate > 0 else 0.0
                    raise ConfigError(f"{key}.truncate = {truncate!r}: must be >= {MIN_TRUNCATE:g} standard "
                                      f"deviations (this support holds {support:.3g} of the distribution, too "
                                      "little "
                                      "to sample by rejection; for a near-constant value give a smaller sigma)")
            template = Dispersion(name, dist, relative, sigma=sigma, truncate=truncate)
        else:
            for bound in ("low", "high"):
                if bound not in spec:
                    raise ConfigError(f"{key}.{bound} is missing: a uniform dispersion needs low and high")
            low, high = _number(f"{key}.low", spec["low"]), _number(f"{key}.high", spec["high"])
            if not low <= high:
                raise ConfigError(f"{key}.low = {low!r}: must be <= high = {high!r}")
            template = Dispersion(name, dist, relative, low=low, high=high)
        for entry in _entries_of(name, parameter_names):
            if entry in out:
                raise ConfigError(f"{key}: {entry} is dispersed twice")
            out[entry] = Dispersion(entry, template.distribution, template.relative, template.sigma,
                                    template.truncate, template.low, template.high)
    return [out[n] for n in sorted(out)]


def load_dispersions(path: str | Path | None, parameter_names: Sequence[str],
                     wings: int = 1) -> list[Dispersion]:
    """The dispersions of a file, or of the shipped default (``default_dispersions.toml``; for two
    wings ``default_dispersions_two_wings.toml``, every dispersion independent per hinge)."""
    if path is None:
        package = resources.files("solardeploy.runtime.montecarlo")
        source = "default_dispersions_two_wings.toml" if wings > 1 else "default_dispersions.toml"
        text = package.joinpath(source).read_text()
        return parse_dispersions(parse_toml(text, source), parameter_names)
    return parse_dispersions(read_toml_file(path, "--dispersions"), parameter_names)


def _set(data: dict, name: str, value: float) -> None:
    parsed = parse_name(name)
    if parsed is None:
        raise ConfigError(f"parameter {name!r}: not a dotted parameter name")
    section, key, index = parsed
    if not index:
        data[section][key] = value
        return
    given = data[section][key]
    if not isinstance(given, list) or (len(index) == 3 and is_matrix(given)):
        # one value given for every hinge or panel: one entry each, so that this entry can differ
        wings, panels = int(data["wings"]["count"]), int(data["panel"]["count"])
        count = field(f"{section}.{key}").entries(wings * (panels + 1), wings)
        copies = [given] * count
        if is_matrix(given) and wings > 1:  # an inertia given once: wing 2's panels take its mirror image
            copies = [given] * panels + [mirrored_inertia(given)] * panels
        data[section][key] = json.loads(json.dumps(copies))  # independent copies (a matrix)
    target = data[section][key]
    for i in index[:-1]:
        target = target[i]
    target[index[-1]] = value


def sampled_config(config: Config, values: Mapping[str, float]) -> Config:
    """The configuration with the sampled parameter values, validated (ConfigError names the key)."""
    data = config.to_dict()
    for name, value in values.items():
        _set(data, name, value)
    return config_from_dict(data)


def check_support(config: Config, dispersions: Sequence[Dispersion], nominal: Mapping[str, float]) -> None:
    """Refuse, by name, a dispersion whose extreme values make the configuration invalid."""
    for d in dispersions:
        for delta in d.extremes():
            value = d.value(nominal[d.name], delta)
            try:
                sampled_config(config, {d.name: value})
            except ConfigError as exc:
                raise ConfigError(f"dispersions.{d.name!r}: the {d.distribution} dispersion can produce "
                                  f"{d.name} = {value!r}, which the configuration refuses ({exc})") from None


def run_sample(seed: int, index: int, dispersions: Sequence[Dispersion],
               nominal: Mapping[str, float]) -> dict[str, float]:
    """The sampled values of run ``index``: from (seed, index) alone."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))
    return {d.name: d.value(nominal[d.name], d.delta(rng)) for d in dispersions}
