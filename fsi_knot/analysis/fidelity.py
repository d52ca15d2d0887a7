"""Model only what a scene requires: `auto` composes the rungs from the measured effect laws.

With ``numerics.fidelity = "auto"`` and a budget ``numerics.Q_tol`` on the relative error of Q,
`choose_fidelity` picks the cheapest combination of

* a fluid rung (cheapest first: reduced -> lubrication L0..L2 -> stokes L0..L2 ->
  navier-stokes L0..L2),
* a membrane law (``fvk``, ``neo-hookean``) and
* walls (``rigid``, ``compliant``)

whose estimated error meets the budget. The estimate of a combination is the fluid rung's own
error plus the effect of every correction it leaves off (inertia, finite strain, compliant
walls), and its cost the rung's time per point times the measured cost of the corrections it
switches on:

1. **The rung's error and time** come from the stored trade-off data (``make tradeoff`` writes
   ``fsi_knot/data/tradeoff_summary.json``: per section shape, rung and ladder pressure, the
   error in Q against the grid-convergence reference, or that the point failed or converged
   without a reference), taken over the ladder's pressures up to the first one that covers the
   scene's largest ``|dp|``; or, when no data exist (e.g. two different sections), from a quick
   estimate (`quick_estimate`).
2. **The effects** come from the laws of `fsi_knot.analysis.validity` (`INERTIA_LAW`,
   `FINITE_STRAIN_LAW`, `WALLS_LAW`), each evaluated on the abscissa it was fitted on, at the
   scene's largest ``|dp|``: the window Reynolds number and the largest membrane slope of a
   coupled no-correction point (`probe_point`: lubrication L0, FvK, rigid walls; the quick
   estimate's Stokes L0 point when it runs), and the wall number of the applied pressure. A law
   is used only inside the range it was fitted on: below it the effect is bounded by the law at
   the range's lower end; above it (or where the probe did not converge) the effect is not
   known, so that correction is switched on (`auto` climbs) and the reason says so.

A combination is *admissible* when every correction whose effect is not known is on. The pick
(`Choice.status`):

1. ``judged``: the cheapest admissible combination whose rung was judged on the ladder at every
   covered pressure and whose total meets the budget;
2. ``unjudged``: else the cheapest admissible one whose rung converged there but has no
   reference at some pressure (a Navier-Stokes level whose other levels failed), if the effects
   it leaves off meet the budget: its total is not known (NaN);
3. ``over budget``: else the most accurate admissible judged one;
4. ``outside``: else the cheapest admissible one (every admissible rung failed on the ladder),
   or, if none is admissible (e.g. inertia beyond its law for a knot of several units, which has
   no Navier-Stokes rung), the one missing the fewest required corrections.

A Navier-Stokes choice also carries where its points were steady, unsteady (the unsteady rung's
time means, up to 20 min a point) or failed on the stored top-rung runs of the same section,
membrane law and walls (`fsi_knot.analysis.regimes`), and says it in its reasons.

A failed ladder point and an unjudged one are thus kept apart: the first makes a rung the last
resort, the second only leaves its error unknown. The choice, the estimated error of each part
and in total, and the reasons are returned (`Choice`) and recorded by the callers
(``auto_choice``). Assumptions: the effects add (a sum of magnitudes: an upper bound where they
partly cancel); a rung's discretisation error and cost, measured with the FvK law and rigid
walls, carry over to a combination with the corrections on, whose cost is multiplied by
`NEO_HOOKEAN_TIME_FACTOR` and `COMPLIANT_TIME_FACTOR`.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

from geometry.crossing import RATIO

from ..core.errors import InputError
from ..core.knots import Knot
from ..core.params import KNOT_FIDELITIES, SIDES
from ..core.resources import flow_regimes, tradeoff_summary
from ..core.scene import Scene
from .regimes import expected_regime, regime_text, section_shape

log = logging.getLogger(__name__)

LADDER = (
    ("reduced", -1),
    ("lubrication", 0),
    ("lubrication", 1),
    ("lubrication", 2),
    ("stokes", 0),
    ("stokes", 1),
    ("stokes", 2),
)
#: measured Navier-Stokes rungs a trade-off summary may hold (`ladder_rungs` estimates the others)
NS_RUNGS = (("navier-stokes", 0), ("navier-stokes", 1), ("navier-stokes", 2))
#: the corrections `auto` can switch on, and the names of their laws in `fsi_knot.analysis.validity`
CORRECTIONS = ("inertia", "finite_strain", "walls")
LAW_NAMES = {"inertia": "INERTIA_LAW", "finite_strain": "FINITE_STRAIN_LAW", "walls": "WALLS_LAW"}

#: Navier-Stokes point / Stokes point at the same level and pressure (bench/bench_ns_point.py,
#: conforming [12] level 0, a 2/6/10 kPa sweep: 2.4 / 2.6 / 2.7; the largest). Only for levels the
#: trade-off data do not measure.
NS_TIME_FACTOR = 2.7
#: Quick estimate, per level l: the Stokes discretisation error decays by this factor (the
#: second-order decay 1.5^-2 of the nominal refinement; the ladder's level differences give
#: 0.26, 95 % interval 0.13-0.51, over 6 triples: `refit.level_factors` of archive/tradeoff_quick.h5)
STOKES_ERROR_DECAY = RATIO**-2
#: ... and a point's wall time grows by these factors (the ladder: 4.77, 4.54-5.02, 12 pairs; 2.77,
#: 2.55-3.01, 12 pairs)
STOKES_TIME_GROWTH = 4.8
LUBRICATION_TIME_GROWTH = 2.8
#: Cost of the neo-Hookean membrane per point against FvK, and of compliant walls against rigid
#: ones (`refit.cost_factor` over `make membrane-law` and `make walls`, archive/: the geometric mean
#: of the point-by-point ratios of lubrication and Stokes L0 on both sections, 95 % interval:
#: neo-Hookean 4.29, 3.02-6.08, 36 pairs; compliant walls 1.08, 0.83-1.41, 36 pairs: the section
#: tables are built once per run, the network solve is cheap)
NEO_HOOKEAN_TIME_FACTOR = 4.3
COMPLIANT_TIME_FACTOR = 1.1


@dataclass(frozen=True)
class Choice:
    """The combination chosen for a scene, and why (SI; errors relative in Q).

    ``fidelity``/``level``: the fluid rung; ``membrane_model``/``walls_model``: the membrane law and
    the walls (the scene's own where it fixes them); ``estimated_error``: the total (NaN when the
    rung's own error is not known: ``status`` "unjudged"); ``errors``: per part, ``{"rung",
    "inertia", "finite_strain", "walls"}`` (a correction that is on contributes 0, the rung's
    error is None when not known); ``status``: ``"judged"`` (meets the budget), ``"unjudged"``,
    ``"over budget"`` (the most accurate admissible one, which misses it) or ``"outside"``
    (nothing admissible: a correction the laws require is not available, or every admissible
    rung failed on the ladder); ``corrections``: per correction its law, abscissa, fitted range,
    where the scene's value lies, the estimated effect and whether it is on and why;
    ``reasons``: the lines of the decision; ``probe``: the point the abscissas came from;
    ``candidates``: every combination considered; ``regime``: for a Navier-Stokes choice, where
    its points were steady, unsteady or failed on the stored top-rung runs of the same section,
    membrane law and walls (`regimes.expected_regime`; None: not Navier-Stokes, or not known).
    """

    fidelity: str
    level: int
    estimated_error: float
    source: str
    reason: str
    candidates: list = field(default_factory=list)
    membrane_model: str = ""
    membrane_reason: str = ""
    walls_model: str = ""
    walls_reason: str = ""
    status: str = "judged"
    errors: dict = field(default_factory=dict)
    corrections: list = field(default_factory=list)
    reasons: list = field(default_factory=list)
    probe: dict = field(default_factory=dict)
    regime: dict | None = None

    @property
    def fluid(self) -> str:
        return self.fidelity

    @property
    def membrane(self) -> str:
        return self.membrane_model

    @property
    def walls(self) -> str:
        return self.walls_model

    def as_dict(self) -> dict:
        """The choice as plain data (JSON-ready: NaN and infinities as None)."""
        return _plain(asdict(self))


def _plain(v):
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _rung_name(fid: str, level: int) -> str:
    return fid if fid == "reduced" else f"{fid}_L{level}"


def combination_name(c: dict) -> str:
    """``"stokes_L0 + neo-hookean + compliant walls"`` (the FvK law and rigid walls are not named)."""
    parts = [_rung_name(c["fidelity"], c["level"])]
    if c.get("membrane") == "neo-hookean":
        parts.append("neo-hookean")
    if c.get("walls") == "compliant":
        parts.append("compliant walls")
    return " + ".join(parts)


def load_summary(path: Path | None = None) -> dict:
    """Trade-off summary {shape: {rung: {"error", "time", "status", "points", ...}}}: the shipped one
    (`fsi_knot.core.resources.tradeoff_summary`) or the file ``path`` (empty if absent)."""
    if path is None:
        return tradeoff_summary()
    p = Path(path)
    return json.loads(p.read_text()) if p.is_file() else {}


def _dp_max(scene: Scene) -> float:
    """The sweep pressure of largest magnitude (Pa, signed; 0 for an empty sweep)."""
    sweep = scene.pressure.dp
    return float(sweep[abs(sweep).argmax()]) if len(sweep) else 0.0


# ---- the fluid rungs -------------------------------------------------------------------------
def rung_at(entry: dict, dp: float) -> dict:
    """One rung of the trade-off summary as far as a scene swept to ``|dp|`` needs it: its ladder
    points up to the first pressure at or above ``|dp|`` (all of them beyond the ladder's
    largest), their worst error, their mean time, and their worst state: ``{"error" (None if
    none judged), "time", "status", "at"}`` (``at``: the pressures that failed or are unjudged).
    A summary without per-point data (written before they existed): a finite error is judged,
    an infinite one failed."""
    points = entry.get("points")
    if not points:
        err = entry.get("error")
        bad = err is None or not math.isfinite(err)
        return {
            "error": None if bad else float(err),
            "time": float(entry["time"]),
            "status": "failed" if bad else "judged",
            "at": [],
        }
    ladder = sorted({p["dp"] for p in points})
    cover = next((p for p in ladder if p >= abs(dp) * (1 - 1e-9)), ladder[-1])
    use = [p for p in points if p["dp"] <= cover]
    judged = [p["error"] for p in use if p["state"] == "judged"]
    states = {p["state"] for p in use}
    status = "failed" if "failed" in states else "unjudged" if "unjudged" in states else "judged"
    times = [p["time"] for p in use if "time" in p]
    return {
        "error": max(judged) if judged else None,
        "time": float(sum(times) / len(times)) if times else float(entry["time"]),
        "status": status,
        "at": [p["dp"] for p in use if p["state"] != "judged"],
    }


def ladder_rungs(scene: Scene, summary: dict | None = None, estimate: bool = True) -> tuple[list[dict], str, object]:
    """The fluid rungs for the scene: ``([{"fidelity", "level", "error", "time", "status",
    "measured", "at"}], source, probe)`` from the trade-off data of the scene's section shape
    (``probe`` None: `choose_fidelity` solves one), or from `quick_estimate` (``probe``: its
    Stokes L0 point). Beside each Stokes level without a measured Navier-Stokes one stands an
    estimated ``navier-stokes`` rung with that level's error and `NS_TIME_FACTOR` its time,
    unless a measured Navier-Stokes level failed at a covered pressure: whether a finer level
    converges there is not known from a coarser one (on the conforming junction level 2
    converged at 40 kPa where levels 0-1 failed), and an estimate would claim it."""
    dp = _dp_max(scene)
    data = (summary if summary is not None else load_summary()).get(section_shape(scene))
    probe = None
    if data:
        rungs = [
            {"fidelity": f, "level": l, **rung_at(data[_rung_name(f, l)], dp), "measured": True}
            for f, l in LADDER + NS_RUNGS
            if _rung_name(f, l) in data
        ]
        source = "trade-off data (fsi_knot/data/tradeoff_summary.json)"
    elif estimate:
        rungs, probe = _quick_estimate(scene)
        rungs = [{**c, "status": "judged", "measured": False, "at": []} for c in rungs]
        source = "quick estimate at the largest pressure (Stokes L0 reference, rigid-limit error correction)"
    else:
        raise InputError(
            "numerics.fidelity = 'auto': no trade-off data for this scene (run `make tradeoff`) "
            "and estimation disabled"
        )
    measured = {r["level"]: r for r in rungs if r["fidelity"] == "navier-stokes"}
    failed = any(r["status"] == "failed" for r in measured.values())
    for r in list(rungs):
        if r["fidelity"] == "stokes" and r["level"] not in measured and not failed:
            rungs.append({**r, "fidelity": "navier-stokes", "time": r["time"] * NS_TIME_FACTOR, "measured": False})
    return rungs, source, probe


def rigid_resistance(scene: Scene) -> float:
    """Exact resistance (Pa s/m^3) of a [12] knot with its channels held rigid: 4 tubes and each
    channel's exact duct over 2L + w (the window is part of both channels)."""
    from ..fluid.duct import duct_resistance
    from ..reduced.laws import tube_resistance

    d = scene.device
    R = 4 * tube_resistance(d.tube, scene.fluid)
    for side in SIDES:
        ch, other = d.channel(side), d.channel("lower" if side == "upper" else "upper")
        R += duct_resistance(ch, scene.fluid, 2 * ch.length + other.width)
    return R


