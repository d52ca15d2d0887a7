"""Figures (matplotlib, Agg backend): user units on the axes (kPa, ml/min, µm)."""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from ..core.units import convert
from .common import pyplot, save


def knot_curves_by_category(curves: Sequence, out: str | Path, title: str = "") -> Path:
    """Paper Fig. 6 (right column) style: Q-dp of knots, one panel per category."""
    plt = pyplot()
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
    return save(fig, out)


def curves(
    series: Mapping[str, tuple[np.ndarray, np.ndarray]],
    out: str | Path,
    title: str = "",
    styles: Mapping[str, dict] | None = None,
) -> Path:
    """Q-dp curves (SI in, user units on the axes) on one figure."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.0, 4.2), constrained_layout=True)
    for label, (dp, Q) in series.items():
        ax.plot(
            convert(np.asarray(dp), "kPa"),
            convert(np.asarray(Q), "ml/min"),
            label=label,
            **(styles or {}).get(label, {}),
        )
    ax.set_xlabel("Δp [kPa]")
    ax.set_ylabel("Q [ml/min]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    return save(fig, out)


_FIDELITY_CMAPS = {"lubrication": "Blues", "stokes": "Oranges", "navier-stokes": "Reds"}
_LEVEL_MARKERS = ("o", "s", "^", "D", "v", "P", "*")


def fidelity_curves(
    series: Sequence[Mapping], out: str | Path, reduced: Mapping | None = None, title: str = ""
) -> Path:
    """Q-dp of several fidelities/levels of one scene+knot and its reduced-model curve, on one axes.

    Parameters
    ----------
    series : sequence of mapping
        One per run: ``label``, ``fidelity``, ``level``, ``dp`` [Pa], ``Q`` [m^3/s] and optionally
        ``converged`` (bool per point). Converged points are joined by a line; points that did not
        converge are drawn as red-edged crosses (one legend entry "not converged").
    out : path
        PNG to write.
    reduced : mapping, optional
        ``dp`` [Pa], ``Q`` [m^3/s] (and ``label``) of the reduced model, drawn as a black dashed line.
    title : str
        Figure title.

    Axes are in kPa and ml/min.
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.6), constrained_layout=True)
    if reduced and len(reduced.get("dp", [])):
        order = np.argsort(np.asarray(reduced["dp"], float))
        ax.plot(
            convert(np.asarray(reduced["dp"], float)[order], "kPa"),
            convert(np.asarray(reduced["Q"], float)[order], "ml/min"),
            "k--",
            lw=1.4,
            marker=".",
            ms=4,
            label=reduced.get("label", "reduced model"),
            zorder=5,
        )
    per_fid: dict[str, list] = {}
    for s in series:
        per_fid.setdefault(s.get("fidelity", ""), []).append(s)
    any_failed = False
    for fid, group in per_fid.items():
        cmap = plt.get_cmap(_FIDELITY_CMAPS.get(fid, "Greens"))
        for j, s in enumerate(group):
            color = cmap(0.55 + 0.4 * (j / max(len(group) - 1, 1)) if len(group) > 1 else 0.75)
            dp = convert(np.asarray(s["dp"], float), "kPa")
            Q = convert(np.asarray(s["Q"], float), "ml/min")
            conv = np.asarray(s.get("converged", np.ones(len(dp), bool)), bool)
            order = np.argsort(dp)
            dp, Q, conv = dp[order], Q[order], conv[order]
            marker = _LEVEL_MARKERS[max(int(s.get("level", 0)), 0) % len(_LEVEL_MARKERS)]
            n_bad = int((~conv).sum())
            label = s.get("label", fid) + (f" ({n_bad} not converged)" if n_bad else "")
            ax.plot(dp[conv], Q[conv], marker=marker, ms=4.5, lw=1.6, color=color, label=label, zorder=3)
            if n_bad:
                any_failed = True
                ax.plot(dp[~conv], Q[~conv], ls="none", marker="X", ms=9, mfc=color, mec="red", mew=1.5, zorder=4)
    if any_failed:
        ax.plot([], [], ls="none", marker="X", ms=9, mfc="0.8", mec="red", mew=1.5, label="not converged")
    ax.set_xlabel("Δp [kPa]")
    ax.set_ylabel("Q [ml/min]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    if title:
        ax.set_title(title, fontsize=10)
    return save(fig, out)
