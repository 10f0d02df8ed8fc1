"""The import graph of the installed package: no circle in modeling (every import statement
counted: at the top, inside functions, and under ``if TYPE_CHECKING:``), no layer importing one
above it, and the command line's study commands going through the use-cases (runtime/studies)
alone."""

from __future__ import annotations

import ast
from pathlib import Path

import solardeploy

ROOT = Path(solardeploy.__file__).parent
#: each layer and the layers (and top modules) it must not import
FORBIDDEN = {
    "modeling": ("codegen", "runtime", "validation", "benchmarks", "cli", "pipeline", "generated"),
    "codegen": ("runtime", "validation", "benchmarks", "cli", "pipeline"),
    "runtime": ("codegen", "validation", "benchmarks", "cli", "pipeline"),
}


def _modules() -> dict[str, Path]:
    out = {}
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT).with_suffix("")
        if rel.parts[0] in ("generated", "tests") or path.name == "setup.py":
            continue
        parts = ["solardeploy", *rel.parts]
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _imports(path: Path, modules: dict[str, Path], within: ast.AST | None = None,
             annotations: bool = False) -> set[str]:
    """The solardeploy modules ``path`` (or the node ``within`` of it) imports, at the top or lazily
    in a function; imports under ``if TYPE_CHECKING:`` (annotations only) count with ``annotations``."""
    tree = within or ast.parse(path.read_text(encoding="utf-8"))
    skip = set() if annotations else {
        id(n) for node in ast.walk(tree) if isinstance(node, ast.If)
        and getattr(node.test, "id", None) == "TYPE_CHECKING" for b in node.body for n in ast.walk(b)}
    out = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("solardeploy"):
            for alias in node.names:
                name = f"{node.module}.{alias.name}"
                out.add(name if name in modules else node.module)
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("solardeploy")}
    return out


def test_modeling_has_no_circle():
    modules = _modules()
    graph = {m: {i for i in _imports(p, modules, annotations=True) if i.startswith("solardeploy.modeling.")}
             for m, p in modules.items() if m.startswith("solardeploy.modeling.")}
    done: set[str] = set()

    def visit(node: str, path: list[str]) -> None:
        assert node not in path, " -> ".join([*path[path.index(node):], node])
        if node in done:
            return
        for nxt in sorted(graph.get(node, ())):
            visit(nxt, [*path, node])
        done.add(node)

    for node in sorted(graph):
        visit(node, [])


def test_no_layer_imports_one_above_it():
    modules = _modules()
    bad = []
    for name, path in modules.items():
        layer = name.split(".")[1] if "." in name else ""
        for imported in _imports(path, modules):
            target = imported.split(".")[1] if imported.count(".") else ""
            if target in FORBIDDEN.get(layer, ()):
                bad.append(f"{name} imports {imported}")
    assert bad == []


def test_the_study_commands_go_through_the_use_cases():
    """simulate, montecarlo, report and tune parse into a request of runtime/studies and print its result:
    their handlers import nothing else of the package but the argument types and the model provider."""
    modules = _modules()
    cli = ast.parse((ROOT / "cli.py").read_text(encoding="utf-8"))
    allowed = {"solardeploy.modeling.config", "solardeploy.pipeline", "solardeploy.runtime.integrate",
               "solardeploy.runtime.montecarlo.cluster_security", "solardeploy.runtime.report.run_outputs"}
    handlers = {node.name: node for node in cli.body if isinstance(node, ast.FunctionDef)}
    for name in ("_cmd_simulate", "_cmd_montecarlo", "_cmd_report", "_cmd_tune"):
        used = _imports(ROOT / "cli.py", modules, handlers[name])
        studies = {m for m in used if m.startswith("solardeploy.runtime.studies")}
        assert studies, f"{name} does not call a use-case"
        assert used - studies <= allowed, f"{name} imports {sorted(used - studies - allowed)}"
    # generate and fmu: the use-cases of pipeline.py (they need codegen), generate also the list of
    # the reference configurations
    for name, extra in (("_cmd_generate", {"solardeploy.codegen.generate"}), ("_cmd_fmu", set())):
        used = _imports(ROOT / "cli.py", modules, handlers[name])
        assert "solardeploy.pipeline" in used and used <= {"solardeploy.pipeline", *extra}, (name, used)
    source = ast.get_source_segment((ROOT / "cli.py").read_text(encoding="utf-8"), handlers["_cmd_generate"])
    assert "GenerateRequest" in source and "FmuRequest" in ast.get_source_segment(
        (ROOT / "cli.py").read_text(encoding="utf-8"), handlers["_cmd_fmu"])