def rigid_flow_estimate(scene: Scene, dp: float) -> float:
    """Q (m^3/s) of the knot's channels held rigid at ``dp``: an upper bound of the coupled flow."""
    return abs(dp) / rigid_resistance(scene)


def _quick_estimate(scene: Scene):
    import time

    from ..coupled.junction import CoupledJunction
    from ..fem.compat import MPI
    from ..reduced.network import KnotNetwork

    dp = _dp_max(scene)

    def run(fid, level):
        sc = _base(scene).replace(numerics=scene.numerics.replace(fidelity=fid, level=level))
        t0 = time.perf_counter()
        j = CoupledJunction(sc, MPI.COMM_SELF)
        for p in (dp / 4, dp / 2, dp):
            r = j.solve(p)
        return r, j, (time.perf_counter() - t0) / 3

    ref, jref, t_stokes = run("stokes", 0)
    e0 = abs(jref.rigid_flow(dp) * rigid_resistance(scene) / dp - 1)
    jref.close()
    lub, _, t_lub = run("lubrication", 0)
    e_lub = abs(lub.Q / ref.Q - 1) + e0
    t0 = time.perf_counter()
    Q_red = float(KnotNetwork(scene.knot, scene.device, scene.fluid, scene.reduced).Q(dp))
    t_red = time.perf_counter() - t0
    cands = []
    for f, l in LADDER:
        if f == "reduced":
            err, t = abs(Q_red / ref.Q - 1) + e0, t_red
        elif f == "lubrication":
            err, t = e_lub, t_lub * LUBRICATION_TIME_GROWTH**l
        else:
            err, t = e0 * STOKES_ERROR_DECAY**l, t_stokes * STOKES_TIME_GROWTH**l
        cands.append({"fidelity": f, "level": l, "error": float(err), "time": float(t)})
    return cands, ref


