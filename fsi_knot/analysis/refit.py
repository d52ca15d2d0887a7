"""Refit the constants `auto` and the validity checks rely on from stored runs, with an uncertainty.

* the effect laws of `fsi_knot.analysis.validity` (`INERTIA_LAW`, `FINITE_STRAIN_LAW`,
  `WALLS_LAW`): each from the runs of its study (`make inertia`, `make membrane-law`, `make walls`),
  pairing the run without the correction and the run with it at equal pressure;
* the per-level factors of the quick estimate and the cost factors of the composed rungs
  (`fsi_knot.analysis.fidelity`): ratios of wall times and of level differences from a trade-off
  ladder and from those studies.

A shipped constant has *drifted* when it leaves the refit's 95 % confidence band (Student's t on
the fit's residuals); `tests/analysis/test_effect_laws.py` checks the shipped ones against the
runs kept in ``archive/`` (archive/README.md).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np
from scipy import stats

from ..results.reader import iter_run_groups, open_results
from ..results.runs import attr, converged_of, dataset, n_done_of, run_scene
from .validity import FIT_WINDOW, EffectLaw, reduced_reynolds, wall_numbers

#: which runs a correction's law pairs: (how the runs differ, the one without, the one with)
CORRECTIONS = {
    "inertia": ("fidelity", "stokes", "navier-stokes"),
    "finite_strain": ("membrane.model", "fvk", "neo-hookean"),
    "walls": ("walls.model", "rigid", "compliant"),
}
#: the confidence level of a refit's band
CONFIDENCE = 0.95


@dataclass
class _Run:
    key: tuple  # what a pair shares
    variant: str  # the value of the field the pair differs in
    shape: str
    scene: object
    dp: np.ndarray
    Q: np.ndarray
    time: np.ndarray
    slope: np.ndarray
    reynolds: np.ndarray


def _runs(paths: Iterable[str | Path], correction: str) -> list[_Run]:
    field, *_ = CORRECTIONS[correction]
    out = []
    for path in paths:
        with open_results(path) as f:
            for g in iter_run_groups(f):
                n = n_done_of(g)
                sc = run_scene(g)
                fidelity, level = str(attr(g, "fidelity")), int(attr(g, "level", -1))
                scene_id, knot = g.name.strip("/").split("/")[1:3]
                if field == "fidelity":
                    variant, key = fidelity, (scene_id, knot, level)
                else:  # the grid key of a study: scene ids "<scene>__<field>=<value>"
                    variant = sc.device.membrane.model if field == "membrane.model" else sc.device.walls.model
                    key = (re.sub(rf"__{re.escape(field)}=[^_/]+", "", scene_id), knot, fidelity, level)
                conv = converged_of(g, n)
                Q = np.where(conv, dataset(g, "Q", n), np.nan)
                opt = lambda name: dataset(g, name, n) if name in g else np.full(n, np.nan)  # noqa: E731
                out.append(
                    _Run(
                        key,
                        variant,
                        sc.device.lower.shape,
                        sc,
                        dataset(g, "dp", n),
                        Q,
                        dataset(g, "wall_time", n),
                        opt("max_slope"),
                        opt("reynolds"),
                    )
                )
    return out


def _pairs(paths, correction):
    """(run without, run with, indices without, indices with) at the pressures both have, dp != 0."""
    _, off, on = CORRECTIONS[correction]
    runs = _runs(paths, correction)
    for a in runs:
        if a.variant != off:
            continue
        for b in runs:
            if b.variant == on and b.key == a.key:
                dp, ia, ib = np.intersect1d(a.dp, b.dp, return_indices=True)
                keep = dp != 0
                yield a, b, ia[keep], ib[keep]


@dataclass(frozen=True)
class Pair:
    """One pressure of a correction's study: the run without the correction and the run with it,
    same scene, knot, rung and level (SI; ``Q_off``, ``Q_on`` NaN where that point failed)."""

    shape: str  # the lower channel's section
    fidelity: str  # the rung without the correction
    level: int
    dp: float  # Pa
    Q_off: float  # m^3/s
    Q_on: float
    abscissa: float  # the law's abscissa at the point without the correction (`effect_points`)
    time_off: float  # s, wall time of the point
    time_on: float

    @property
    def effect(self) -> float:
        """``Q_on / Q_off - 1`` (NaN where either point failed)."""
        return self.Q_on / self.Q_off - 1


def pairs(paths, correction: str) -> list[Pair]:
    """Every `Pair` of a correction's study files ``paths`` at the pressures both runs have
    (``dp != 0``), in storage order."""
    out = []
    for a, b, ia, ib in _pairs(paths, correction):
        if correction == "inertia":
            x = [r if math.isfinite(r) else reduced_reynolds(a.scene, q) for r, q in zip(a.reynolds[ia], a.Q[ia])]
        elif correction == "finite_strain":
            x = list(a.slope[ia])
        else:
            x = [wall_numbers(a.scene, p)["lower"][1] for p in a.dp[ia]]
        fidelity, level = (a.variant, a.key[2]) if correction == "inertia" else (a.key[2], a.key[3])
        for i, j, xi in zip(ia, ib, x):
            out.append(
                Pair(
                    a.shape,
                    str(fidelity),
                    int(level),
                    float(a.dp[i]),
                    float(a.Q[i]),
                    float(b.Q[j]),
                    float(xi),
                    float(a.time[i]),
                    float(b.time[j]),
                )
            )
    return out


def effect_points(paths, correction: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{section shape: (abscissas, effects ``Q_with / Q_without - 1``)} of the correction's pairs
    in the study files ``paths`` (NaN where either point failed), on the law's abscissa: the
    coupled Stokes point's stored ``reynolds`` (inertia; recomputed from its Q where not stored),
    the coupled FvK point's ``max_slope`` (finite strain), the lower channel's wall number at the
    applied pressure (walls)."""
    out: dict = {}
    for pair in pairs(paths, correction):
        xs, ds = out.setdefault(pair.shape, ([], []))
        xs.append(pair.abscissa)
        ds.append(pair.effect)
    return {s: (np.array(x, dtype=float), np.array(d, dtype=float)) for s, (x, d) in out.items()}


