"""The shapes of the files solardeploy reads back (``run.json``, ``summary.json``,
``statistics.json``, ``sweep.json``, each line of ``runs.jsonl``), as JSON Schemas (checked by
fastjsonschema's compiled validators), and :func:`parse_json`, their one reader.

A file that is not JSON, or whose shape differs from its schema, is :class:`RecordShapeError`
(bad input: exit 2) naming the file and the key, never a traceback further on. The schemas
hold what the readers use (other keys are allowed: a newer writer may add some).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from solardeploy.modeling.results import SUMMARY_VALUES, SummaryValue
from solardeploy.runtime import strict_json


class RecordShapeError(ValueError):
    """A file read back is not JSON or not of its schema's shape (names the file and the key)."""


_NUMBER = {"type": "number"}
_INTEGER = {"type": "integer", "minimum": 0}
_NUMBER_OR_NULL = {"type": ["number", "null"]}
_NUMBERS = {"type": "array", "items": _NUMBER_OR_NULL}
_STRINGS = {"type": "array", "items": {"type": "string"}}
_SHA256 = {"type": "string", "pattern": "^[0-9a-f]{64}$"}

#: run.json: who owns the folder, the status, the files with their SHA-256, the failures
RUN_RECORD: dict[str, Any] = {
    "type": "object",
    "required": ["command", "status"],
    "properties": {
        "command": {"type": "string"},
        "status": {"type": "string"},
        "pid": {"type": "integer"},
        "files": {"type": "object", "additionalProperties": _SHA256},
        "failures": {"type": "object", "additionalProperties": {"type": "string"}},
        "provenance": {"type": "object"},
        "model": {"type": "string"},
        "scenarios": _STRINGS,
        "superseded": _STRINGS,
        "runs": _INTEGER,
        "incomplete_runs": _INTEGER,
    },
}

#: the objects of a summary's lists of objects, by key, as the readers use them (report, events.csv, 3-D view)
SUMMARY_OBJECTS: dict[str, dict[str, Any]] = {
    "events": {"type": "object", "required": ["t_s", "hinge", "event"],
               "properties": {"t_s": _NUMBER, "hinge": _INTEGER, "event": {"type": "string"},
                              "bodies": {"type": "string"}}},
    "latch_outcomes": {"type": "object", "required": ["hinge", "outcome"],
                       "properties": {"hinge": _INTEGER, "outcome": {"type": "string"},
                                      "bodies": {"type": "string"}, "engaged_s": _NUMBER_OR_NULL,
                                      "overloaded_s": _NUMBER_OR_NULL, "fell_back_s": _NUMBERS,
                                      "relatched_s": _NUMBERS}},
}
#: strict JSON's record of the non-finite values: a JSON Pointer -> what the null stands for
_NON_FINITE = {"type": "object", "propertyNames": {"pattern": "^/"},
               "additionalProperties": {"enum": ["Infinity", "-Infinity", "NaN"]}}
#: where a result was made (runtime/provenance.py), as the report shows it
_PROVENANCE = {"type": "object", "properties": {
    "machine": {"type": "object", "properties": {k: {"type": "string"}
                                                 for k in ("host", "system", "processor", "python")}},
    "command_line": {"type": "string"}, "date_utc": {"type": "string"},
    "solardeploy_version": {"type": "string"}}}


def _summary_value_schema(v: SummaryValue) -> dict[str, Any]:
    objects = {"type": "array", "items": SUMMARY_OBJECTS.get(v.key, {"type": "object"})}
    kind = {"number_or_null": _NUMBER_OR_NULL, "numbers": _NUMBERS, "integer": _INTEGER,
            "count": {"type": "integer", "minimum": 1}, "boolean": {"type": "boolean"},
            "string_or_null": {"type": ["string", "null"]}, "objects": objects}[v.kind]
    return {**kind, "minItems": 3, "maxItems": 3} if v.per == "axes" else kind


#: the per-hinge lists of a scenario's summary (as long as its ``hinges``)
SUMMARY_HINGE_LISTS = tuple(v.key for v in SUMMARY_VALUES if v.per == "hinges")

#: a scenario's summary: the results table's RunSummary (modeling/results.py), value by value
_SCENARIO_SUMMARY: dict[str, Any] = {
    "type": "object",
    "required": [v.key for v in SUMMARY_VALUES if v.required],
    "properties": {v.key: _summary_value_schema(v) for v in SUMMARY_VALUES},
}