def quick_estimate(scene: Scene) -> list[dict]:
    """Estimated error in Q and time per point of each rung, at the scene's largest pressure.

    Reference: Stokes level 0 (FvK, rigid walls); its own error is taken as its rigid-limit error
    in Q (meshed parts against the exact duct, diluted by the lumped network), decaying by
    `STOKES_ERROR_DECAY` per level, its time growing by `STOKES_TIME_GROWTH`. Lubrication's model
    error does not refine away, so its levels keep the level-0 error (time: `LUBRICATION_TIME_GROWTH`).
    """
    return _quick_estimate(scene)[0]


# ---- the abscissas of the effect laws -------------------------------------------------------
def _base(scene: Scene) -> Scene:
    """The scene with the FvK membrane and rigid walls: what the effect laws are measured against."""
    import dataclasses

    d = scene.device
    dev = dataclasses.replace(
        d, membrane=dataclasses.replace(d.membrane, model="fvk"), walls=dataclasses.replace(d.walls, model="rigid")
    )
    return scene.replace(device=dev)


def probe_point(scene: Scene):
    """The coupled point the effect laws' abscissas are read from: the scene's knot on the
    lubrication rung at level 0, FvK membrane, rigid walls, at the sweep's largest ``|dp|``
    (reached by dp/4, dp/2). Its Q gives the window Reynolds number (the inertia law is fitted on
    the coupled Stokes point's; lubrication's Q is within 0.3 % of it on the paper's conforming
    junction at 40 kPa and 9 % above it on the rectangular one, which overestimates inertia) and
    its largest slope that of the finite-strain law (fitted on lubrication and Stokes points).
    Returns the `fsi_knot.coupled.junction.PointResult` (maybe not converged)."""
    from ..coupled.knot import coupled_solver
    from ..fem.compat import MPI

    dp = _dp_max(scene)
    sc = _base(scene).replace(numerics=scene.numerics.replace(fidelity="lubrication", level=0))
    with coupled_solver(sc, MPI.COMM_SELF) as j:
        for p in (dp / 4, dp / 2, dp):
            r = j.solve(p)
    return r


