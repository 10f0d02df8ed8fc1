"""The ``solardeploy`` command line."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence


def _stage_printer(prefix: str = "  "):
    def report(stage: str, seconds: float) -> None:
        print(f"{prefix}{stage:<45s} {seconds:7.3f} s", file=sys.stderr, flush=True)
    return report


def _cmd_derive(args: argparse.Namespace) -> int:
    from modeling.config import load_config_for
    from modeling.model import derive, derive_cached

    cfg = load_config_for(args.config, args.panels, args.friction)
    n = cfg.hinge_count
    print(f"deriving {cfg.panel.count}-panel model ({n} hinges, friction law "
          f"{cfg.friction.law!r})", file=sys.stderr)
    t0 = time.perf_counter()
    if args.no_cache:
        model = derive(n, cfg.friction.law, _stage_printer())
    else:
        model = derive_cached(n, cfg.friction.law, _stage_printer())
    elapsed = time.perf_counter() - t0
    print(f"derived in {elapsed:.3f} s: {model.n_u} generalized speeds, "
          f"{len(model.definitions)} named intermediates, {len(model.params)} parameters")
    return 0


def _cmd_config(args: argparse.Namespace) -> int:
    from modeling.config import default_config_text, load_config

    if args.print_default:
        sys.stdout.write(default_config_text())
        return 0
    cfg = load_config(args.file)
    print(f"{args.file or 'default configuration'}: valid ({cfg.panel.count} panels, "
          f"friction law {cfg.friction.law!r})")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="solardeploy",
        description="Deployment dynamics of spacecraft solar arrays with stick-slip hinge friction.")
    sub = parser.add_subparsers(dest="command", required=True)

    d = sub.add_parser("derive", help="derive the symbolic equations of motion (cached)")
    d.add_argument("--config", help="TOML configuration read over the default")
    d.add_argument("--panels", type=int, help="number of panels N (overrides the configuration)")
    d.add_argument("--friction", help="friction law: stribeck | lugre")
    d.add_argument("--no-cache", action="store_true", help="derive from scratch")
    d.set_defaults(func=_cmd_derive)

    c = sub.add_parser("config", help="validate a configuration file or print the default")
    c.add_argument("file", nargs="?", help="TOML file (default: the shipped default)")
    c.add_argument("--print-default", action="store_true", help="print the default configuration")
    c.set_defaults(func=_cmd_config)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    from modeling.config import ConfigError

    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as exc:
        print(f"solardeploy: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