#: summary.json: one summary per scenario, the run's settings and provenance
SUMMARY: dict[str, Any] = {
    "type": "object",
    "required": ["scenarios"],
    "properties": {
        "scenarios": {"type": "object", "additionalProperties": _SCENARIO_SUMMARY},
        "model": {"type": "string"},
        "rtol": _NUMBER,
        "method": {"type": "string"},
        "provenance": _PROVENANCE,
        "failed": {"type": "object", "additionalProperties": {"type": "object"}},
        "status": {"type": "string"},
        "non_finite": _NON_FINITE,
        # simulate --check-discretisation (runtime/discretisation.py)
        "discretisation": {"type": "object", "required": ["verdict", "rows"], "properties": {
            "verdict": {"type": "string"}, "joints": _INTEGER,
            "rows": {"type": "array", "items": {
                "type": "object",
                "required": ["scenario", "output", "unit", "at_m", "at_2m", "relative_change"],
                "properties": {"scenario": {"type": "string"}, "output": {"type": "string"},
                               "unit": {"type": "string"}, "at_m": _NUMBER_OR_NULL, "at_2m": _NUMBER_OR_NULL,
                               "relative_change": _NUMBER_OR_NULL}}}}},
        # a ground test's flight prediction (runtime/flight_prediction.py)
        "flight_prediction": {"type": "object", "required": ["model", "changes", "titles", "scenarios"],
                              "properties": {
                                  "model": {"type": "string"}, "changes": {"type": "string"},
                                  "titles": {"type": "object", "additionalProperties": {"type": "string"}},
                                  "order": {"type": "array", "items": {"type": "string"}},
                                  "scenarios": {"type": "object", "additionalProperties": _SCENARIO_SUMMARY},
                                  "failed": {"type": "object", "additionalProperties": {
                                      "type": "object", "required": ["reason", "t_s"],
                                      "properties": {"reason": {"type": "string"}, "t_s": _NUMBER}}}}},
    },
}

_OUTCOME = {"type": "object", "required": ["count"],
            "properties": {"count": _INTEGER,
                           **{k: _NUMBER_OR_NULL for k in ("mean", "std", "p1", "p5", "p50", "p95", "p99")}}}

#: statistics.json of a Monte Carlo sweep (what the report shows)
STATISTICS: dict[str, Any] = {
    "type": "object",
    "required": ["runs", "all_latched", "motorization", "outcomes", "failures_by_reason"],
    "properties": {
        "runs": _INTEGER,
        "completed_runs": _INTEGER,
        "incomplete_runs": _INTEGER,
        "all_latched": {"type": "object", "required": ["count", "probability", "confidence", "clopper_pearson"],
                        "properties": {"count": _INTEGER, "probability": _NUMBER_OR_NULL, "confidence": _NUMBER,
                                       "clopper_pearson": {**_NUMBERS, "minItems": 2, "maxItems": 2}}},
        "motorization": {"type": "object", "required": ["runs_below_required", "required_ratio"],
                         "properties": {"runs_below_required": _INTEGER, "required_ratio": _NUMBER}},
        "outcomes": {"type": "object", "additionalProperties": _OUTCOME},
        "failures_by_reason": {"type": "object", "additionalProperties": _INTEGER},
    },
}

#: sweep.json: what defines a sweep (the records carry its digest)
SWEEP_DEFINITION: dict[str, Any] = {
    "type": "object",
    "required": ["definition_sha256", "runs", "config", "dispersions", "scenario", "options", "seed"],
    "properties": {
        "definition_sha256": _SHA256,
        "runs": {"type": "integer", "minimum": 1},
        "config": {"type": "object"},
        "dispersions": {"type": "array", "items": {"type": "object"}},
        "scenario": {"type": "string"},
        "options": {"type": "object"},
        "seed": _INTEGER,
    },
}


_OUTCOME_VALUE = {"type": ["number", "null", "array"], "items": _NUMBER_OR_NULL}

