"""The `takeoff` command line: assembles the subcommands that live with each stage.

Each stage module exposes ``register(subparsers)``, which adds its subcommands with
``set_defaults(func=handler)``; a handler takes the parsed ``argparse.Namespace`` and returns an exit code.
Stage modules import their heavy dependencies inside the handlers, so ``takeoff --help`` stays fast and
``opensim`` (which bundles its own CasADi) is only loaded by the commands that need it.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys

# One BLAS thread: the per-frame solves and the muscle polynomials are small matrix products, for which OpenBLAS
# threads cost more than they give (measured 3-10x slower on a busy 2-core machine). Set before NumPy loads.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

# Stage CLI modules in pipeline order (the help text lists subcommands in this order), with the commands each
# provides: a command imports only its own stage, so `takeoff aero query` never loads SciPy's signal module,
# Pinocchio or CasADi.
STAGE_CLIS = {
    "calibration.cli": ("calibrate", "triangulate"),
    "takeoff.pose.cli": ("pose", "sync"),
    "takeoff.model.cli": ("model",),
    "takeoff.kinematics.cli": ("ik",),
    "takeoff.dynamics.cli": ("id",),
    "aero_db.cli": ("aero",),
    "takeoff.muscles.cli": ("so",),
    "takeoff.outputs.cli": ("log",),
    "takeoff.pipeline.cli": ("init", "process", "validate", "demo"),
}


def _modules_for(argv: list[str] | None) -> list[str]:
    """The stage modules to load for ``argv``: the one owning its command, or all (for help / unknown)."""
    words = [a for a in (argv if argv is not None else sys.argv[1:]) if not a.startswith("-")]
    if words:
        for module, commands in STAGE_CLIS.items():
            if words[0] in commands:
                return [module]
    return list(STAGE_CLIS)


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    from takeoff import __version__

    parser = argparse.ArgumentParser(
        prog="takeoff",
        description="Ski-jump take-off biomechanics from multi-camera video.",
    )
    parser.add_argument("--version", action="version", version=f"takeoff {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _modules_for(argv):
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:  # a stage not installed in this build
            if exc.name is not None and name.startswith(exc.name):
                continue
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from takeoff.errors import TakeoffError

    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except TakeoffError as exc:
        print(f"takeoff {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:     # a file the command could not read or write: one line, no traceback
        name = f"{exc.filename}: " if exc.filename is not None else ""
        print(f"takeoff {args.command}: error: {name}{(exc.strerror or str(exc)).lower()}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
