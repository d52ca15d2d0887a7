"""Data shipped inside the package (read with `importlib.resources`, so a wheel install works).

- ``data/scenes/*.toml``: the paper's devices as scene files (``paper_conforming``, ...);
- ``data/tradeoff_summary.json``: the measured speed/accuracy ladder that ``fidelity = "auto"``
  reads (written by ``make tradeoff``);
- ``data/experiments.toml``: the values the paper quotes about its devices and knots
  (`fsi_knot.analysis.experiments` reads it; ``docs/experiments.md``).
"""

from __future__ import annotations

import json
import os
from importlib import resources
from pathlib import Path

from .errors import InputError

_DATA = "fsi_knot.data"


def _data():
    return resources.files(_DATA)


def shipped_scenes() -> list[str]:
    """Names of the shipped scenes (without ``.toml``), sorted."""
    return sorted(p.name[:-5] for p in _data().joinpath("scenes").iterdir() if p.name.endswith(".toml"))


def shipped_scene_text(name: str) -> str:
    """TOML text of the shipped scene ``name`` (``"paper_conforming"`` or ``"paper_conforming.toml"``)."""
    stem = name[:-5] if name.endswith(".toml") else name
    if stem not in shipped_scenes():
        raise InputError(
            f"scene {name!r}: no such file, and not a shipped scene (shipped: " f"{', '.join(shipped_scenes())})"
        )
    return _data().joinpath("scenes", f"{stem}.toml").read_text(encoding="utf-8")


def is_shipped_scene(name: str) -> bool:
    stem = name[:-5] if name.endswith(".toml") else name
    return "/" not in stem and stem in shipped_scenes()


def tradeoff_summary() -> dict:
    """The shipped trade-off summary ``{shape: {rung: {"error", "time"}}}`` ({} if absent)."""
    p = _data().joinpath("tradeoff_summary.json")
    return json.loads(p.read_text(encoding="utf-8")) if p.is_file() else {}


def flow_regimes() -> list:
    """The shipped flow regimes of the stored top-rung points (`fsi_knot.analysis.regimes`;
    [] if absent)."""
    p = _data().joinpath("flow_regimes.json")
    return json.loads(p.read_text(encoding="utf-8")) if p.is_file() else []


def experiments_text() -> str:
    """TOML text of the shipped ``experiments.toml`` (the paper's quoted values)."""
    return _data().joinpath("experiments.toml").read_text(encoding="utf-8")


def cache_dir(*parts: str) -> Path:
    """A directory for results that are expensive to compute and cheap to keep (created):
    ``$FSI_KNOT_CACHE`` or ``~/.cache/fsi-knot``, then ``parts``."""
    root = Path(os.environ.get("FSI_KNOT_CACHE") or Path.home() / ".cache" / "fsi-knot")
    path = root.joinpath(*parts)
    path.mkdir(parents=True, exist_ok=True)
    return path
