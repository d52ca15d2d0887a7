"""Command line: ``fsi-knot COMMAND ...`` (also ``python -m fsi_knot``).

Each command lives in its own module with a ``register(subparsers)`` function; this module only
dispatches and turns known errors into one line on stderr and a non-zero exit status
(``docs/cli.md``, "Exit status"), argparse's own errors included.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import re
import sys

from ..core import __version__
from ..core.errors import InputError, MissingDependency, SolverError, missing

# module name -> commands it registers (imported lazily so `reduced` never touches dolfinx)
COMMAND_MODULES = ("scenes", "reduced", "membrane", "solve", "law", "compare", "study", "browse", "calibrate", "report")

EXIT_FAILED = 1
EXIT_INPUT = 2
EXIT_MISSING = 3


class Parser(argparse.ArgumentParser):
    """argparse with the contract's one-line errors: ``fsi-knot <command>: error: <message>``, status 2
    (no usage block: `--help` shows it). Subcommand parsers are of this class too."""

    commands: dict = {}  # the top-level parser: command name -> its parser

    def error(self, message: str):
        self.exit(EXIT_INPUT, f"{self.prog}: error: {' '.join(message.split())}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="fsi-knot",
        description=__doc__.splitlines()[0],
        epilog="-v and --no-progress may also follow the command; `fsi-knot COMMAND --help` shows its options "
        "and an example.",
    )
    parser.add_argument("--version", action="version", version=f"fsi-knot {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output on stderr (-vv: debug)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    parser.commands = sub.choices
    return parser


def _is_gmsh(exc: ImportError) -> bool:
    return exc.name == "gmsh" or (exc.name is None and "gmsh" in str(exc))


_NEGATIVE = re.compile(r"^-\.?\d")


def _abort_if_parallel() -> None:
    """An unexpected error on one rank of an MPI run: print it and abort every rank. The others
    would wait in a collective call for ever (a study whose rank 0 failed kept both ranks of
    ``mpirun -n 2`` busy for an hour); the points already stored are kept."""
    mpi = sys.modules.get("mpi4py.MPI")
    if mpi is None or mpi.COMM_WORLD.size == 1:
        return
    import traceback

    traceback.print_exc()
    sys.stderr.flush()
    mpi.COMM_WORLD.Abort(1)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    # negative quantities with units ("-10kPa") are values, not options: argparse only knows bare
    # negative numbers, so protect them with a leading space (value parsers strip it)
    argv = [" " + a if _NEGATIVE.match(a) else a for a in (sys.argv[1:] if argv is None else argv)]
    try:
        args, extra = parser.parse_known_args(argv)
        if extra:  # reported by the command's parser, so that the line names the command
            command = parser.commands.get(getattr(args, "command", None), parser)
            command.error(f"unrecognized arguments: {' '.join(a.strip() for a in extra)}")
    except SystemExit as exc:  # --help, --version, argparse errors: return the status, do not raise
        return exc.code if isinstance(exc.code, int) else EXIT_INPUT
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2),
        format="%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return EXIT_INPUT
    from tqdm.contrib.logging import logging_redirect_tqdm

    try:
        with logging_redirect_tqdm():  # log lines above the progress bars, not through them
            return int(args.func(args) or 0)
    except InputError as exc:
        print(f"fsi-knot {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except MissingDependency as exc:
        print(f"fsi-knot {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_MISSING
    except ImportError as exc:  # gmsh is imported where a mesh is made, not through fem.compat
        if not _is_gmsh(exc):
            raise
        print(f"fsi-knot {args.command}: error: {missing('gmsh (the mesher)', exc)}", file=sys.stderr)
        return EXIT_MISSING
    except SolverError as exc:  # a solve the command cannot go on without (what it stored is kept)
        _abort_if_parallel()
        print(f"fsi-knot {args.command}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_FAILED
    except BrokenPipeError:  # e.g. `fsi-knot knots 4 | head`
        sys.stderr.close()
        return 0
    except Exception:
        _abort_if_parallel()
        raise
