"""The simulation core's C interface is one table (codegen/core_api.py): the header declares its rows,
the C core defines exactly those calls, the manifest carries the table and the runtime binds it."""

from __future__ import annotations

import json
import re
from importlib import resources

from solardeploy.codegen.core_api import CORE_API, api_entry
from solardeploy.runtime.model_store import COMMITTED_TREE


def test_the_core_defines_exactly_the_tables_calls():
    folder = resources.files("solardeploy.codegen").joinpath("sim_core")
    defined = set()
    for item in folder.iterdir():
        if item.name.endswith(".c"):
            defined |= set(re.findall(r"^\w[\w *]*\bSD_API\((\w+)\)\(", item.read_text(encoding="utf-8"), re.M))
    assert defined == {c.name for c in CORE_API}


def test_the_header_declares_each_call_once_and_the_manifest_carries_the_table():
    manifest = json.loads((COMMITTED_TREE / "manifest.json").read_text(encoding="utf-8"))
    for name, entry in manifest["models"].items():
        header = (COMMITTED_TREE / name / f"{name}_sim.h").read_text(encoding="utf-8")
        for call in CORE_API:
            assert header.count(call.declaration(f"{name}_sim")) == 1, call.name
        assert entry["simulation"]["api"] == api_entry()
    create = next(c for c in api_entry() if c["name"] == "create")
    assert create["params"] == ["const double *", "const double *", "const SIM_options *", "SIM **", "char *",
                                "int"]
    assert next(c for c in api_entry() if c["name"] == "size")["params"] == []


def test_the_runtime_binds_every_call_of_the_table():
    from solardeploy.modeling.config import load_config
    from solardeploy.pipeline import ensure_model
    from solardeploy.runtime.native.simulation_library import simulation_library

    model = ensure_model(load_config())
    lib = simulation_library(model)
    for call in CORE_API:
        fn = lib.symbol(call.name)
        assert fn.argtypes is not None and len(fn.argtypes) == len(call.param_types()), call.name
