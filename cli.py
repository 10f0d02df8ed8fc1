"""The ``solardeploy`` command line."""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from tqdm import tqdm

from solardeploy.modeling.friction_laws import FRICTION_LAWS
from solardeploy.modeling.name_tables import (
    BENCH_SECTIONS,
    BUILT_IN_SCENARIOS,
    DEFAULT_SCENARIOS,
    ERROR_CONTROLS,
    INTEGRATOR_METHODS,
    TWO_WING_SCENARIOS,
)

SCENARIO_LIST = ", ".join(BUILT_IN_SCENARIOS.names)

# no tqdm monitor thread: `simulate` forks its output writers, and forking leaves other threads behind
tqdm.monitor_interval = 0

# OpenBLAS's idle worker threads spin and take cores from the C integrator's scenario threads;
# numpy's matrices here are tiny, so one BLAS thread loses nothing (set before numpy loads)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def _stage_printer(prefix: str = "  "):
    def report(stage: str, seconds: float) -> None:
        print(f"{prefix}{stage:<45s} {seconds:7.3f} s", file=sys.stderr, flush=True)
    return report


def _configuration(args: argparse.Namespace):
    """The configuration of a command's --config, --panels, --friction, --set and --wings."""
    from solardeploy.modeling.config import load_config_for

    return load_config_for(args.config, args.panels, args.friction, args.set, args.wings)


def _integrator_settings(args: argparse.Namespace):
    """The integrator options of a command's --rtol, --method and --step (atol is rtol * 1e-2)."""
    from solardeploy.runtime.integrator_options import IntegratorOptions

    options = IntegratorOptions(rtol=args.rtol, atol=args.rtol * 1e-2, method=args.method,
                                step=getattr(args, "step", 0.0),
                                error_control=getattr(args, "error_control", "all"))
    options.check()
    return options


def _cmd_derive(args: argparse.Namespace) -> int:
    from solardeploy.modeling.model import derive

    cfg = _configuration(args)
    n = cfg.hinge_count
    print(f"deriving {cfg.model_name}: {cfg.wings.count} x {cfg.panel.count}-panel wing(s) ({n} hinges, "
          f"friction law {cfg.friction.law!r})", file=sys.stderr)
    t0 = time.perf_counter()
    model = derive(cfg.model_spec, _stage_printer())
    elapsed = time.perf_counter() - t0
    print(f"derived in {elapsed:.3f} s: {model.n_u} generalized speeds, "
          f"{len(model.definitions)} named intermediates, {len(model.params)} parameters")
    return 0


def source_checkout(start: Path | None = None) -> Path | None:
    """The solardeploy source checkout holding ``start`` (default: the working directory), or None:
    the nearest folder upwards with a pyproject.toml naming the project and a generated/ tree."""
    import tomllib

    here = (start or Path.cwd()).resolve()
    for folder in (here, *here.parents):
        pyproject = folder / "pyproject.toml"
        if pyproject.is_file() and (folder / "generated").is_dir():
            try:
                name = tomllib.loads(pyproject.read_text()).get("project", {}).get("name")
            except (OSError, ValueError):
                continue
            if name == "solardeploy":
                return folder
    return None


def _generate_command(args: argparse.Namespace, out: Path) -> str:
    words = ["solardeploy generate"]
    for flag, value in (("--config", args.config), ("--panels", args.panels), ("--wings", args.wings),
                        ("--friction", args.friction)):
        if value is not None:
            words.append(f"{flag} {value}")
    words.append(f"--out {out}")
    return " ".join(words)


def _cmd_generate(args: argparse.Namespace) -> int:
    from solardeploy.codegen.generate import reference_configs
    from solardeploy.pipeline import GenerateRequest, generate_tree

    if args.out:
        out = Path(args.out)
    else:
        checkout = source_checkout()
        if checkout is None:
            raise ValueError("--out is required outside a solardeploy source checkout (inside one, "
                             "the default is its generated/ folder)")
        out = checkout / "generated"
    configs = [_configuration(args)] if args.friction else reference_configs(args.config, args.panels, args.set,
                                                                              args.wings)
    result = generate_tree(GenerateRequest(tuple(configs), out, check=args.check, compile=not args.no_compile),
                           _stage_printer())
    if args.check:
        if result.stale:
            print(f"solardeploy generate --check: {out} is stale; regenerate it with "
                  f"`{_generate_command(args, out)}`:", file=sys.stderr)
            for line in result.stale:
                print(f"  {line}", file=sys.stderr)
            return 1
        print(f"{out}: up to date ({result.files} files)")
        return 0
    if result.kept:
        print(f"solardeploy: kept {len(result.kept)} file(s) an earlier generation wrote that are no longer "
              f"produced, because they were edited since ({', '.join(result.kept[:5])}); remove them yourself "
              "if unwanted", file=sys.stderr)
    for name, worst in result.compiled.items():
        print(f"{name}: compiled C matches CasADi, max relative difference {worst:.1e}")
    print(f"generated {', '.join(result.models)} in {result.wall_s:.2f} s")
    return 0


