"""Figures (matplotlib, Agg backend): user units on the axes (kPa, ml/min, µm)."""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from .units import convert


def save(fig, out: str | Path) -> Path:
    """Write ``fig`` to ``out`` (PNG, 130 dpi; parent folders created) and close it."""
    import matplotlib.pyplot as plt
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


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
    return save(fig, out)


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
    return save(fig, out)


# ---- results browser (fsi_knot.browse) --------------------------------------------------------------
_FIDELITY_CMAPS = {"lubrication": "Blues", "stokes": "Oranges"}
_LEVEL_MARKERS = ("o", "s", "^", "D", "v", "P", "*")


def fidelity_curves(series: Sequence[Mapping], out: str | Path, reduced: Mapping | None = None,
                    title: str = "") -> Path:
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
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.6), constrained_layout=True)
    if reduced and len(reduced.get("dp", [])):
        order = np.argsort(np.asarray(reduced["dp"], float))
        ax.plot(convert(np.asarray(reduced["dp"], float)[order], "kPa"),
                convert(np.asarray(reduced["Q"], float)[order], "ml/min"), "k--", lw=1.4,
                marker=".", ms=4, label=reduced.get("label", "reduced model"), zorder=5)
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


def _levels(v: np.ndarray, n: int = 21) -> np.ndarray:
    """Contour levels spanning the data with a small margin (values at the extremes, e.g. a contact
    plateau at exactly the maximum, must not fall outside the top level and leave holes)."""
    v = v[np.isfinite(v)]
    lo, hi = (float(v.min()), float(v.max())) if v.size else (0.0, 1.0)
    pad = max((hi - lo) * 1e-6, abs(hi) * 1e-9, 1e-12) if hi > lo else max(abs(lo) * 1e-3, 1e-9)
    return np.linspace(lo - pad, hi + pad, n)


def _map_panel(fig, ax, tri, values, label: str, cmap: str, window):
    import matplotlib.colors as mcolors
    from matplotlib.ticker import MaxNLocator
    lev = _levels(values)
    norm = None
    big = max(abs(lev[0]), abs(lev[-1]))
    if lev[0] < -0.02 * big and lev[-1] > 0.02 * big:      # really both signs: diverging, centred on 0
        cmap = "RdBu_r"
        norm = mcolors.TwoSlopeNorm(vmin=lev[0], vcenter=0.0, vmax=lev[-1])
    if np.isfinite(values).all() and not np.ptp(values) > 0:
        ax.tripcolor(tri, values, cmap="Greys", vmin=-1, vmax=1, shading="flat", alpha=0.3)
        ax.text(0.5, 0.5, f"uniform: {values[0]:.4g} {label.split('[')[-1].rstrip(']')}", transform=ax.transAxes,
                ha="center", va="center")
    elif np.isfinite(values).all():
        cs = ax.tricontourf(tri, values, levels=lev, cmap=cmap, norm=norm)
        if np.ptp(values) > 0:
            ax.tricontour(tri, values, levels=lev[::4], colors="k", linewidths=0.3, alpha=0.5)
        cb = fig.colorbar(cs, ax=ax, label=label, shrink=0.85, format="%.4g")
        cb.locator = MaxNLocator(7)
        cb.update_ticks()
    else:
        ax.text(0.5, 0.5, "not stored", transform=ax.transAxes, ha="center", va="center")
    if window is not None:
        wl, wu = convert(window[0], "mm"), convert(window[1], "mm")
        ax.plot([-wl / 2, wl / 2, wl / 2, -wl / 2, -wl / 2], [-wu / 2, -wu / 2, wu / 2, wu / 2, -wu / 2],
                "k-", lw=1.4, label="window")
    x0, x1 = tri.x.min(), tri.x.max()
    z0, z1 = tri.y.min(), tri.y.max()
    if window is not None:
        x0, x1 = min(x0, -wl / 2), max(x1, wl / 2)
        z0, z1 = min(z0, -wu / 2), max(z1, wu / 2)
    pad = 0.04 * max(x1 - x0, z1 - z0)
    ax.set_xlim(x0 - pad, x1 + pad)
    ax.set_ylim(z0 - pad, z1 + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]  (upper channel flow →)")
    ax.set_ylabel("z [mm]  (lower channel flow →)")


def membrane_maps(points: np.ndarray, cells: np.ndarray, zeta: np.ndarray, q: np.ndarray, out: str | Path,
                  window: tuple[float, float] | None = None, title: str = "") -> Path:
    """Membrane deflection [µm] and transmural pressure [kPa] maps side by side (filled contours).

    Parameters
    ----------
    points : (n, 2) array
        Membrane P1 node coordinates (x, z) [m].
    cells : (m, 3) int array
        Triangles (node indices).
    zeta : (n,) array
        Deflection [m], positive into the lower channel.
    q : (n,) array
        Transmural load [Pa] (NaN if not stored).
    out : path
        PNG to write.
    window : (w_l, w_u), optional
        Window extent along x and z [m], outlined in black (default: the mesh bounding box).
    title : str
        Figure title.
    """
    import matplotlib.tri as mtri
    plt = _pyplot()
    pts = convert(np.asarray(points, float), "mm")
    tri = mtri.Triangulation(pts[:, 0], pts[:, 1], np.asarray(cells, int))
    z_um = convert(np.asarray(zeta, float), "µm")
    q_kpa = convert(np.asarray(q, float), "kPa")
    if window is None:
        ext = np.ptp(np.asarray(points, float), axis=0)
        window = (float(ext[0]), float(ext[1]))
    fig, axes = plt.subplots(1, 2, figsize=(10.5, 4.4), constrained_layout=True)
    _map_panel(fig, axes[0], tri, z_um, "ζ [µm]", "viridis", window)
    i = int(np.nanargmax(np.abs(z_um))) if np.isfinite(z_um).any() else None
    ztitle = "deflection ζ (+ = into lower channel)"
    if i is not None and z_um[i] != 0:
        axes[0].plot(pts[i, 0], pts[i, 1], "w+", ms=10, mew=2)
        ztitle += (f"\nmax |ζ| = {abs(z_um[i]):.4g} µm at x = {round(pts[i, 0], 3) + 0.0:.3f}, "
                   f"z = {round(pts[i, 1], 3) + 0.0:.3f} mm")
    axes[0].set_title(ztitle, fontsize=9)
    _map_panel(fig, axes[1], tri, q_kpa, "q [kPa]", "plasma", window)
    qtitle = "transmural pressure q (upper − lower)"
    if np.isfinite(q_kpa).any():
        qtitle += f"\n{np.nanmin(q_kpa):.4g} … {np.nanmax(q_kpa):.4g} kPa"
    axes[1].set_title(qtitle, fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    return save(fig, out)