def _probe_dict(probe) -> dict:
    if probe is None:
        return {}
    return {k: float(getattr(probe, k, math.nan)) for k in ("dp", "Q", "max_slope")} | {
        "converged": bool(getattr(probe, "converged", False))
    }


def corrections(scene: Scene, probe) -> list[dict]:
    """Per correction, at the scene's largest ``|dp|``: ``{"name", "model" (what includes it),
    "law", "abscissa", "x", "range", "where", "effect", "fixed"}`` with ``where`` one of
    below/inside/above/unknown (the worst over the section shapes the law applies to) and
    ``effect`` the estimated change of Q if it is left off (`EffectLaw.bound`: NaN when not
    known); ``fixed``: the scene itself switches it on (``membrane.model`` or ``walls.model``)."""
    from .validity import FINITE_STRAIN_LAW, INERTIA_LAW, WALLS_LAW, inertia_shapes, reduced_reynolds, wall_numbers

    dp = _dp_max(scene)
    shapes = inertia_shapes(scene)
    ok = probe is not None and bool(getattr(probe, "converged", False)) and math.isfinite(getattr(probe, "Q", math.nan))
    re = reduced_reynolds(scene, probe.Q) if ok else math.nan
    slope = float(getattr(probe, "max_slope", math.nan)) if ok else math.nan
    d = scene.device
    spec = [
        ("inertia", "navier-stokes", INERTIA_LAW, [(s, re) for s in shapes], False),
        ("finite_strain", "neo-hookean", FINITE_STRAIN_LAW, [(s, slope) for s in shapes], d.membrane.model != "fvk"),
        ("walls", "compliant", WALLS_LAW, list(wall_numbers(scene, dp).values()), d.walls.compliant),
    ]
    order = ("inside", "below", "unknown", "above")
    out = []
    for name, model, laws, at, fixed in spec:
        if dp == 0:
            at = [(s, 0.0) for s, _ in at]
        where = max((laws[s].where(x) if x != 0 else "below" for s, x in at), key=order.index)
        effects = [0.0 if x == 0 else laws[s].bound(x) for s, x in at]
        effect = math.nan if any(math.isnan(e) for e in effects) else max(effects)
        s0, x0 = max(at, key=lambda a: a[1] if math.isfinite(a[1]) else math.inf)
        law = laws[s0]
        out.append(
            {
                "name": name,
                "model": model,
                "law": f"{LAW_NAMES[name]}[{s0!r}]",
                "abscissa": law.abscissa,
                "x": float(x0),
                "range": [law.lo, law.hi],
                "where": where,
                "effect": float(effect),
                "fixed": bool(fixed),
            }
        )
    return out


