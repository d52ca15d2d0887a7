"""Figures (matplotlib, Agg backend): user units on the axes (kPa, ml/min, µm)."""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from .units import convert


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def knot_curves_by_category(curves: Sequence, out: str | Path, title: str = "") -> Path:
    """Paper Fig. 6 (right column) style: Q-dp of knots, one panel per category."""
    plt = _pyplot()
    cats = ("serial", "nested", "mixed")
    fig, axes = plt.subplots(len(cats), 1, figsize=(5.0, 9.0), sharex=True, constrained_layout=True)
    for ax, cat in zip(axes, cats):
        for c in (c for c in curves if c.category == cat):
            ax.plot(convert(c.dp, "kPa"), convert(c.Q, "ml/min"), label=c.knot)
        ax.set_ylabel("Q [ml/min]")
        ax.set_title(f"{cat} (reduced model)", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, ncol=2)
        ax.set_ylim(bottom=0)
    axes[-1].set_xlabel("Δp [kPa]")
    if title:
        fig.suptitle(title, fontsize=10)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


def curves(series: Mapping[str, tuple[np.ndarray, np.ndarray]], out: str | Path, title: str = "",
           styles: Mapping[str, dict] | None = None) -> Path:
    """Q-dp curves (SI in, user units on the axes) on one figure."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.0, 4.2), constrained_layout=True)
    for label, (dp, Q) in series.items():
        ax.plot(convert(np.asarray(dp), "kPa"), convert(np.asarray(Q), "ml/min"), label=label,
                **(styles or {}).get(label, {}))
    ax.set_xlabel("Δp [kPa]")
    ax.set_ylabel("Q [ml/min]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out
