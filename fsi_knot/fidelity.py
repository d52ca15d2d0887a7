"""Model only what a scene requires: automatic fidelity choice and model-validity warnings.

Fidelity ladder (cheapest first): reduced -> lubrication L0..L2 -> stokes L0..L2. With
``numerics.fidelity = "auto"`` and a tolerance ``numerics.Q_tol`` on the relative error of Q,
`choose_fidelity` picks the cheapest rung whose error meets the tolerance, from

1. stored trade-off data (``make tradeoff`` writes ``studies/tradeoff_summary.json``: the worst
   error in Q over the pressures 2, 10, 40 kPa of each rung against a Richardson-extrapolated
   Stokes reference, for each section shape), or
2. a quick estimate when no data exist: the rung's Q at the scene's largest pressure against
   Stokes at level 0 whose own discretisation error is estimated from its rigid-limit error
   against the exact duct (cheap, and the dominant error at level 0).

The choice and its reasons are returned (and recorded by the callers). `validity_warnings`
checks a solved point against the assumptions of each model.
"""
from __future__ import annotations

import json
import logging
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

from .errors import InputError
from .scene import Scene

log = logging.getLogger(__name__)

LADDER = (("reduced", -1), ("lubrication", 0), ("lubrication", 1), ("lubrication", 2),
          ("stokes", 0), ("stokes", 1), ("stokes", 2))
SUMMARY = Path(__file__).resolve().parent.parent / "studies" / "tradeoff_summary.json"

# validity thresholds (documented in the warnings)
MAX_REDUCED_REYNOLDS = 1.0     # Stokes/lubrication: Christov's Re' = (h0/l) rho Q/(eta w) with l = w, the
                               # streamwise scale of the deformed window (the paper uses the channel length L)
MAX_SLOPE = 0.5                # FvK: moderate rotations, |grad zeta| << 1; lubrication: slowly varying gap
MAX_STRAIN = 0.2               # linear elasticity of PDMS (hyperelastic beyond ~20 %)
MAX_THICKNESS_RATIO = 0.1      # Kirchhoff plate: tau << w
MIN_BETA = 5.0                 # the reduced model's stretching-dominated law needs beta >> 1


@dataclass(frozen=True)
class Choice:
    """The rung chosen for a scene, and why."""

    fidelity: str
    level: int
    estimated_error: float
    source: str
    reason: str
    candidates: list = field(default_factory=list)   # [{fidelity, level, error, cost}]

    def as_dict(self) -> dict:
        return asdict(self)


def _rung_name(fid: str, level: int) -> str:
    return fid if fid == "reduced" else f"{fid}_L{level}"


def load_summary(path: Path | None = None) -> dict:
    """Trade-off summary {shape: {rung: {"error": .., "time": ..}}} (empty if absent)."""
    p = Path(path) if path else SUMMARY
    if not p.is_file():
        return {}
    return json.loads(p.read_text())


def _scene_shape(scene: Scene) -> str:
    d = scene.device
    return d.lower.shape if d.lower.shape == d.upper.shape else "mixed"


def choose_fidelity(scene: Scene, summary: dict | None = None, estimate: bool = True) -> Choice:
    """Cheapest rung meeting ``scene.numerics.Q_tol`` (see the module docstring)."""
    tol = scene.numerics.Q_tol
    data = (summary if summary is not None else load_summary()).get(_scene_shape(scene))
    if data:
        cands = [{"fidelity": f, "level": l, **data[_rung_name(f, l)]} for f, l in LADDER if _rung_name(f, l) in data]
        source = "trade-off data (studies/tradeoff_summary.json)"
    elif estimate:
        cands = quick_estimate(scene)
        source = "quick estimate at the largest pressure (Stokes L0 reference, rigid-limit error correction)"
    else:
        raise InputError("numerics.fidelity = 'auto': no trade-off data for this scene (run `make tradeoff`) "
                         "and estimation disabled")
    cands.sort(key=lambda c: c["time"])
    ok = [c for c in cands if c["error"] <= tol]
    if ok:
        c = ok[0]
        reason = (f"cheapest rung with estimated |ΔQ|/Q = {c['error']:.2g} <= Q_tol = {tol:g}"
                  + ("; cheaper rungs miss it: " + ", ".join(f"{_rung_name(x['fidelity'], x['level'])} "
                                                              f"{x['error']:.2g}" for x in cands[:cands.index(c)])
                     if cands.index(c) else ""))
    else:
        c = min(cands, key=lambda x: x["error"])
        reason = f"no rung meets Q_tol = {tol:g}; using the most accurate one (estimated {c['error']:.2g})"
        log.warning("auto fidelity: %s", reason)
    return Choice(c["fidelity"], c["level"], c["error"], source, reason, cands)