def _output_progress():
    """(done, total) -> a progress line on stderr while the figures and files are written: a bar on
    a terminal, one line at the start and the end elsewhere."""
    state: dict = {}

    def show(done: int, total: int) -> None:
        from tqdm import tqdm

        if "bar" not in state:
            state["bar"] = tqdm(total=total, desc="writing figures and trajectories", unit="file",
                                file=sys.stderr, disable=None, leave=False, mininterval=0.1)
            if state["bar"].disable:
                print(f"solardeploy: writing {total} figures and trajectory files ...", file=sys.stderr,
                      flush=True)
        state["bar"].update(done - state["bar"].n)
        if done == total:
            state["bar"].close()

    return show


def _cmd_simulate(args: argparse.Namespace) -> int:
    from solardeploy.pipeline import ensure_model
    from solardeploy.runtime.report.run_outputs import summary_table
    from solardeploy.runtime.studies.simulate import SimulateRequest, simulate_into_folder

    cfg = _configuration(args)
    if args.flight:  # the flight prediction of a ground-test configuration (a fitted one, say)
        from solardeploy.modeling.config import flight_configuration

        ground = cfg
        cfg = flight_configuration(cfg)
        print(f"flight prediction of {args.config or 'the configuration'}: the bus free-floating"
              f"{' (it was clamped)' if ground.bus.fixed else ''}, no rig (gravity and supports removed); "
              "everything else as given")
    printed: list[str] = []

    def print_summary(name: str, title: str, summary) -> None:
        """Each scenario's summary as soon as it is integrated (the hinge names before the first)."""
        text = summary_table({name: summary}, {name: title})
        if printed:  # the hinge numbering line once
            text = text.split("\n", 1)[1]
        else:
            print(f"{cfg.model_name}: {cfg.structure.description}, friction law {cfg.friction.law!r}, "
                  f"{cfg.scenario.duration:g} s, {args.method} at rtol {args.rtol:g}")
        printed.append(name)
        print(text, flush=True)

    request = SimulateRequest(cfg, Path(args.out), tuple(args.scenario or ()),
                              _integrator_settings(args),
                              args.max_wall, not args.no_plots, args.command_line, ensure_model,
                              args.check_discretisation, on_summary=print_summary,
                              on_output=_output_progress(), flight_prediction=args.flight_prediction,
                              png=args.png)
    result = simulate_into_folder(request)
    out = result.folder
    if not printed:
        print(f"{result.model}: {result.structure.description}, friction law {cfg.friction.law!r}, "
              f"{cfg.scenario.duration:g} s, {args.method} at rtol {args.rtol:g}")
    for name, f in result.failures.items():
        print(f"== [{name}] FAILED at t = {f.t:.3f} s: {f.reason}; {f.diagnosis}")
    print(f"verdict: {result.verdict}")
    if result.discretisation is not None:
        print(f"discretisation: {result.discretisation['verdict']}")
    trajectories = f"{result.trajectories} trajector{'y' if result.trajectories == 1 else 'ies'}"
    together = "of the scenarios, side by side" if len(result.titles) > 1 else ""
    print(f"wrote {out / 'report.html'}, summary.json, {trajectories} (CSV + npz), {result.figures} plot"
          f"{'' if result.figures == 1 else 's'}, config.toml and run.json to {out}/ in "
          f"{result.wall_s:.2f} s (integration{' ' + together if together else ''}: "
          f"{result.integration_wall_s:.2f} s)")
    if result.failures:
        print(f"solardeploy: {len(result.failures)} of {len(result.titles)} scenarios failed: "
              f"{', '.join(result.failures)} (the others are written; {out / 'run.json'} says \"partial\")",
              file=sys.stderr)
        return EXIT_FAILED
    return 0


def _cmd_fmu(args: argparse.Namespace) -> int:
    from solardeploy.pipeline import FmuRequest, build_fmu

    cfg = _configuration(args)
    result = build_fmu(FmuRequest(cfg, Path(args.out or f"{cfg.model_name}.fmu"), native=args.native),
                       _stage_printer())
    kind = f"binary for this CPU ({' '.join(result.flags)})" if args.native else "portable linux64 binary"
    print(f"wrote {result.path} (FMI 2.0 Model Exchange and Co-Simulation, {kind} and sources) in "
          f"{result.wall_s:.1f} s")
    return 0