def _correction_text(c: dict) -> str:
    lo, hi = c["range"]
    x = f"{c['x']:.3g}" if math.isfinite(c["x"]) else "not known (the probe point did not converge)"
    if c["where"] == "inside":
        how = f"{c['x']:.3g} in the fitted range {lo:.3g}-{hi:.3g}: {c['effect']:.2%}"
    elif c["where"] == "below":
        how = f"{x} below the fitted range {lo:.3g}-{hi:.3g}: at most {c['effect']:.2%} (the law at {lo:.3g})"
    elif c["where"] == "above":
        how = f"{x} above the fitted range {lo:.3g}-{hi:.3g}: the effect is not known, {c['model']} is required"
    else:
        how = f"{x}: {c['model']} is required"
    return f"{c['name'].replace('_', ' ')} ({c['abscissa']} = {how})"


# ---- the composition -------------------------------------------------------------------------
def _options(scene: Scene, rung: dict, corr: dict) -> list[tuple[str, str]]:
    """(membrane law, walls) a rung can be combined with: the scene's fixed choices stay."""
    d = scene.device
    if rung["fidelity"] == "reduced":  # the reduced model switches nothing on
        return [(d.membrane.model, d.walls.model)]
    membranes = [d.membrane.model] if corr["finite_strain"]["fixed"] else ["fvk", "neo-hookean"]
    walls = [d.walls.model] if corr["walls"]["fixed"] else ["rigid", "compliant"]
    return [(m, w) for m in membranes for w in walls]