def quick_estimate(scene: Scene) -> list[dict]:
    """Estimated error in Q and time per point of each rung, at the scene's largest pressure.

    Reference: Stokes level 0; its own error is taken as its rigid-limit error in Q (meshed parts
    against the exact duct, diluted by the lumped network), decaying at second order with level.
    Lubrication's model error does not refine away, so its levels keep the level-0 error.
    """
    import time
    from .compat import MPI
    from .fluid.duct import flux_factor
    from .junction import CoupledJunction
    from .reduced.network import KnotNetwork
    sweep = scene.pressure.dp
    dp = float(sweep[abs(sweep).argmax()])

    def run(fid, level):
        sc = scene.replace(numerics=scene.numerics.replace(fidelity=fid, level=level))
        t0 = time.perf_counter()
        j = CoupledJunction(sc, MPI.COMM_SELF)
        for p in (dp / 4, dp / 2, dp):
            r = j.solve(p)
        return r, j, (time.perf_counter() - t0) / 3

    ref, jref, t_stokes = run("stokes", 0)
    g, eta = jref.geom, scene.fluid.viscosity
    R_exact = jref.network.R_lumped + sum(
        eta * (2 * g.margin + (g.lower_width if s == "upper" else g.upper_width)) / flux_factor(scene.device.channel(s))
        for s in ("upper", "lower"))
    e0 = abs(jref.rigid_flow(dp) * R_exact / dp - 1)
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
            err, t = e_lub, t_lub * 2.2**l
        else:
            err, t = e0 * 1.5 ** (-2 * l), t_stokes * 3.5**l
        cands.append({"fidelity": f, "level": l, "error": float(err), "time": float(t)})
    return cands


def resolve_auto(scene: Scene) -> tuple[Scene, Choice | None]:
    """Replace ``fidelity = "auto"`` by the chosen rung; (scene, choice or None)."""
    if scene.numerics.fidelity != "auto":
        return scene, None
    choice = choose_fidelity(scene)
    log.info("auto fidelity: %s (%s; %s)", _rung_name(choice.fidelity, choice.level), choice.reason, choice.source)
    return scene.replace(numerics=scene.numerics.replace(fidelity=choice.fidelity, level=max(choice.level, 0))), choice


def validity_warnings(scene: Scene, point=None, fidelity: str | None = None) -> list[str]:
    """Where the scene (and a solved point, if given) leaves the assumptions of the models."""
    d, fl = scene.device, scene.fluid
    fid = fidelity or scene.numerics.fidelity
    out = []
    w = min(d.upper.width, d.lower.width)
    tau = d.membrane.thickness
    if tau / w > MAX_THICKNESS_RATIO:
        out.append(f"membrane thickness {tau * 1e6:.3g} um is {tau / w:.2g} of the window width (> {MAX_THICKNESS_RATIO}): "
                   "thin-plate (Kirchhoff/FvK) theory is outside its range; expect only the tiny-deflection trend")
    dpm = abs(point.dp_m_mean) if point is not None and math.isfinite(point.dp_m_mean) else scene.pressure.dp_max / 2
    if dpm > 0:
        nu = d.membrane.nu
        beta = 3 ** (1 / 3) * math.sqrt(2 * (1 - nu**2)) * (dpm / d.membrane.E) ** (1 / 3) * (w / tau) ** (4 / 3)
        if beta < MIN_BETA and fid == "reduced":
            out.append(f"reduced model: beta = {beta:.2g} < {MIN_BETA} at dp_m = {dpm:.3g} Pa: bending is not "
                       "negligible, the stretching-dominated junction law does not hold")
    if point is not None and math.isfinite(point.Q):
        h0 = max(d.upper.height, d.lower.height)
        re = (h0 / w) * fl.density * abs(point.Q) / (fl.viscosity * w)
        if re > MAX_REDUCED_REYNOLDS:
            out.append(f"reduced Reynolds number {re:.2g} > {MAX_REDUCED_REYNOLDS} at dp = {point.dp:.3g} Pa: "
                       "inertia is not negligible (all fidelities solve Stokes flow)")
        if math.isfinite(point.max_slope) and point.max_slope > MAX_SLOPE:
            out.append(f"membrane slope {point.max_slope:.2g} > {MAX_SLOPE} at dp = {point.dp:.3g} Pa: FvK assumes "
                       "moderate rotations" + ("; lubrication assumes a slowly varying gap" if fid == "lubrication" else ""))
        if math.isfinite(point.max_strain) and point.max_strain > MAX_STRAIN:
            out.append(f"membrane strain {point.max_strain:.2g} > {MAX_STRAIN} at dp = {point.dp:.3g} Pa: beyond "
                       "linear elasticity (PDMS is hyperelastic at large strain)")
    return out