def _cmd_montecarlo(args: argparse.Namespace) -> int:
    from solardeploy.pipeline import ensure_model
    from solardeploy.runtime.montecarlo.cluster_security import TlsFiles
    from solardeploy.runtime.studies.montecarlo import MonteCarloRequest, run_study

    cfg = _configuration(args)
    result = run_study(MonteCarloRequest(
        cfg, Path(args.out), runs=args.runs, seed=args.seed, scenario=args.scenario,
        dispersions=Path(args.dispersions) if args.dispersions else None, scheduler=args.scheduler,
        tls=TlsFiles(args.tls_ca_file, args.tls_cert, args.tls_key), workers=args.workers,
        batch_size=args.batch_size, options=_integrator_settings(args),
        max_wall=args.max_wall, resume=args.resume, plots=not args.no_plots, command_line=args.command_line,
        model_provider=ensure_model))
    stats, out = result.statistics, result.folder
    p_all = stats["all_latched"]
    lo, hi = p_all["clopper_pearson"]
    completed, incomplete = stats["completed_runs"], stats["incomplete_runs"]
    latched = (f"all hinges latched in {p_all['count']} of {completed} completed runs (P = "
               f"{p_all['probability']:.4f}, {100 * p_all['confidence']:.0f}% CI [{lo:.4f}, {hi:.4f}])"
               if completed else "no run completed")
    print(f"verdict: {stats['verdict']}")
    print(f"{args.runs} runs in {result.wall_s:.1f} s: {latched}")
    dep = stats["outcomes"]["deployment_time"]
    if dep["count"]:
        print(f"deployment time [s]: P5 {dep['p5']:.3f}, P50 {dep['p50']:.3f}, P95 {dep['p95']:.3f}, "
              f"P99 {dep['p99']:.3f}")
    if cfg.wings.count > 1:  # the residual disturbance of a pair and how far the wings deploy apart
        for key, label in (("peak_attitude_xz", "peak attitude about x and z [deg]"),
                           ("final_attitude_xz", "final attitude about x and z [deg]"),
                           ("wing_deployment_spread", "wing-to-wing deployment spread [s]"),
                           *((f"deployment_time_wing{w + 1}", f"wing {w + 1} deployment time [s]")
                             for w in range(cfg.wings.count))):
            o = stats["outcomes"][key]
            if o["count"]:
                print(f"{label}: P5 {o['p5']:.4g}, P50 {o['p50']:.4g}, P95 {o['p95']:.4g}, P99 {o['p99']:.4g}")
    mot = stats["motorization"]
    print(f"motorization: the simulated ratio along the travel below {mot['required_ratio']:g} (the standard's "
          f"required ratio, margins.required_ratio) in {mot['runs_below_required']} runs")
    for reason, count in stats["failures_by_reason"].items():
        print(f"  {count} x {reason}")
    print(f"wrote runs.csv, statistics.json and figures to {out}/")
    if incomplete:
        print(f"solardeploy: {incomplete} of {args.runs} runs met their wall-clock budget "
              f"of {args.max_wall:g} s "
              "and are incomplete: they are left out of the probabilities (statistics.json: incomplete_runs); "
              f"rerun with a larger --max-wall and --resume to complete them", file=sys.stderr)
        return EXIT_FAILED
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from solardeploy.benchmarks.bench import run_bench

    sections = args.section or [s.name for s in BENCH_SECTIONS if s.in_default]
    out = Path(args.out)
    calls = args.calls or (100_000 if args.quick else 1_000_000)
    run_bench(out / "results.json", calls, not args.quick, sections)
    return 0


def _cmd_tune(args: argparse.Namespace) -> int:
    from solardeploy.pipeline import ensure_model
    from solardeploy.runtime.studies.tune import TuningRequest, tune_study

    cfg = _configuration(args)
    params = tuple(p.strip() for p in args.params.split(",")) if args.params else None
    r = tune_study(TuningRequest(cfg, Path(args.out), Path(args.tuning) if args.tuning else None, params,
                                 args.objective, args.method, args.max_iter, args.ftol, args.compare,
                                 model_provider=ensure_model))
    if r.kind == "compare":
        print("PD and fuzzy adaptive PD, each tuned under the same cost, re-simulated with the exact laws:")
        print(r.comparison)
        print(f"wrote {r.out} (both laws' tuned gains; use: solardeploy simulate --config {r.out})")
        return 0
    resimulated = "" if r.simulated_cost is None else \
        f"; re-simulated (DOPRI5, simulate's path): {r.simulated_cost:.6e}"
    print(f"cost {r.cost0:.6e} -> {r.cost:.6e} in {r.evaluations} evaluations, {r.wall_s:.1f} s{resimulated}")
    print(f"cost terms, {r.terms_where} (before -> after): " + ", ".join(
        f"{name} {r.terms0[name]:.4g} -> {r.terms[name]:.4g}" for name in r.terms))
    for name, v0, v in zip(r.params, r.gains0, r.gains, strict=True):
        print(f"  {name:<26s} {v0:12.6g} -> {v:12.6g}" + (f"   {r.flags[name]}" if name in r.flags else ""))
    if r.kind == "mechanism":
        m0, m1 = r.mechanism_metrics
        print("full simulations of the friction scenario with the fuzzy law (before -> after):")
        for key in m0:
            print(f"  {key:<34s} {_shown(m0[key])} -> {_shown(m1[key])}")
        print(f"wrote {r.out} (the whole configuration; use: solardeploy simulate --config {r.out})")
        return 0
    print("metrics from full simulations (before -> after):")
    for change in r.scenarios:
        a, b = change.before, change.after
        print(f"  {change.scenario}: peak {a[0]:.4f} -> {b[0]:.4f} deg, final {a[1]:.4f} -> {b[1]:.4f} deg, "
              f"settling(0.05 deg) {a[2]} -> {b[2]} s, int tau^2 {a[3]:.3f} -> {b[3]:.3f}, "
              f"int |tau.omega| {a[4]:.3e} -> {b[4]:.3e} J")
    print(f"wrote {args.out} (use: solardeploy simulate --config {args.out})")
    return 0


def _shown(value) -> str:
    if isinstance(value, list):
        return " ".join(_shown(v) for v in value)
    return "-" if value is None else f"{value:.4g}"