def _combinations(scene: Scene, rungs: list[dict], corr: list[dict]) -> list[dict]:
    by = {c["name"]: c for c in corr}
    several_units = Knot.parse(scene.knot).n_units > 1
    out = []
    for r in rungs:
        if several_units and r["fidelity"] not in KNOT_FIDELITIES + ("reduced",):
            continue
        for membrane, walls in _options(scene, r, by):
            reduced = r["fidelity"] == "reduced"
            on = {
                "inertia": r["fidelity"] == "navier-stokes",
                "finite_strain": membrane == "neo-hookean" and not reduced,
                "walls": walls == "compliant" and not reduced,
            }
            effects = {k: 0.0 if on[k] else by[k]["effect"] for k in CORRECTIONS}
            on = {k: bool(v) for k, v in on.items()}
            missing = [k for k in CORRECTIONS if not on[k] and math.isnan(effects[k])]
            rung_error = r["error"] if r["status"] == "judged" else None
            known = sum(v for v in effects.values() if math.isfinite(v))
            time = r["time"]
            time *= NEO_HOOKEAN_TIME_FACTOR if on["finite_strain"] else 1.0
            time *= COMPLIANT_TIME_FACTOR if on["walls"] else 1.0
            out.append(
                {
                    "fidelity": r["fidelity"],
                    "level": r["level"],
                    "membrane": membrane,
                    "walls": walls,
                    "rung_status": r["status"],
                    "rung_error": rung_error,
                    "effects": effects,
                    "known_effects": float(known),
                    "error": float(rung_error + known) if rung_error is not None and not missing else math.nan,
                    "time": float(time),
                    "on": on,
                    "admissible": not missing,
                    "missing": missing,
                    "measured": bool(r.get("measured", False)),
                    "at": r.get("at", []),
                }
            )
    return out


def _pick(cands: list[dict], tol: float) -> tuple[dict, str, str]:
    """(candidate, status, reason) by the pick of the module docstring."""
    adm = [c for c in cands if c["admissible"]]
    cheap = sorted(cands, key=lambda c: c["time"])
    ok = [c for c in adm if c["rung_status"] == "judged" and c["error"] <= tol]
    if ok:
        c = min(ok, key=lambda c: c["time"])
        missed = [x for x in cheap if x["time"] < c["time"] and x is not c][:6]
        reason = f"cheapest combination with estimated |ΔQ|/Q = {c['error']:.2g} <= Q_tol = {tol:g}"
        if missed:
            reason += "; cheaper ones miss it: " + ", ".join(f"{combination_name(x)} {_err_text(x)}" for x in missed)
        return c, "judged", reason
    unjudged = [c for c in adm if c["rung_status"] == "unjudged" and c["known_effects"] <= tol]
    if unjudged:
        c = min(unjudged, key=lambda c: c["time"])
        at = ", ".join(f"{p / 1e3:g} kPa" for p in c["at"])
        return (
            c,
            "unjudged",
            (
                f"no judged combination meets Q_tol = {tol:g}; {combination_name(c)} converged on the trade-off "
                f"ladder but has no reference at {at} (its error is not known; the corrections it leaves off "
                f"add {c['known_effects']:.2g})"
            ),
        )
    judged = [c for c in adm if c["rung_status"] == "judged"]
    if judged:
        c = min(judged, key=lambda c: c["error"])
        return (
            c,
            "over budget",
            f"no combination meets Q_tol = {tol:g}; using the most accurate one (estimated {c['error']:.2g})",
        )
    if adm:
        c = min(adm, key=lambda c: c["time"])
        at = ", ".join(f"{p / 1e3:g} kPa" for p in c["at"])
        return (
            c,
            "outside",
            (
                f"no combination meets Q_tol = {tol:g}: every admissible one failed on the trade-off ladder "
                f"({combination_name(c)} at {at}); using the cheapest of them"
            ),
        )
    c = min(cands, key=lambda c: (len(c["missing"]), c["rung_status"] == "failed", c["time"]))
    return (
        c,
        "outside",
        (
            f"no combination includes every correction the laws require (missing here: {', '.join(c['missing'])}); "
            f"using {combination_name(c)}"
        ),
    )


def _err_text(c: dict) -> str:
    if not c["admissible"]:
        return "(needs " + ", ".join(c["missing"]) + ")"
    if c["rung_status"] != "judged":
        return f"({c['rung_status']} on the ladder)"
    return f"{c['error']:.2g}"