#: one line of runs.jsonl: a run's record (its samples, outcomes, margin curves)
SWEEP_RECORD: dict[str, Any] = {
    "type": "object",
    "required": ["run", "sweep", "status", "samples"],
    "properties": {
        "run": _INTEGER,
        "sweep": {"type": "string"},
        "status": {"type": "string"},
        "reason": {"type": "string"},
        "samples": {"type": "object", "additionalProperties": _NUMBER_OR_NULL},
        "outcomes": {"type": "object", "additionalProperties": _OUTCOME_VALUE},
        "margin_curves": {"type": "array", "items": _NUMBERS},
        "wall_time_s": _NUMBER_OR_NULL,
        "non_finite": _NON_FINITE,
    },
}


@cache
def _validator(schema_id: int) -> Any:
    import fastjsonschema

    return fastjsonschema.compile(_SCHEMAS[schema_id])


_SCHEMAS = {id(s): s for s in (RUN_RECORD, SUMMARY, STATISTICS, SWEEP_DEFINITION, SWEEP_RECORD)}


def shape_problem(document: Any, schema: Mapping[str, Any]) -> str | None:
    """Where and how ``document`` departs from ``schema`` ("key 'a/b': must be ..."), or None
    (fastjsonschema's compiled validator: some 30 us a Monte Carlo record)."""
    import fastjsonschema

    try:
        _validator(id(schema))(document)
    except fastjsonschema.JsonSchemaValueException as exc:
        where = "/".join(str(p) for p in (exc.path or [])[1:])
        message = exc.message
        if exc.name and message.startswith(exc.name):
            message = message[len(exc.name):].strip()
        message = message if len(message) <= 200 else message[:200] + "..."
        return f"{'key ' + repr(where) if where else 'the top level'}: {message}"
    return None


def check_shape(path: Path, document: Any, schema: Mapping[str, Any]) -> None:
    """RecordShapeError naming ``path`` and the key where ``document`` departs from ``schema``."""
    problem = shape_problem(document, schema)
    if problem is not None:
        raise RecordShapeError(f"{path}: {problem}")


def parse_json(path: Path, data: bytes, schema: Mapping[str, Any]) -> dict[str, Any]:
    """The document of the file ``path`` (its bytes ``data``), checked against ``schema``, its
    non-finite values restored (:mod:`.strict_json`)."""
    try:
        document = json.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise RecordShapeError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise RecordShapeError(f"{path}: not valid JSON (at line {exc.lineno}, column {exc.colno})") from None
    except RecursionError:
        raise RecordShapeError(f"{path}: arrays or objects nested too deep to read (a record nests a few "
                               "levels)") from None
    check_shape(path, document, schema)
    if schema is SUMMARY:
        for name, scenario in document["scenarios"].items():
            n = scenario["hinges"]
            for key in SUMMARY_HINGE_LISTS:
                if key in scenario and len(scenario[key]) not in (0, n):
                    raise RecordShapeError(f"{path}: key 'scenarios/{name}/{key}': holds {len(scenario[key])} "
                                           f"values for {n} hinges")
    return strict_json.restore(document)


def read_trajectory(path: Path, data: bytes) -> tuple[list[str], np.ndarray]:
    """The column names and the (samples x columns) float table of a trajectory's npz (its bytes
    ``data``), read without unpickling; RecordShapeError naming ``path`` when it is not an npz,
    holds objects, lacks ``columns`` or ``data`` or their shapes disagree."""
    import io
    import zipfile

    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as table:
            missing = sorted({"columns", "data"} - set(table.files))
            if missing:
                raise RecordShapeError(f"{path}: holds no {' and no '.join(missing)} (a trajectory holds both)")
            columns, values = table["columns"], table["data"]
    except RecordShapeError:
        raise
    except ValueError as exc:  # object arrays, pickled data: never unpickled
        raise RecordShapeError(f"{path}: not a trajectory solardeploy wrote (it holds Python objects, which "
                               f"are never loaded: {str(exc)[:80]})") from None
    except (OSError, EOFError, zipfile.BadZipFile) as exc:
        raise RecordShapeError(f"{path}: not an npz archive ({str(exc)[:80]})") from None
    if (columns.ndim != 1 or columns.dtype.kind != "U" or values.ndim != 2 or values.dtype.kind != "f"
            or values.shape[1] != columns.size):
        raise RecordShapeError(f"{path}: columns {columns.dtype}{list(columns.shape)} and data "
                               f"{values.dtype}{list(values.shape)} are not a trajectory's (names and a float "
                               "table of as many columns)")
    return [str(c) for c in columns], values