def _cmd_validate(args: argparse.Namespace) -> int:
    import importlib.util

    from solardeploy.pipeline import ensure_model

    needed = {"pinocchio": "pin", "mujoco": "mujoco"}
    missing = [module for module in needed if importlib.util.find_spec(module) is None]
    print("validate: compares the model with Pinocchio, MuJoCo and a Newton-Euler brute force; the first two "
          "are the PyPI packages pin and mujoco (pip install pin mujoco; the checkout's test extra, "
          "pip install '.[test]', brings them too)", file=sys.stderr)
    if missing:
        print(f"solardeploy validate: {', '.join(missing)} not installed (PyPI: "
              f"{', '.join(needed[m] for m in missing)}); install them with pip install "
              f"{' '.join(needed[m] for m in missing)} and run again (nothing was compared)", file=sys.stderr)
        return EXIT_FAILED
    from solardeploy.validation.validate import validate

    cfg = _configuration(args)
    ensure_model(cfg)
    rows = validate(cfg, Path(args.out))
    failed = 0
    for r in rows:
        if r.get("skipped"):  # a missing independent code is a failure: nothing was compared
            print(f"SKIP  {r['comparison']}: {r['skipped']} (counts as a failure: install the test extra)")
            failed += 1
            continue
        value = r.get("max_relative_difference", r.get("max_difference"))
        kind = "rel" if "max_relative_difference" in r else "abs"
        status = "PASS" if r["pass"] else "FAIL"
        failed += not r["pass"]
        print(f"{status}  {r['comparison']:<70s} {kind} {value:.3e}  (tolerance {r['tolerance']:.0e})")
    from solardeploy.validation.validate import FIGURES

    written = ["validate.json", *(f for f in FIGURES if (Path(args.out) / f).is_file())]
    print(f"wrote {', '.join(written)} to {Path(args.out)}/")
    return 1 if failed else 0


def _cmd_linearize(args: argparse.Namespace) -> int:
    from solardeploy.pipeline import ensure_model
    from solardeploy.runtime.linear_model import modes_table
    from solardeploy.runtime.studies.linearize import LinearizeRequest, linearize_into_folder

    result = linearize_into_folder(LinearizeRequest(_configuration(args), Path(args.out), args.at, args.free,
                                                    ["solardeploy", *sys.argv[1:]], ensure_model))
    lin = result.linear
    if not lin.inputs:  # the rig's modes (a clamped bus)
        print(f"{result.model} on its rig (clamped bus) at {args.at}, coordinates {', '.join(lin.outputs)} "
              f"(hinges numbered from 0; the others locked; hinge friction left out):")
        print(modes_table(lin))
        print(f"wrote {', '.join(p.name for p in result.written)} to {result.folder}/")
        return 0
    print(f"{result.model} locked at {args.at} (hinges numbered from 0): system mass {lin.mass:.3f} kg; "
          "inertia about the system CoM [kg m^2, bus axes]:")
    for row in lin.inertia:
        print("  " + "  ".join(f"{v:12.4f}" for v in row))
    print(modes_table(lin))
    print(f"wrote {', '.join(p.name for p in result.written)} to {result.folder}/ "
          f"(states {', '.join(lin.states)}; inputs {', '.join(lin.inputs)})")
    return 0


def _cmd_fit(args: argparse.Namespace) -> int:
    from solardeploy.pipeline import ensure_model
    from solardeploy.runtime.studies.fit import FitRequest, fit_into_folder

    params = tuple(p.strip() for p in args.params.split(",") if p.strip())
    result = fit_into_folder(FitRequest(_configuration(args), Path(args.data), params, Path(args.out),
                                        tuple(args.bounds), args.scenario, args.drop_nan, args.workers,
                                        args.max_iter, ["solardeploy", *sys.argv[1:]],
                                        model_provider=ensure_model, sigma=tuple(args.sigma)))
    outcome, stats = result.outcome, result.outcome.statistics
    print(f"{result.model}: {len(result.measured.t)} samples of {', '.join(result.measured.names)}; "
          f"{outcome.status}")
    print(f"{'parameter':<32} {'start':>14} {'fitted':>14} {'std. error':>11}")
    for par, v, e in zip(outcome.parameters, outcome.values, stats.standard_errors, strict=True):
        print(f"{par.name:<32} {par.start:>14.8g} {v:>14.8g} {e:>11.3g}  {par.unit}")
    names = [p.name for p in outcome.parameters]
    if len(names) > 1:
        print("correlation: " + "; ".join(f"{names[i]} / {names[j]} {stats.correlation[i, j]:+.3f}"
                                          for i in range(len(names)) for j in range(i + 1, len(names))))
    for weak in stats.weak_directions:
        print(f"warning: not identifiable from these data: a combination of {', '.join(weak['parameters'])} "
              f"(scaled singular value {weak['ratio']:.2g} of the largest)", file=sys.stderr)
    for j, (name, value) in enumerate(result.measured.scalars.items()):
        print(f"{name:<32} measured {value:.6g}, start {outcome.start_predicted.scalars[j]:.6g}, fitted "
              f"{outcome.predicted.scalars[j]:.6g} (SI)")
    weighted = "(in units of the given sigmas)" if args.sigma else "rad"
    print(f"residual RMS {stats.residual_rms:.4g} {weighted}; {outcome.evaluations.runs} model runs "
          f"({outcome.evaluations.jacobian_runs} for {outcome.evaluations.jacobians} Jacobians) in "
          f"{outcome.wall_time:.1f} s")
    print(f"wrote {', '.join(p.name for p in result.written)} to {result.folder}/ "
          f"(simulate --config {result.folder / 'fitted.toml'})")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from solardeploy.runtime.studies.report import rebuild_report

    result = rebuild_report(Path(args.folder), pdf=args.pdf)
    for key in ("command_line", "solardeploy_version", "model", "structure_hash",
                "generated_tree_manifest_sha256", "date_utc"):
        print(f"  {key:<32s} {result.provenance.get(key, '(not recorded)')}")
    print(f"  {'status':<32s} {result.record.get('status')}")
    print(f"wrote {result.path}" + (f" and {result.pdf}" if result.pdf else ""))
    return 0