def choose_fidelity(scene: Scene, summary: dict | None = None, estimate: bool = True, probe=None) -> Choice:
    """The cheapest combination of fluid rung, membrane law and walls meeting
    ``scene.numerics.Q_tol`` (see the module docstring). ``summary``: trade-off data (default:
    the shipped ones); ``estimate``: allow the quick estimate where there are none; ``probe``: the
    coupled no-correction point at the largest ``|dp|`` if already known (else `probe_point`
    solves it, or the quick estimate's Stokes point is used)."""
    tol = scene.numerics.Q_tol
    rungs, source, quick = ladder_rungs(scene, summary, estimate)
    if probe is None:
        probe = quick if quick is not None else (probe_point(scene) if _dp_max(scene) != 0 else None)
    corr = corrections(scene, probe)
    cands = _combinations(scene, rungs, corr)
    if not cands:
        raise InputError(f"numerics.fidelity = 'auto': no rung can solve knot {scene.knot!r}")
    c, status, reason = _pick(cands, tol)
    if status != "judged":
        log.warning("auto fidelity: %s", reason)
    by = {x["name"]: x for x in corr}
    on = c["on"]
    lines = []
    for k in CORRECTIONS:
        x = by[k]
        why = _correction_text(x)
        if x["fixed"]:
            state = f"on (the scene's {'membrane' if k == 'finite_strain' else 'walls'}.model)"
        elif on[k]:
            state = "on" + (": outside the law's range, auto climbs" if x["where"] in ("above", "unknown") else "")
        else:
            state = "off"
        x.update(on=on[k], reason=f"{why}; {state}")
        lines.append(x["reason"])
    total = c["error"]
    errors = {"rung": c["rung_error"], **{k: float(c["effects"][k]) for k in CORRECTIONS}}
    mem = by["finite_strain"]
    wal = by["walls"]
    regime = None
    if c["fidelity"] == "navier-stokes":  # whether its points will need the unsteady rung
        dp_max = _dp_max(scene)
        regime = expected_regime(flow_regimes(), section_shape(scene), c["level"], c["membrane"], c["walls"], dp_max)
        lines.append(regime_text(regime, dp_max))
        if regime is not None and regime["failed_from"] is not None:
            log.warning("auto fidelity: %s", lines[-1])
    return Choice(
        c["fidelity"],
        c["level"],
        float(total),
        source,
        reason,
        cands,
        membrane_model=c["membrane"],
        membrane_reason=mem["reason"],
        walls_model=c["walls"],
        walls_reason=wal["reason"],
        status=status,
        errors=errors,
        corrections=corr,
        reasons=[reason, *lines],
        probe=_probe_dict(probe),
        regime=regime,
    )


def membrane_choice(scene: Scene, **kw) -> tuple[str, str]:
    """The membrane law of the composed choice (`choose_fidelity`; ``kw`` passed on): (model, reason)."""
    c = choose_fidelity(scene, **kw)
    return c.membrane_model, c.membrane_reason


def walls_choice(scene: Scene, **kw) -> tuple[str, str]:
    """The walls of the composed choice (`choose_fidelity`; ``kw`` passed on): (model, reason)."""
    c = choose_fidelity(scene, **kw)
    return c.walls_model, c.walls_reason


def resolve_auto(scene: Scene, **kw) -> tuple[Scene, Choice | None]:
    """Replace ``fidelity = "auto"`` by the chosen combination: the fluid rung and level, the
    membrane law and the walls (`choose_fidelity`; ``kw`` passed on); (scene, choice or None)."""
    import dataclasses

    if scene.numerics.fidelity != "auto":
        return scene, None
    choice = choose_fidelity(scene, **kw)
    for line in choice.reasons:
        log.info("auto: %s", line)
    name = combination_name(
        {"fidelity": choice.fidelity, "level": choice.level, "membrane": choice.membrane, "walls": choice.walls}
    )
    log.info("auto choice: %s (%s)", name, choice.source)
    out = scene.replace(numerics=scene.numerics.replace(fidelity=choice.fidelity, level=max(choice.level, 0)))
    dev = out.device
    if choice.membrane_model != dev.membrane.model:
        dev = dataclasses.replace(dev, membrane=dataclasses.replace(dev.membrane, model=choice.membrane_model))
    if choice.walls_model != dev.walls.model:
        dev = dataclasses.replace(dev, walls=dataclasses.replace(dev.walls, model=choice.walls_model))
    return out.replace(device=dev), choice