#: what each command's handler may import besides the use-cases (runtime/studies, pipeline.py's
#: generate and FMU, validation.validate, the bench): the argument types and printing helpers
HANDLER_HELPERS = {
    "solardeploy.modeling.config",  # the configuration the arguments name (load_config_for, ConfigError)
    "solardeploy.modeling.schema",  # config --describe
    "solardeploy.modeling.model",  # derive (the derivation is its use-case)
    "solardeploy.runtime.integrator_options",  # the integrator's arguments
    "solardeploy.runtime.integrate",  # IntegratorOptions, IntegrationError
    "solardeploy.runtime.report.run_outputs",  # the summary table printed
    "solardeploy.runtime.linear_model",  # the modes table printed
    "solardeploy.runtime.montecarlo.cluster_security",  # the TLS arguments
    "solardeploy.runtime.examples",  # the shipped examples (examples is that use-case)
    "solardeploy.codegen.generate",  # the reference configurations generate lists
}
USE_CASES = ("solardeploy.runtime.studies", "solardeploy.pipeline", "solardeploy.validation.validate",
             "solardeploy.benchmarks.bench")


def test_every_command_handler_imports_only_use_cases_and_argument_helpers():
    modules = _modules()
    cli = ast.parse((ROOT / "cli.py").read_text(encoding="utf-8"))
    handlers = [node for node in cli.body
                if isinstance(node, ast.FunctionDef) and node.name.startswith("_cmd_")]
    assert len(handlers) >= 13  # derive, generate, simulate, fmu, montecarlo, bench, tune, validate, ...
    for handler in handlers:
        used = _imports(ROOT / "cli.py", modules, handler)
        deep = {m for m in used if not m.startswith(USE_CASES) and m not in HANDLER_HELPERS}
        assert not deep, f"{handler.name} imports {sorted(deep)}"
    # and the module itself, at its top, only light tables (the help is built without the runtime)
    top = {f"{n.module}.{a.name}" if f"{n.module}.{a.name}" in modules else n.module
           for n in cli.body if isinstance(n, ast.ImportFrom) and (n.module or "").startswith("solardeploy")
           for a in n.names}
    assert top <= {"solardeploy.modeling.friction_laws", "solardeploy.modeling.name_tables"}, top


def _imports_sympy(path: Path) -> bool:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return any((isinstance(n, ast.Import) and any(a.name.split(".")[0] == "sympy" for a in n.names))
               or (isinstance(n, ast.ImportFrom) and (n.module or "").split(".")[0] == "sympy")
               for n in ast.walk(tree))


def test_the_runtime_never_reaches_sympy():
    """docs/layout.md: the runtime is numbers only. No runtime module reaches, through any chain of
    imports (lazy ones and annotation-only ones counted), a module that imports SymPy."""
    modules = _modules()
    graph = {m: _imports(p, modules, annotations=True) for m, p in modules.items()}
    symbolic = {m for m, p in modules.items() if _imports_sympy(p)}
    bad = []
    for start in sorted(m for m in modules if m.startswith("solardeploy.runtime")):
        seen, todo, parent = {start}, [start], {start: None}
        while todo:
            node = todo.pop()
            for nxt in sorted(graph.get(node, ())):
                if nxt in modules and nxt not in seen:
                    seen.add(nxt)
                    parent[nxt] = node
                    todo.append(nxt)
        for hit in sorted(seen & symbolic):
            chain = [hit]
            while parent[chain[-1]] is not None:
                chain.append(parent[chain[-1]])
            bad.append(" -> ".join(reversed(chain)))
    assert bad == []