def _cmd_animate(args: argparse.Namespace) -> int:
    from solardeploy.runtime.studies.animate import animate_run

    def progress(done: int, total: int) -> None:
        if done == total or done % 50 == 0:
            print(f"  frame {done}/{total}", file=sys.stderr, flush=True)

    result = animate_run(Path(args.folder), Path(args.out), args.scenario, args.fps, args.speed, progress)
    print(f"wrote {result.path}: {result.scenario}, {result.frames} frames, "
          f"{result.duration_s:g} s of deployment")
    return 0


def _cmd_examples(args: argparse.Namespace) -> int:
    from solardeploy.runtime.examples import EXAMPLE_FOLDERS, shipped_examples, write_examples

    written = write_examples(Path(args.out))
    total = len(shipped_examples())
    print(f"wrote {len(written)} of the {total} shipped examples to {args.out}/ ({total - len(written)} "
          "were there already):")
    for folder, what in EXAMPLE_FOLDERS.items():
        print(f"  {folder + '/':<10} {what}")
    return 0


def _cmd_config(args: argparse.Namespace) -> int:
    from solardeploy.modeling.config import load_config_for
    from solardeploy.modeling.schema import default_toml

    if args.print_default:
        sys.stdout.write(default_toml())
        return 0
    if args.describe:
        from solardeploy.modeling.schema import describe

        sys.stdout.write(describe())
        return 0
    cfg = load_config_for(args.file, args.panels, args.friction, args.set, args.wings)
    array = cfg.structure.description
    changed = [f"--{name} {value}" for name, value in (("panels", args.panels), ("wings", args.wings),
                                                       ("friction", args.friction)) if value is not None]
    changed += [f"--set {item}" for item in args.set]
    over = f" with {' '.join(changed)}" if changed else ""
    print(f"{args.file or 'default configuration'}{over}: valid ({array}, friction law {cfg.friction.law!r})")
    return 0


def _integrator_options(parser: argparse.ArgumentParser) -> None:
    """--rtol and --method, defaults from IntegratorOptions (atol is rtol * 1e-2)."""
    from solardeploy.runtime.integrator_options import IntegratorOptions

    default = IntegratorOptions()
    parser.add_argument("--rtol", type=float, default=default.rtol,
                        help="integrator relative tolerance; atol is 1e-2 times it (default: %(default)g)")
    parser.add_argument("--method", choices=INTEGRATOR_METHODS.names, default=default.method,
                        help="integration method: dopri5 (explicit), ros34pw2 (Rosenbrock-W, linearly "
                             "implicit), auto (DOPRI5, ROS34PW2 while stiff) (default: %(default)s); or at a "
                             "fixed --step, as a GNC simulator steps: rk4 (explicit) or frame (one L-stable "
                             "ROS34PW2 step per frame, substepped around the latch impacts)")
    parser.add_argument("--step", type=float, default=0.0, metavar="H",
                        help="the fixed step of --method rk4 or frame [s], e.g. 0.001")
    parser.add_argument("--error-control", choices=ERROR_CONTROLS.names, default=default.error_control,
                        help="the states the adaptive methods' error norm covers: all (default), or "
                             "positions: not the rates, as ADAMS' GSTIFF/I3 (with flexible panels about 4x "
                             "fewer steps, but peak loads off by up to 5 %%: docs/measured.md)")


def _structure_options(parser: argparse.ArgumentParser, config_help: str,
                       friction_help: str = "friction law") -> None:
    """--config, --panels and --friction: the configuration and its structure."""
    parser.add_argument("--config", help=config_help)
    parser.add_argument("--panels", type=int, help="number of panels N (the per-hinge defaults are "
                                                   "resized; a file's own arrays must fit)")
    parser.add_argument("--wings", type=int, help="number of wings (1 or 2; wing 2 the mirror image of wing 1 "
                                                  "where the file does not give its per-hinge lists)")
    parser.add_argument("--friction", choices=tuple(FRICTION_LAWS), help=friction_help)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="change one configuration value over the file, e.g. --set springs.k_drive=0.36 "
                             "or --set control.kp[0]=50 (repeatable; validated as the file is)")


#: one example per subcommand, shown at the end of its --help
EXAMPLES = {
    "derive": 'solardeploy derive --panels 5',
    "generate": 'solardeploy generate --friction lugre --out tree      # one model into tree/',
    "fmu": 'solardeploy fmu --config my.toml --out array.fmu',
    "simulate": 'solardeploy simulate --set springs.k_drive=0.36 --scenario friction friction_fuzzy --out run',
    "montecarlo": 'solardeploy montecarlo --runs 1000 --seed 1 --out mc',
    "bench": 'solardeploy bench --quick --section simulation',
    "tune": 'solardeploy tune --params control.kp[0],control.kd[0] --max-iter 5 --out tuned.toml',
    "validate": "solardeploy validate --out check     # needs: pip install pin mujoco",
    "report": 'solardeploy report run',
    "animate": 'solardeploy animate run --scenario friction --out deploy.gif',
    "examples": 'solardeploy examples --out ex && solardeploy simulate --config ex/arrays/ground_test.toml',
    "linearize": 'solardeploy linearize --at "angles=[1.5, 1.5, 3.0, 3.0]" --out lin',
    "config": 'solardeploy config my.toml',
    "fit": 'solardeploy fit --config ex/arrays/ground_rig.toml --data ex/ground/measured_deployment.csv '
           '--params friction.mu_static,springs.k_drive[1],rig.support.friction[2] --out fit',
}


