"""Measured ground-test data for ``solardeploy fit``: a CSV file (RFC 4180, read by the csv module)
whose first row names each column as ``name [unit]``.

Columns:

- ``t [s]`` (or ``[ms]``): the sample times, increasing, from the release (t = 0) on; irregular
  spacing is fine (the model is sampled at these times by its dense output).
- ``theta[k] [rad]`` or ``[deg]``: the angle of hinge k (hinges numbered from 0), docs/model.md's
  hinge angle (0 stowed-flat reference, the deployed angle at lock).
- ``theta_dot[k] [rad/s]`` or ``[deg/s]``: the rate of hinge k.

Measured events and peaks, each given once (its value in one row, the column's other cells empty):

- ``latch_time[k] [s]`` (or ``[ms]``): when hinge k latched (the pawl's engagement);
- ``peak_radial_load[k] [N]``, ``peak_axial_load[k] [N]`` (or ``[kN]``), ``peak_bending_moment[k]
  [N m]`` (or ``[kN m]``): the largest load of hinge k over the test (a load cell's latch-up peak).

Any subset of the hinges is allowed; every value is converted to SI (rad, rad/s, s, N, N m). An
empty cell or ``nan`` in a time series is a missing value: a row holding one is refused unless
``drop_nan`` (then it is dropped and counted). Everything else that cannot be fitted is refused by
name, before any model is run: a file that is not a regular text file or too large, a header that
does not parse, an unknown or duplicate column, a unit that is not one of the signal's, a measured
event or peak given in no row or in several, a latch time not after the release or a negative peak,
a row of the wrong length, a number that does not parse or is infinite, times that do not increase,
a hinge the model does not have, and an angle outside the hinge's travel by more than
:data:`TRAVEL_SLACK` (the usual cause: degrees read as radians).
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from solardeploy.modeling.config import ConfigError, read_text_file

#: the largest measured-data file read [bytes] (40 s at 1 kHz of 20 signals is about 10 MB)
MAX_DATA_BYTES = 64 << 20
#: how far outside the hinge's travel [stowed, deployed] a measured angle may lie, rad (noise, the
#: latch's overtravel); past it the column is refused (degrees read as radians, another hinge)
TRAVEL_SLACK = math.radians(20.0)
#: each signal's units and their factor to SI
UNITS = {
    "t": {"s": 1.0, "ms": 1e-3},
    "theta": {"rad": 1.0, "deg": math.pi / 180.0},
    "theta_dot": {"rad/s": 1.0, "deg/s": math.pi / 180.0},
}
#: the measured events and peaks (one value each), their units and factors to SI
SCALAR_UNITS = {
    "latch_time": {"s": 1.0, "ms": 1e-3},
    "peak_radial_load": {"N": 1.0, "kN": 1e3},
    "peak_axial_load": {"N": 1.0, "kN": 1e3},
    "peak_bending_moment": {"N m": 1.0, "N*m": 1.0, "kN m": 1e3},
}
SI_UNIT = {"t": "s", "theta": "rad", "theta_dot": "rad/s", "latch_time": "s", "peak_radial_load": "N",
           "peak_axial_load": "N", "peak_bending_moment": "N*m"}
_HEADER = re.compile(r"^\s*(?P<signal>[A-Za-z_]+)(?:\[(?P<index>\d+)\])?\s*\[(?P<unit>[^\]]*)\]\s*$")


@dataclass(frozen=True)
class MeasuredData:
    """The measured signals in SI units at their sample times."""

    source: str  #: the file, for messages and the report
    t: np.ndarray  #: s, increasing
    signals: dict[str, np.ndarray]  #: "theta[0]" -> rad (or rad/s for theta_dot), one per time
    units: dict[str, str]  #: the unit each column was given in ("t" and the scalars included)
    dropped_rows: int = 0  #: rows with a missing value dropped (``drop_nan``)
    #: the measured events and peaks: "latch_time[3]" -> s, "peak_radial_load[0]" -> N, ...
    scalars: dict[str, float] = field(default_factory=dict)

    @property
    def names(self) -> list[str]:
        return list(self.signals)

    @staticmethod
    def kind(name: str) -> tuple[str, int]:
        """("theta", 2) of "theta[2]"."""
        signal, _, rest = name.partition("[")
        return signal, int(rest.rstrip("]"))


def read_measured(path: str | Path, n_hinges: int, travel: Sequence[tuple[float, float]],
                  drop_nan: bool = False, option: str = "--data") -> MeasuredData:
    """The measured data of ``path`` (module docstring); ``travel``: each hinge's (stowed, deployed)
    angle in rad. ConfigError naming the option, the file, the column or row and what is allowed."""
    text = read_text_file(path, option, kind="CSV", limit=MAX_DATA_BYTES, role="a measured-data file")
    where = f"{option} = {str(path)!r}"
    rows = list(csv.reader(io.StringIO(text, newline="")))
    while rows and not any(cell.strip() for cell in rows[-1]):
        rows.pop()  # blank lines at the end
    if not rows:
        raise ConfigError(f"{where}: empty; the first row names the columns, e.g. 't [s],theta[0] [deg]'")
    names, factors, units = _columns(rows[0], n_hinges, where)
    table = np.empty((len(rows) - 1, len(names)))
    for r, row in enumerate(rows[1:], start=2):
        if len(row) != len(names):
            raise ConfigError(f"{where}: row {r} has {len(row)} fields; the header names {len(names)}")
        for c, cell in enumerate(row):
            table[r - 2, c] = _number(cell, where, r, names[c])
    is_scalar = [MeasuredData.kind(n)[0] in SCALAR_UNITS if n != "t" else False for n in names]
    scalars = {name: _scalar(table[:, c], where, name) * factors[c]
               for c, name in enumerate(names) if is_scalar[c]}
    keep = [c for c in range(len(names)) if not is_scalar[c]]
    names, factors = [names[c] for c in keep], [factors[c] for c in keep]
    values = table[:, keep]
    missing = ~np.isfinite(values)
    bad_rows = np.flatnonzero(missing.any(axis=1))
    if len(bad_rows) and not drop_nan:
        r = int(bad_rows[0])
        column = names[int(np.flatnonzero(missing[r])[0])]
        raise ConfigError(f"{where}: {len(bad_rows)} row(s) hold a missing value (the first: row {r + 2}, "
                          f"column {column!r}); fill them or pass --drop-nan to drop those rows (counted)")
    values = values[~missing.any(axis=1)] * np.array(factors)
    if len(values) < 2:
        raise ConfigError(f"{where}: {len(values)} complete row(s); a fit needs at least 2 samples")
    t = values[:, 0]
    if t[0] < 0.0:
        raise ConfigError(f"{where}: t starts at {t[0]!r} s; times are counted from the release (t >= 0)")
    steps = np.diff(t)
    if np.any(steps <= 0.0):
        i = int(np.flatnonzero(steps <= 0.0)[0])
        raise ConfigError(f"{where}: the times must increase: t = {t[i + 1]!r} s follows t = {t[i]!r} s "
                          f"(data row {i + 2} of the complete rows)")
    signals = {name: values[:, c] for c, name in enumerate(names) if c > 0}
    for name, series in signals.items():
        signal, k = MeasuredData.kind(name)
        if signal == "theta":
            low, high = sorted(travel[k])
            worst = float(series[np.argmax(np.maximum(low - series, series - high))])
            if worst < low - TRAVEL_SLACK or worst > high + TRAVEL_SLACK:
                raise ConfigError(
                    f"{where}: column {name!r} reaches {worst:.6g} rad ({math.degrees(worst):.6g} deg), "
                    f"outside "
                    f"hinge {k}'s travel [{low:.6g}, {high:.6g}] rad by more than "
                    f"{math.degrees(TRAVEL_SLACK):g} deg; check the unit in its header ([rad] or [deg])")
    for name, value in scalars.items():
        signal, k = MeasuredData.kind(name)
        if signal == "latch_time" and not (0.0 < value):
            raise ConfigError(f"{where}: column {name!r} is {value!r} s; a latch time is after the release "
                              "(t > 0)")
        if signal != "latch_time" and value < 0.0:
            raise ConfigError(f"{where}: column {name!r} is {value!r} {SI_UNIT[signal]}; a peak load is the "
                              "largest magnitude (>= 0)")
    return MeasuredData(str(path), t, signals, units, len(bad_rows), scalars)


def _scalar(column: np.ndarray, where: str, name: str) -> float:
    """The one value of a measured event's or peak's column; ConfigError if it has none or several."""
    given = np.flatnonzero(np.isfinite(column))
    if len(given) != 1:
        rows = ", ".join(str(int(i) + 2) for i in given[:4])
        rows = f" (rows {rows})" if rows else ""
        raise ConfigError(f"{where}: column {name!r} holds {len(given)} values{rows}; a measured event or peak "
                          "is given once, in one row, the column's other cells empty")
    return float(column[given[0]])


def _columns(header: Sequence[str], n_hinges: int, where: str) -> tuple[list[str], list[float], dict[str, str]]:
    """The columns' names, factors to SI and given units; ConfigError naming a bad header cell."""
    names: list[str] = []
    factors: list[float] = []
    units: dict[str, str] = {}
    for c, cell in enumerate(header):
        m = _HEADER.match(cell)
        if m is not None and m["index"] is None and m["unit"].strip().isdigit():
            m = None  # "theta[0]": an index with no unit after it
        if m is None:
            raise ConfigError(f"{where}: header column {c} is {cell!r}; each column is named 'name [unit]', "
                              "e.g. 't [s]', 'theta[0] [deg]', 'theta_dot[1] [rad/s]'")
        signal, index, unit = m["signal"], m["index"], " ".join(m["unit"].split())
        allowed_units = UNITS.get(signal) or SCALAR_UNITS.get(signal)
        if allowed_units is None or (signal == "t") != (index is None):
            raise ConfigError(f"{where}: header column {c} is {cell!r}: unknown signal; allowed t [s], "
                              f"theta[k] and theta_dot[k], and once each {', '.join(SCALAR_UNITS)}[k] "
                              f"with k from 0 to {n_hinges - 1} (hinges from 0)")
        name = signal if index is None else f"{signal}[{int(index)}]"
        if index is not None and int(index) >= n_hinges:
            raise ConfigError(f"{where}: column {name!r}: the model has {n_hinges} hinges, numbered 0 to "
                              f"{n_hinges - 1}")
        if unit not in allowed_units:
            raise ConfigError(f"{where}: column {name!r} is in {unit!r}; allowed units: "
                              f"{', '.join(allowed_units)}")
        if name in units:
            raise ConfigError(f"{where}: column {name!r} appears twice in the header (columns "
                              f"{names.index(name)} and {c})")
        names.append(name)
        factors.append(allowed_units[unit])
        units[name] = unit
    if not names or names[0] != "t":
        raise ConfigError(f"{where}: the first column must be the time, 't [s]' (found "
                          f"{names[0] if names else 'none'!r})")
    if not any(n.partition("[")[0] in UNITS for n in names[1:]):
        raise ConfigError(f"{where}: no measured time series beside the time; give theta[k] or theta_dot[k] "
                          "columns (latch times and peaks are fitted beside them)")
    return names, factors, units


def _number(cell: str, where: str, row: int, column: str) -> float:
    """A CSV cell as a float: empty or 'nan' is NaN (a missing value); ConfigError otherwise."""
    text = cell.strip()
    if text == "" or text.lower() == "nan":
        return math.nan
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f"{where}: row {row}, column {column!r}: {cell!r} is not a number") from None
    if math.isinf(value):
        raise ConfigError(f"{where}: row {row}, column {column!r}: {cell!r} is not finite")
    return value