@dataclass(frozen=True)
class Refit:
    """A law refitted with its uncertainty: the fit (`EffectLaw`), the covariance of
    ``(p, ln c)`` and the Student factor of `CONFIDENCE` for ``n - 2`` degrees of freedom."""

    law: EffectLaw
    cov: np.ndarray
    t: float

    def band(self, x) -> np.ndarray:
        """Half-width of the confidence band of ``ln law(x)`` (the fitted mean line)."""
        lx = np.log(np.abs(np.atleast_1d(np.asarray(x, dtype=float))))
        v = self.cov[0, 0] * lx**2 + 2 * self.cov[0, 1] * lx + self.cov[1, 1]
        return self.t * np.sqrt(np.maximum(v, 0.0))

    def drift(self, shipped: EffectLaw, samples: int = 64) -> float:
        """The largest ``|ln shipped(x) - ln refit(x)|`` over the refit's range, in units of the
        band there: above 1, the shipped law has drifted from the runs."""
        x = np.geomspace(self.law.lo, self.law.hi, samples)
        d = np.abs(np.log(shipped.c / self.law.c) + (shipped.p - self.law.p) * np.log(x))
        return float(np.max(d / self.band(x)))


def refit(x, effect, abscissa: str = "", window=FIT_WINDOW) -> Refit | None:
    """`fsi_knot.analysis.validity.fit_effect_law` with the covariance of its coefficients
    (None with fewer than three points in the window)."""
    x, d = np.abs(np.asarray(x, dtype=float)), np.abs(np.asarray(effect, dtype=float))
    keep = np.isfinite(x) & np.isfinite(d) & (x > 0) & (d > window[0]) & (d < window[1])
    n = int(keep.sum())
    if n < 3:
        return None
    lx, ld = np.log(x[keep]), np.log(d[keep])
    A = np.column_stack([lx, np.ones(n)])
    (p, lnc), *_ = np.linalg.lstsq(A, ld, rcond=None)
    res = ld - A @ np.array([p, lnc])
    s2 = float(res @ res) / (n - 2)
    cov = s2 * np.linalg.inv(A.T @ A)
    rms = float(np.sqrt(np.mean(res**2)))
    law = EffectLaw(float(math.exp(lnc)), float(p), float(x[keep].min()), float(x[keep].max()), n, rms, abscissa)
    return Refit(law, cov, float(stats.t.ppf(0.5 + CONFIDENCE / 2, n - 2)))


def refit_law(paths, correction: str) -> dict[str, Refit | None]:
    """{section shape: `Refit`} of a correction's law from the study files ``paths``."""
    return {shape: refit(x, d) for shape, (x, d) in effect_points(paths, correction).items()}