def build_parser() -> argparse.ArgumentParser:
    from solardeploy import __version__

    parser = argparse.ArgumentParser(
        prog="solardeploy",
        description="Deployment dynamics of spacecraft solar arrays with stick-slip hinge friction.")
    parser.add_argument("--version", action="version", version=f"solardeploy {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    d = sub.add_parser("derive", help="derive the symbolic equations of motion (timed by stage)")
    _structure_options(d, "TOML configuration read over the default")
    d.add_argument("--no-cache", action="store_true",
                   help="accepted for old scripts: derivations are never cached on disk")
    d.set_defaults(func=_cmd_derive)

    g = sub.add_parser("generate", help="write CasADi functions and C for the models (generated/)")
    _structure_options(g, "TOML configuration read over the default", "one friction law (default: all)")
    g.add_argument("--out", help="output directory (default inside a source checkout: its generated/; "
                                 "required elsewhere)")
    g.add_argument("--no-compile", action="store_true", help="skip compiling and checking the C")
    g.add_argument("--check", action="store_true",
                   help="exit 1, naming the files, when the output directory is stale")
    g.set_defaults(func=_cmd_generate)

    f = sub.add_parser("fmu", help="write an FMI 2.0 FMU (Model Exchange + Co-Simulation) of the model")
    _structure_options(f, "TOML configuration read over the default (start values, parameters)")
    f.add_argument("--out", help="FMU file (default: <model>.fmu in the current folder)")
    f.add_argument("--native", action="store_true",
                   help="build the binary for this CPU with the runtime's flags (-march=native, fused "
                        "multiply-adds): faster and the same numbers as solardeploy simulate, but it may not "
                        "run on another machine (the archive's sources rebuild it anywhere)")
    f.set_defaults(func=_cmd_fmu)

    s = sub.add_parser("simulate", help="simulate the deployment scenarios, print a summary, plot")
    _structure_options(s, "TOML configuration read over the default")
    s.add_argument("--scenario", action="extend", nargs="+", metavar="NAME",
                   help=f"scenarios to run (one or more names): {SCENARIO_LIST} or one the "
                        f"configuration declares ([[scenario.extra]]) (default: "
                        f"{', '.join(DEFAULT_SCENARIOS)}, with two wings also {', '.join(TWO_WING_SCENARIOS)}, "
                        "and the configuration's own; with bus.fixed only those without control)")
    s.add_argument("--out", default="solardeploy-out", help="output directory (default: %(default)s)")
    _integrator_options(s)
    s.add_argument("--no-plots", action="store_true", help="skip the figures (SVG, in the report)")
    s.add_argument("--png", action="store_true",
                   help="also write each figure as a PNG file (matplotlib; for slides), beside its SVG")
    s.add_argument("--flight", action="store_true",
                   help="the flight prediction of a ground-test configuration (e.g. fit's fitted.toml): the "
                        "bus free-floating and the rig removed (no gravity, no supports), all else as given")
    s.add_argument("--flight-prediction", action=argparse.BooleanOptionalAction, default=None,
                   help="a clamped bus: also run the flight configuration's scenarios (the bus free, no rig, "
                        "no air) and show them beside the ground test's in the summary and the report "
                        "(default: on for a ground test, one with [rig] gravity or [air])")
    s.add_argument("--check-discretisation", nargs="?", type=float, const=5.0, default=None, metavar="PERCENT",
                   help="flexible panels: run every scenario again with twice panel.flex.joints and compare "
                        "the "
                        "peak loads, root bending moments, tip deflections and latch times; PERCENT is the "
                        "relative change you accept (default when given without a value: 5)")
    s.add_argument("--max-wall", type=float, default=120.0,
                   help="wall-clock budget of each scenario in seconds; a run past it stops and is "
                        "reported as failed (default: %(default)s)")
    s.set_defaults(func=_cmd_simulate)

    m = sub.add_parser("montecarlo", help="Monte Carlo deployment analysis with dispersed parameters (Dask)")
    _structure_options(m, "TOML configuration read over the default (the nominal)")
    m.add_argument("--dispersions", help="TOML file of [dispersions.\"name\"] tables (default: the shipped "
                                         "default_dispersions.toml)")
    m.add_argument("--scenario", default="friction", metavar="NAME",
                   help=f"scenario of every run: {SCENARIO_LIST} or one the configuration declares "
                        "([[scenario.extra]]) (default: %(default)s)")
    m.add_argument("--runs", type=int, default=200, help="number of runs (default: %(default)s)")
    m.add_argument("--seed", type=int, default=0, help="seed: run i draws from (seed, i) alone (default: 0)")
    m.add_argument("--scheduler", default="local",
                   help="local (a Dask LocalCluster on this machine's loopback interface) | serial | "
                        "tls://HOST:PORT (a Dask scheduler with TLS: give --tls-*) | tcp://HOST:PORT (plain "
                        "TCP: "
                        "only where no untrusted user can reach the port)")
    m.add_argument("--tls-ca-file", help="PEM file of the CA that signed the scheduler's and workers' "
                                         "certificates (default: Dask's distributed.comm.tls.ca-file)")
    m.add_argument("--tls-cert", help="PEM certificate of this client, signed by that CA (may hold the key "
                                      "too; default: Dask's distributed.comm.tls.client.cert)")
    m.add_argument("--tls-key", help="PEM private key of --tls-cert (default: Dask's "
                                     "distributed.comm.tls.client.key)")
    m.add_argument("--workers", type=int, help="worker processes of the local cluster (default: one per core)")
    m.add_argument("--batch-size", type=int, help="runs per task (default: about four tasks per worker)")
    _integrator_options(m)
    m.add_argument("--max-wall", type=float, default=120.0, help="wall-clock budget of one run, s")
    m.add_argument("--out", default="solardeploy-montecarlo", help="output folder (default: %(default)s)")
    m.add_argument("--resume", action="store_true", help="continue the interrupted sweep in --out")
    m.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    m.set_defaults(func=_cmd_montecarlo)

    b = sub.add_parser("bench", help="measure derivation, generation, C speed, simulation, tuning")
    b.add_argument("--out", default="solardeploy-bench",
                   help="output folder for results.json (default: %(default)s)")
    b.add_argument("--calls", type=int, help="C harness calls per function (default: 1000000, with --quick "
                                              "100000)")
    b.add_argument("--quick", action="store_true",
                   help="each section cut to a few seconds (fewer repeats and runs, no whole tuning run, scale "
                        "at 1 and 3 panels, no -O2 compile of the full model C): under a minute")
    b.add_argument("--section", action="append", choices=BENCH_SECTIONS.names,
                   help="run only these sections (repeatable)")
    b.set_defaults(func=_cmd_bench)

    t = sub.add_parser("tune", help="tune the fuzzy controller by gradients through the deployment")
    _structure_options(t, "TOML configuration read over the default")
    t.add_argument("--tuning", help="TOML file with a [tuning] section: params, bounds, weights, step")
    t.add_argument("--params", help="comma-separated parameters to tune, e.g. control.kp[0],control.kd[0]")
    t.add_argument("--method", default="lbfgs", choices=("lbfgs", "ipopt"),
                   help="optimiser: lbfgs (scipy L-BFGS-B) or ipopt (casadi.nlpsol) (default: %(default)s)")
    t.add_argument("--max-iter", type=int, default=15, help="optimiser iterations (default: %(default)s)")
    from solardeploy.runtime.tuning.spec import DEFAULT_FTOL  # light: no CasADi for --help

    t.add_argument("--ftol", type=float, default=DEFAULT_FTOL,
                   help="stop when an iteration lowers the cost by less than this, relative "
                        "(default: %(default)s)")
    t.add_argument("--objective", choices=("control", "mechanism"),
                   help="control (the law's gains; default) or mechanism: size any differentiable entries of "
                        "p (--params with bounds in --tuning) for small latch loads, a quick deployment and "
                        "the motorization margin")
    t.add_argument("--compare", action="store_true",
                   help="tune the plain PD law (its 6 gains) and the fuzzy adaptive PD (its base gains and "
                        "scales, or --params) under the same cost, bounds and budget, and compare them "
                        "re-simulated")
    t.add_argument("--out", default="tuned.toml", help="output TOML (default: %(default)s)")
    t.set_defaults(func=_cmd_tune)

    v = sub.add_parser("validate", help="compare the dynamics with independent codes: Pinocchio, MuJoCo "
                                         "and a brute-force Newton-Euler reference with friction")
    _structure_options(v, "TOML configuration read over the default")
    v.add_argument("--out", default="solardeploy-validate", help="output directory (default: %(default)s)")
    v.set_defaults(func=_cmd_validate)

    lz = sub.add_parser("linearize", help="a linear model (A, B, C, D) of the array with every hinge locked, "
                                          "for attitude-control design")
    _structure_options(lz, "TOML configuration read over the default")
    lz.add_argument("--at", default="deployed",
                    help="the hinge angles it is locked at: deployed (the default: a latched array) or "
                         "'angles=[a0, a1, ...]' in rad, one per hinge (an array held part-way)")
    lz.add_argument("--free", default="",
                    help="on the rig (bus.fixed = true): hinges left free with their springs, e.g. 1,2 "
                         "(numbered from 0; the others locked): the modes of a modal survey, with effective "
                         "masses")
    lz.add_argument("--out", default="solardeploy-linear", help="output directory (default: %(default)s)")
    lz.set_defaults(func=_cmd_linearize)

    ft = sub.add_parser("fit", help="fit entries of p to a ground test's measured hinge angles (least squares)")
    _structure_options(ft, "TOML configuration of the tested array (the start values), read over the default")
    ft.add_argument("--data", required=True,
                    help="measured CSV: a header 'name [unit]' per column: t [s], theta[k] [deg or rad], "
                         "theta_dot[k] [deg/s or rad/s] (any hinges, numbered from 0), on any increasing times")
    ft.add_argument("--params", required=True,
                    help="comma-separated entries of p to fit, e.g. friction.mu_static,springs.k_drive[1]")
    ft.add_argument("--bounds", action="append", default=[], metavar="NAME=LOWER:UPPER",
                    help="bounds of a fitted entry over the schema's (repeatable; a side may be empty)")
    ft.add_argument("--sigma", action="append", default=[], metavar="NAME=VALUE",
                    help="a measured column's standard deviation in its unit (repeatable); needed for every "
                         "column when latch_time[k] or peak loads are fitted, else 1 in SI unless given")
    ft.add_argument("--scenario", help="the scenario the test ran (default: the first with friction and no "
                                       "attitude control)")
    ft.add_argument("--drop-nan", action="store_true",
                    help="drop rows with a missing value (counted) instead of refusing the file")
    ft.add_argument("--workers", type=int, default=0,
                    help="parallel model runs for the Jacobian (default 0: one per core)")
    ft.add_argument("--max-iter", type=int, default=50, help="cost evaluations at most (default %(default)s)")
    ft.add_argument("--out", default="solardeploy-fit", help="output directory (default: %(default)s)")
    ft.set_defaults(func=_cmd_fit)

    r = sub.add_parser("report", help="rebuild report.html of a finished simulate or montecarlo folder")
    r.add_argument("folder", help="the output folder (its run.json, summary or statistics, config.toml, "
                                  "figures)")
    r.add_argument("--pdf", action="store_true", help="print it to report.pdf too (headless Chromium)")
    r.set_defaults(func=_cmd_report)

    a = sub.add_parser("animate", help="the deployment of a simulate folder as a GIF or MP4 (for slides)")
    a.add_argument("folder", help="a finished simulate output folder")
    a.add_argument("--out", required=True, help="FILE.gif (Pillow) or FILE.mp4 (needs ffmpeg)")
    a.add_argument("--scenario", help="the scenario to show (default: the first the folder holds)")
    a.add_argument("--fps", type=int, default=20, help="frames per second of the file (default 20)")
    a.add_argument("--speed", type=float, default=4.0,
                   help="seconds of deployment shown per second of the file (default 4)")
    a.set_defaults(func=_cmd_animate)

    e = sub.add_parser("examples", help="write the shipped example arrays, tuning files and scripts to a "
                                        "folder")
    e.add_argument("--out", required=True, help="the folder (created; existing files are kept, never replaced)")
    e.set_defaults(func=_cmd_examples)

    c = sub.add_parser("config", help="validate a configuration file, print the default or describe every key")
    c.add_argument("file", nargs="?", help="TOML file (default: the shipped default)")
    c.add_argument("--panels", type=int, help="number of panels N (as on every command)")
    c.add_argument("--wings", type=int, help="number of wings (1 or 2)")
    c.add_argument("--friction", choices=tuple(FRICTION_LAWS), help="friction law")
    c.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="change one configuration value over the file (repeatable), validated with it")
    c.add_argument("--print-default", action="store_true", help="print the default configuration")
    c.add_argument("--describe", action="store_true",
                   help="print every key with its shape, unit, default and meaning, and whether a change "
                        "needs a new model")
    c.set_defaults(func=_cmd_config)
    for action in sub._choices_actions:  # each subcommand's page: its one-line help, options, an example
        page = sub.choices[action.dest]
        page.description, page.epilog = action.help, f"example:\n  {EXAMPLES[action.dest]}"
        page.formatter_class = argparse.RawDescriptionHelpFormatter
    return parser


