"""Helpers shared by the command modules: the commands' parsers (global options, help with an example),
scene arguments, option values with units, progress bars, output paths, clean JSON on stdout, tables."""

from __future__ import annotations

import argparse
import functools
import json
import math
import sys
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from ..core import units as U
from ..core.errors import InputError
from ..core.params import PressureSweep, check_value, field_meta
from ..results.writer import check_output_path

#: the range of an applied pressure, from the one definition: a scene's ``[pressure]`` values
PRESSURE_META = field_meta(PressureSweep, "max")
#: the range of a pressure amplitude (> 0, same upper bound)
POSITIVE_PRESSURE_META = {**PRESSURE_META, "ge": None, "gt": 0.0}


# ---- the commands' parsers -------------------------------------------------------------------------
@functools.lru_cache(maxsize=1)
def global_options() -> argparse.ArgumentParser:
    """The options every command takes anywhere on its line (before or after the command's name):
    ``-v`` / ``-vv`` and ``--no-progress``. As a parent of each command's parser (argparse copies a
    parent's options, so one parser serves all), with defaults that do not override what the
    top-level parser already read."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument(
        "-v", "--verbose", action="count", default=argparse.SUPPRESS, help="more log output on stderr (-vv: debug)"
    )
    p.add_argument("--no-progress", action="store_true", default=argparse.SUPPRESS, help="no progress bar on stderr")
    return p


def add_command(sub, name: str, *, help: str, description: str, examples: Sequence[str]) -> argparse.ArgumentParser:
    """A command's parser: ``help`` (one line, in ``fsi-knot --help``), ``description`` (its ``--help``)
    and ``examples`` (command lines, shown after the options), with the global options."""
    epilog = "example" + ("s" if len(examples) > 1 else "") + ":\n" + "\n".join(f"  {e}" for e in examples)
    return sub.add_parser(
        name,
        help=help,
        description=description,
        epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        parents=[global_options()],
    )


def add_scene_argument(p: argparse.ArgumentParser, *, required: bool, alias: bool, default: str = "") -> None:
    """The one way to name a scene: a positional ``SCENE`` (a TOML file or the name of a shipped scene,
    `fsi-knot scenes`), optional unless ``required``; with ``alias`` also ``--scene`` (the older
    spelling of the same argument). Read it back with `scene_argument`."""
    what = "scene: a TOML file or a shipped scene's name (`fsi-knot scenes`)"
    what += f"; default {default}" if default else ""
    p.add_argument("scene", metavar="SCENE", nargs=None if required and not alias else "?", help=what)
    if alias:
        p.add_argument("--scene", dest="scene_option", metavar="SCENE", help="the same as the positional SCENE")


def scene_argument(args) -> str | None:
    """The scene a command was given (positional ``SCENE`` or ``--scene``); `InputError` if both name
    different scenes."""
    pos, opt = getattr(args, "scene", None), getattr(args, "scene_option", None)
    if pos is not None and opt is not None and pos != opt:
        raise InputError(f"SCENE {pos!r} and --scene {opt!r}: name the scene once")
    return pos if pos is not None else opt


def progress_bar(args, total: int | None, desc: str, unit: str = "pt", root: bool = True):
    """A tqdm bar on stderr, or None: without ``--no-progress`` and ``--json``, on rank 0 (``root``) only."""
    if getattr(args, "no_progress", False) or getattr(args, "json", False) or not root:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, dynamic_ncols=True, file=sys.stderr)


def quantity_value(text: str, option: str, dim, meta: dict) -> float:
    """An option's value: an SI number or a quantity with units (``"1.4Hz"``, ``"2%"``) of dimension
    ``dim``, within ``meta`` (the field metadata of `check_value`). `InputError` naming ``option``."""
    text = str(text).strip()
    try:
        value = float(text)
    except ValueError:
        value = U.to_si(text, dim, option)
    check_value(option, value, {**meta, "dim": dim})
    return value


def quantity_type(option: str, dim, meta: dict) -> Callable[[str], float]:
    """The argparse ``type`` of a physical option (`quantity_value`); its errors name ``option``."""

    def parse(text: str) -> float:
        try:
            return quantity_value(text, option, dim, meta)
        except InputError as exc:  # argparse prefixes "argument <option>: "
            raise argparse.ArgumentTypeError(_without_head(str(exc), option)) from None

    parse.__name__ = U.dim_name(dim) if dim != U.DIMENSIONLESS else "number"
    return parse


def _without_head(msg: str, option: str) -> str:
    for head in (f"{option} = ", f"{option}: "):
        if msg.startswith(head):
            return msg[len(head) :]
    return msg


def pressure_value(text: str, option: str, positive: bool = False) -> float:
    """An option's pressure: an SI number or a quantity with units (``"10kPa"``), finite and in the range
    of a scene's ``[pressure]`` values (``> 0`` if ``positive``). `InputError` naming ``option``."""
    text = str(text).strip()
    try:
        value = float(text)
    except ValueError:
        value = U.to_si(text, U.PRESSURE, option)
    check_value(option, value, POSITIVE_PRESSURE_META if positive else PRESSURE_META)
    return value


def pressure_type(option: str, positive: bool = False) -> Callable[[str], float]:
    """The argparse ``type`` of a pressure option (`pressure_value`); its errors name ``option``."""

    def parse(text: str) -> float:
        try:
            return pressure_value(text, option, positive)
        except InputError as exc:  # argparse prefixes "argument <option>: "
            raise argparse.ArgumentTypeError(_without_head(str(exc), option)) from None

    parse.__name__ = "pressure"
    return parse


def plot_formats() -> set[str]:
    """File suffixes matplotlib writes (``png``, ``pdf``, ``svg``, ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return set(FigureCanvasBase.get_supported_filetypes())


def check_plot_path(path: str | Path, option: str = "--plot") -> Path:
    """Validate a figure file before any work: a suffix matplotlib writes, not a directory, in a directory
    that exists or can be created (an existing file is replaced). `InputError` naming ``option``."""
    p = Path(path)
    suffix = p.suffix.lower().lstrip(".")
    if suffix not in plot_formats():
        raise InputError(
            f"{option} {str(p)!r}: the file name needs a figure suffix, one of "
            + ", ".join(f".{s}" for s in sorted(plot_formats()))
        )
    return check_output_path(p, exists_ok=True, what=f"{option} file")


def _clean(obj: Any) -> Any:
    """Make ``obj`` strict JSON: numpy -> python, inf/nan -> null."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    return obj


def emit_json(obj: Any) -> None:
    """Print one JSON object (SI units) on stdout and nothing else."""
    json.dump(_clean(obj), sys.stdout, indent=1, allow_nan=False)
    sys.stdout.write("\n")


def table(headers: Sequence[str], rows: Iterable[Sequence[Any]], title: str | None = None) -> str:
    """A plain aligned text table."""
    rows = [[str(c) for c in r] for r in rows]
    widths = [max([len(h)] + [len(r[i]) for r in rows]) for i, h in enumerate(headers)]
    line = "  ".join(h.rjust(w) for h, w in zip(headers, widths))
    out = [title] if title else []
    out += [line, "-" * len(line)]
    out += ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in rows]
    return "\n".join(out)


def num(x: float | None, fmt: str = ".4g") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "inf" if x is not None and x > 0 else "-"
    return format(x, fmt)