@dataclass(frozen=True)
class Factor:
    """A ratio measured over many pairs: its geometric mean, the confidence interval of the mean
    of the logs (``lo``, ``hi``) and the number of pairs."""

    value: float
    lo: float
    hi: float
    n: int

    def holds(self, shipped: float) -> bool:
        """Whether ``shipped`` lies in the interval."""
        return self.lo <= shipped <= self.hi


def factor(ratios) -> Factor:
    """`Factor` of positive ``ratios`` (non-finite ones dropped; at least two)."""
    lr = np.log(np.asarray([r for r in ratios if np.isfinite(r) and r > 0], dtype=float))
    n = len(lr)
    if n < 2:
        return Factor(math.nan, math.nan, math.nan, n)
    m, se = float(lr.mean()), float(lr.std(ddof=1) / math.sqrt(n))
    t = float(stats.t.ppf(0.5 + CONFIDENCE / 2, n - 1))
    return Factor(math.exp(m), math.exp(m - t * se), math.exp(m + t * se), n)


def cost_factor(paths, correction: str) -> Factor:
    """Wall time per point with the correction on / off, over the converged pairs of its study
    (both runs in the same study and machine state; the first point of a run, which carries the
    one-off setup such as the compliant-wall tables, is left out)."""
    ratios = []
    for a, b, ia, ib in _pairs(paths, correction):
        ok = np.isfinite(a.Q[ia]) & np.isfinite(b.Q[ib])
        ratios += list((b.time[ib] / a.time[ia])[ok][1:])
    return factor(ratios)


def level_factors(path: str | Path, extra=()) -> dict[str, Factor]:
    """Per-level factors of the quick estimate from a trade-off ladder (`fsi_knot.analysis.tradeoff`):
    ``stokes_time`` and ``lubrication_time``, the wall time of level l+1 over level l at the same
    pressure; ``stokes_error``, the decay of the Stokes discretisation error per level,
    ``|Q(l+2) - Q(l+1)| / |Q(l+1) - Q(l)|`` (three consecutive levels at one pressure). Points
    that failed are left out."""
    from .tradeoff import read_rungs

    rungs = read_rungs(path)
    for other in extra:
        for shape, rs in read_rungs(other).items():
            rungs.setdefault(shape, []).extend(rs)
    out = {"stokes_time": [], "lubrication_time": [], "stokes_error": []}
    for rs in rungs.values():
        for fid in ("stokes", "lubrication"):
            lv = {r.level: r for r in rs if r.fidelity == fid}
            for l in sorted(lv):
                if l + 1 not in lv:
                    continue
                a, b = lv[l], lv[l + 1]
                for i, p in enumerate(a.dp):
                    j = np.flatnonzero(b.dp == p)
                    if len(j) and np.isfinite(a.Q[i]) and np.isfinite(b.Q[j[0]]):
                        out[f"{fid}_time"].append(b.time[j[0]] / a.time[i])
                if fid == "stokes" and l + 2 in lv:
                    c = lv[l + 2]
                    for i, p in enumerate(a.dp):
                        j, k = np.flatnonzero(b.dp == p), np.flatnonzero(c.dp == p)
                        if len(j) and len(k):
                            out["stokes_error"].append(abs((c.Q[k[0]] - b.Q[j[0]]) / (b.Q[j[0]] - a.Q[i])))
    return {name: factor(r) for name, r in out.items()}


def ns_time_ratios(paths) -> list[tuple[str, int, float, float, bool]]:
    """(shape, level, dp, wall time of the Navier-Stokes point / the Stokes point, both converged)
    of the trade-off ladder files ``paths`` at every pressure and level both rungs have."""
    from .tradeoff import read_rungs

    rungs: dict = {}
    for path in paths:
        for shape, rs in read_rungs(path).items():
            rungs.setdefault(shape, []).extend(rs)
    out = []
    for shape, rs in rungs.items():
        st = {r.level: r for r in rs if r.fidelity == "stokes"}
        for r in sorted(rs, key=lambda r: r.level):
            if r.fidelity != "navier-stokes" or r.level not in st:
                continue
            for i, p in enumerate(r.dp):
                j = np.flatnonzero(st[r.level].dp == p)
                if len(j):
                    ok = bool(np.isfinite(r.Q[i]) and np.isfinite(st[r.level].Q[j[0]]))
                    out.append((shape, r.level, float(p), float(r.time[i] / st[r.level].time[j[0]]), ok))
    return out