#: exit codes of every command
EXIT_OK = 0
EXIT_FAILED = 1  #: a scenario, comparison or section failed, or a model file is damaged (message says)
EXIT_BAD_INPUT = 2  #: bad configuration, option or folder (message names it)
EXIT_INTERRUPTED = 130  #: Ctrl-C


def main(argv: Sequence[str] | None = None) -> int:
    """The ``solardeploy`` command; returns the exit code (EXIT_*)."""
    from solardeploy.modeling.config import ConfigError

    args = build_parser().parse_args(argv)
    args.command_line = ["solardeploy", *(sys.argv[1:] if argv is None else argv)]
    try:
        return args.func(args)
    except (ConfigError, ValueError) as exc:
        print(f"solardeploy: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("solardeploy: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader went away (`solardeploy ... | head`): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # Python's flush at exit would fail on the closed pipe again
        return EXIT_FAILED
    except (RuntimeError, LookupError) as exc:
        if not _reported_failure(exc):
            raise
        print(f"solardeploy: error: {exc}", file=sys.stderr)
        return EXIT_FAILED


def _reported_failure(exc: BaseException) -> bool:
    """A failure whose message says what happened and what to do (no traceback needed)."""
    from solardeploy.runtime.folder_files import FileWriteError
    from solardeploy.runtime.integrate import IntegrationError
    from solardeploy.runtime.model_store import ModelFilesError, ModelNotGeneratedError
    from solardeploy.runtime.montecarlo.sweep import SweepInterruptedError
    from solardeploy.runtime.native.compiler import CompileError
    from solardeploy.runtime.report.pdf import PdfError
    from solardeploy.runtime.tuning.spec import TuningError

    return isinstance(exc, (ModelFilesError, ModelNotGeneratedError, CompileError, IntegrationError,
                            TuningError, SweepInterruptedError, FileWriteError, PdfError))
