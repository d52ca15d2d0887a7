"""Calibrate the paper's reduced model against stored first-principles curves (DESIGN.md §1.4).

The reduced model (paper §3, `fsi_knot.reduced.network.KnotNetwork`) has two constants: the
effective junction length ``L_eff`` (m; the paper fits 0.35 mm) and the inflation pressure
``dp_I`` (Pa; 2 kPa in the paper) at which the membrane centre deflects by the compressed
channel's centre height h0. Given one stored run (a lubrication or Stokes curve ``(dp_i, Q_i)``
of a single-junction scene), three calibrations are offered, always with the run's own device
and fluid:

``a``  ``L_eff`` fitted, ``dp_I`` = the scene's value (the paper's 2 kPa by default);
``b``  ``L_eff`` and ``dp_I`` fitted jointly;
``c``  ``dp_I`` from a membrane-only FvK solve (`membrane_dp_I`: the uniform transmural
       pressure at which the window centre deflects by h0 of the compressed channel, no
       obstacle, mesh level `MEMBRANE_LEVEL` by default), then ``L_eff`` fitted with it.

Fit. `scipy.optimize.least_squares` (trust-region reflective, bounds `BOUNDS`) on the logarithms
of the fitted parameters, from a few starting points (the lowest cost wins). The residual of a
point is ``r_i = (Q_model(dp_i) - Q_i) / max_j |Q_j|``: the error relative to the largest flow
of the curve, so every point weighs the same in absolute flow and the small flows at low dp do
not dominate. Only converged points with ``dp != 0`` (and finite Q) are used. The reported
``residual`` is the RMS of ``r_i`` (``residual_max`` the largest ``|r_i|``).

Uncertainty. Linearised 1-sigma at the optimum: with J the Jacobian of r with respect to the
log-parameters, ``cov_log = s^2 (J^T J)^-1``, ``s^2 = RSS / (n - p)``, propagated to the
parameters as ``sigma_P = P sqrt(cov_log_PP)`` (plus the correlation coefficient of (b)). A
fitted parameter at a bound has no meaningful sigma (NaN; it is listed in ``at_bound``). A fixed
parameter has sigma 0, except ``dp_I`` of (c), whose sigma is the discretisation estimate
``|dp_I(level) - dp_I(level - 1)|`` of the membrane solve (``sigma_dp_I_kind``).

Straight segments. ``straight="exact"`` (default) evaluates the straight channel segments with
the exact duct resistance, as the first-principles network does, so only the junction law is
calibrated; ``straight="paper"`` uses the paper's shallow laws (105/4 overestimates the exact
parabolic resistance by 12 %), so the fitted constants also absorb that difference.

Storage (`store_fits`): ``/calibration/<run path without "runs/">/<method>`` with the fitted
values as attributes (SI, ``*_units`` attributes) and datasets ``dp``, ``Q``, ``Q_fit``, ``used``,
``residual`` at every stored point of the run; a new calibration of a run replaces the old group
of that run. The groups carry ``run_fidelity``, never ``fidelity``, so run scanners skip them.
"""
from __future__ import annotations

import contextlib
import json
import logging
import math
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import h5py
import numpy as np

from . import store
from .errors import InputError
from .params import Reduced
from .scene import Scene, scene_from_dict

log = logging.getLogger(__name__)

METHODS = ("a", "b", "c")
METHOD_TEXT = {"a": "L_eff fitted, dp_I from the scene",
               "b": "L_eff and dp_I fitted jointly",
               "c": "dp_I from a membrane-only solve (centre deflection = h0), then L_eff fitted"}
STRAIGHT = ("exact", "paper")
FEM_FIDELITIES = ("lubrication", "stokes")
#: the paper's constants (DESIGN.md §2), for comparison in reports
PAPER_L_EFF = 0.35e-3
PAPER_DP_I = 2.0e3
#: bounds of the fitted parameters (SI): L_eff in m, dp_I in Pa (inside `params.Reduced`'s ranges)
BOUNDS = {"L_eff": (1e-9, 1.0), "dp_I": (1.0, 1e9)}
#: mesh level of the membrane-only solve of method (c) (`fsi_knot.membrane.solver.window_mesh`)
MEMBRANE_LEVEL = 2
MIN_POINTS = 3
RESIDUAL_TEXT = "RMS of (Q_model - Q)/max|Q| over converged points with dp != 0"
UNCERTAINTY_TEXT = ("1-sigma, linearised: s^2 (J^T J)^-1 with s^2 = RSS/(n-p), J = d residual / d log(param), "
                    "sigma_P = P sqrt(cov_log_PP)")


# ------------------------------------------------------------------------------------------------
# data
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunCurve:
    """A stored first-principles curve: the run's scene and its points (SI)."""

    run: str                 # run path without the leading "runs/"
    scene: Scene
    fidelity: str
    level: int
    dp: np.ndarray           # Pa, every stored point
    Q: np.ndarray            # m^3/s
    converged: np.ndarray    # bool

    @property
    def used(self) -> np.ndarray:
        """Mask of the points a fit uses: converged, dp != 0, finite Q."""
        return self.converged & (self.dp != 0) & np.isfinite(self.Q) & np.isfinite(self.dp)


@dataclass
class CalibrationFit:
    """One calibration of the reduced model to one curve (SI units).

    ``L_eff`` (m), ``dp_I`` (Pa) and their 1-sigma ``sigma_*`` (see the module docstring);
    ``correlation`` of (L_eff, dp_I) for method (b), NaN otherwise; ``residual`` the RMS of the
    relative residual, ``residual_max`` its largest magnitude; ``dp``, ``Q``: all stored points of
    the run, ``used`` the mask of fitted points, ``Q_fit`` the fitted model at every ``dp``.
    """

    run: str
    method: str
    straight: str
    L_eff: float
    dp_I: float
    sigma_L_eff: float
    sigma_dp_I: float
    correlation: float
    residual: float
    residual_max: float
    n_points: int
    fitted: tuple[str, ...]
    success: bool
    message: str
    dp: np.ndarray
    Q: np.ndarray
    used: np.ndarray
    Q_fit: np.ndarray
    scene: Scene | None = field(default=None, repr=False)
    fidelity: str = ""
    level: int = -1
    at_bound: tuple[str, ...] = ()
    sigma_dp_I_kind: str = "fixed"
    membrane: dict = field(default_factory=dict)
    wall_time: float = 0.0

    @property
    def reduced(self) -> Reduced:
        return Reduced(dp_I=self.dp_I, L_eff=self.L_eff)

    def network(self):
        """The fitted `KnotNetwork` (same straight-segment law as the fit)."""
        from .reduced.network import KnotNetwork
        sc = self.scene
        return KnotNetwork(sc.knot, sc.device, sc.fluid, self.reduced, straight=self.straight)

    def curve(self, dp) -> np.ndarray:
        """Fitted Q (m^3/s) at pressures ``dp`` (Pa)."""
        return self.network().Q(np.asarray(dp, dtype=float))

    def as_dict(self, arrays: bool = True) -> dict:
        """JSON-ready dict (SI); NaN becomes null through `fsi_knot.cli.common.emit_json`."""
        d = {"run": self.run, "method": self.method, "description": METHOD_TEXT.get(self.method, ""),
             "straight": self.straight, "fidelity": self.fidelity, "level": self.level,
             "L_eff": self.L_eff, "dp_I": self.dp_I, "sigma_L_eff": self.sigma_L_eff, "sigma_dp_I": self.sigma_dp_I,
             "sigma_dp_I_kind": self.sigma_dp_I_kind, "correlation": self.correlation,
             "residual": self.residual, "residual_max": self.residual_max, "n_points": self.n_points,
             "fitted": list(self.fitted), "at_bound": list(self.at_bound), "success": self.success,
             "message": self.message, "L_eff_paper": PAPER_L_EFF, "dp_I_paper": PAPER_DP_I,
             "L_eff_over_paper": self.L_eff / PAPER_L_EFF, "membrane": self.membrane, "wall_time": self.wall_time}
        if arrays:
            d.update(dp=self.dp, Q=self.Q, Q_fit=self.Q_fit, used=self.used.astype(bool))
        return d


def _scene_of(group: h5py.Group) -> Scene:
    text = group.attrs.get("scene", "")
    if isinstance(text, bytes):
        text = text.decode()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"run {group.name}: stored scene is not valid TOML: {exc}") from None
    return scene_from_dict(data, source=text, default_name=str(group.attrs.get("scene_name", "scene")))


def _check_results(f: h5py.File, path) -> None:
    if f.attrs.get("format") != store.FORMAT:
        raise InputError(f"{path}: not an fsi-knot results file (format attribute missing)")


def _open(path, mode: str = "r") -> h5py.File:
    p = Path(path)
    if not p.is_file():
        raise InputError(f"results file {str(p)!r} does not exist")
    try:
        f = h5py.File(p, mode)
    except OSError as exc:
        raise InputError(f"{p}: cannot open as HDF5 ({exc})") from None
    try:
        _check_results(f, p)
    except InputError:
        f.close()
        raise
    return f


def _run_groups(f: h5py.File):
    """(path without 'runs/', group) of every run group runs/<scene>/<knot>/<tail>."""
    if "runs" not in f:
        return
    for s, sg in f["runs"].items():
        if not isinstance(sg, h5py.Group):
            continue
        for k, kg in sg.items():
            if not isinstance(kg, h5py.Group):
                continue
            for t, g in kg.items():
                if isinstance(g, h5py.Group) and "fidelity" in g.attrs:
                    yield f"{s}/{k}/{t}", g


def list_runs(path, fidelities: Sequence[str] = FEM_FIDELITIES) -> list[str]:
    """Run paths (without 'runs/') of the given fidelities in a results file, in file order."""
    with _open(path) as f:
        return [r for r, g in _run_groups(f) if str(g.attrs["fidelity"]) in fidelities]


def normalise_run(run: str) -> str:
    """'/runs/s/k/t', 'runs/s/k/t' or 's/k/t' -> 's/k/t'."""
    r = run.strip().strip("/")
    return r[len("runs/"):] if r.startswith("runs/") else r


def read_run(f_or_path, run: str) -> RunCurve:
    """Load one stored run (scene and points) from an open file or a path."""
    if not isinstance(f_or_path, h5py.File):
        with _open(f_or_path) as f:
            return read_run(f, run)
    f = f_or_path
    r = normalise_run(run)
    g = f.get("runs/" + r)
    if not isinstance(g, h5py.Group) or "fidelity" not in g.attrs or r.count("/") != 2:
        known = [p for p, _ in _run_groups(f)]
        raise InputError(f"run {run!r} not in {f.filename}; runs: {', '.join(known) if known else 'none'}")
    for name in ("dp", "Q"):
        if name not in g:
            raise InputError(f"run {r}: dataset {name!r} missing")
    n = int(g.attrs.get("n_done", g["dp"].shape[0]))
    n = min(n, g["dp"].shape[0], g["Q"].shape[0])
    dp = np.asarray(g["dp"][:n], dtype=float)
    Q = np.asarray(g["Q"][:n], dtype=float)
    conv = np.asarray(g["converged"][:n], dtype=bool) if "converged" in g else np.ones(n, bool)
    return RunCurve(run=r, scene=_scene_of(g), fidelity=str(g.attrs["fidelity"]),
                    level=int(g.attrs.get("level", -1)), dp=dp, Q=Q, converged=conv)


# ------------------------------------------------------------------------------------------------
# fitting
# ------------------------------------------------------------------------------------------------
def _network(scene: Scene, straight: str, L_eff: float, dp_I: float):
    from .reduced.network import KnotNetwork
    return KnotNetwork(scene.knot, scene.device, scene.fluid, Reduced(dp_I=dp_I, L_eff=L_eff), straight=straight)


def _model(scene: Scene, straight: str):
    """Q(dp; L_eff, dp_I) of the scene's knot (m^3/s)."""
    def Q(dp, L_eff, dp_I):
        return _network(scene, straight, L_eff, dp_I).Q(dp)
    return Q


def _derivative(f_plus, f_0, f_minus, h_plus, h_minus):
    """Difference quotient over steps +h_plus / -h_minus, one-sided where a side is infinite
    (beyond the conforming limit) or its step is zero (at a bound)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        c = (f_plus - f_minus) / (h_plus + h_minus)
        fwd = (f_plus - f_0) / h_plus if h_plus > 0 else np.full_like(f_0, np.nan)
        bwd = (f_0 - f_minus) / h_minus if h_minus > 0 else np.full_like(f_0, np.nan)
    return np.where(np.isfinite(c), c, np.where(np.isfinite(bwd), bwd, fwd))


def _implicit_jacobian(scene: Scene, straight: str, p: dict, names, dp, Qm, h: float = 1e-6) -> np.ndarray:
    """d Q_model(dp_i) / d log P by implicit differentiation of the explicit dp(Q; P).

    ``dQ/dlogP = -(d dp/d logP)|_Q / (d dp/dQ)|_P``, both by differences of ``KnotNetwork.dp``
    (explicit, no root find), so the Jacobian is accurate to ~1e-9 and cheap. Steps are kept
    inside `BOUNDS`.
    """
    net = _network(scene, straight, p["L_eff"], p["dp_I"])
    with np.errstate(invalid="ignore", over="ignore"):
        d0 = net.dp(Qm)
        dQ = _derivative(net.dp(Qm * (1 + h)), d0, net.dp(Qm * (1 - h)), h, h) / np.where(Qm != 0, Qm, 1.0)
        cols = []
        for nm in names:
            lo, hi = BOUNDS[nm]
            up, dn = min(p[nm] * math.exp(h), hi), max(p[nm] * math.exp(-h), lo)
            fp = _network(scene, straight, **{**p, nm: up}).dp(Qm) if up > p[nm] else d0
            fm = _network(scene, straight, **{**p, nm: dn}).dp(Qm) if dn < p[nm] else d0
            cols.append(-_derivative(fp, d0, fm, math.log(up / p[nm]), math.log(p[nm] / dn)) / dQ)
    J = np.column_stack(cols)
    return np.where(np.isfinite(J), J, 0.0)


def _starts(names, p0: dict, dp, Q, model) -> list[dict]:
    """Starting points: the given values and a few spread ones (the model is cheap)."""
    starts = [dict(p0)]
    if "L_eff" in names:
        for L in (0.1 * p0["L_eff"], 10.0 * p0["L_eff"]):
            starts.append({**p0, "L_eff": L})
    if "dp_I" in names:
        # Q(dp; dp_I, L) = dp_I F(dp/dp_I; L): the limit flow scales with dp_I. Start where the model's
        # flow at the largest |dp| is about the data's, and at a spread of dp_I values.
        k = int(np.argmax(np.abs(dp)))
        for s in (10.0, 100.0):
            starts.append({**p0, "dp_I": s * p0["dp_I"]})
        try:
            q1 = abs(model(dp[k:k + 1], p0["L_eff"], p0["dp_I"])[0])
            if q1 > 0 and abs(Q[k]) > 0:
                ratio = abs(Q[k]) / q1
                starts.append({**p0, "dp_I": p0["dp_I"] * ratio ** 1.5})
        except InputError:
            pass
    lo = {n: BOUNDS[n][0] for n in names}
    hi = {n: BOUNDS[n][1] for n in names}
    return [{n: (min(max(v, lo[n] * 1.0001), hi[n] / 1.0001) if n in names else v) for n, v in s.items()}
            for s in starts]


def fit_reduced(dp, Q, scene: Scene, fit: Sequence[str] = ("L_eff",), *, L_eff: float | None = None,
                dp_I: float | None = None, straight: str = "exact", multistart: bool = True) -> dict:
    """Least-squares fit of the reduced model to ``(dp, Q)`` for the knot/device/fluid of ``scene``.

    Parameters
    ----------
    dp, Q : array_like
        Applied pressures (Pa) and flows (m^3/s) to fit; the caller selects the points (no dp = 0).
    scene : Scene
        Knot, device and fluid of the model. Fixed parameter values default to ``scene.reduced``.
    fit : subset of ("L_eff", "dp_I")
        Parameters to fit (the others stay at ``L_eff`` / ``dp_I``, or the scene's values).
    L_eff, dp_I : float, optional
        Starting (fitted) or fixed (not fitted) values, m and Pa.
    straight : {"exact", "paper"}
        Straight-segment law of the model (see the module docstring).

    Returns
    -------
    dict with ``L_eff``, ``dp_I``, ``sigma_L_eff``, ``sigma_dp_I``, ``correlation``, ``residual``
    (RMS of ``(Q_model - Q)/max|Q|``), ``residual_max``, ``residuals``, ``Q_model``, ``at_bound``,
    ``success``, ``message``, ``cost``, ``nfev``.
    """
    from scipy.optimize import least_squares

    names = tuple(n for n in ("L_eff", "dp_I") if n in fit)
    if not names or len(names) != len(tuple(fit)):
        raise InputError(f"fit = {tuple(fit)!r}: must be a non-empty subset of ('L_eff', 'dp_I')")
    if straight not in STRAIGHT:
        raise InputError(f"straight = {straight!r}: must be 'exact' or 'paper'")
    dp = np.asarray(dp, dtype=float)
    Q = np.asarray(Q, dtype=float)
    if dp.shape != Q.shape or dp.ndim != 1:
        raise InputError("dp and Q must be 1D arrays of the same length")
    if np.any(dp == 0) or not (np.all(np.isfinite(dp)) and np.all(np.isfinite(Q))):
        raise InputError("fit points must have finite dp != 0 and finite Q")
    if dp.size < max(MIN_POINTS, len(names) + 1):
        raise InputError(f"{dp.size} usable point(s): need at least {max(MIN_POINTS, len(names) + 1)} to fit "
                         f"{', '.join(names)} with an uncertainty")
    scale = float(np.max(np.abs(Q)))
    if not scale > 0:
        raise InputError("all flows are zero: nothing to fit")
    p0 = {"L_eff": scene.reduced.L_eff if L_eff is None else float(L_eff),
          "dp_I": scene.reduced.dp_I if dp_I is None else float(dp_I)}
    model = _model(scene, straight)

    def unpack(x):
        p = dict(p0)
        p.update({n: float(np.clip(np.exp(v), *BOUNDS[n])) for n, v in zip(names, x)})
        return p

    cache = {}

    def predict(x):
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            p = unpack(x)
            cache[key] = (p, model(dp, p["L_eff"], p["dp_I"]))
        return cache[key]

    def resid(x):
        return (predict(x)[1] - Q) / scale

    def jac(x):
        p, Qm = predict(x)
        return _implicit_jacobian(scene, straight, p, names, dp, Qm) / scale

    lb = np.log([BOUNDS[n][0] for n in names])
    ub = np.log([BOUNDS[n][1] for n in names])
    best = None
    for start in (_starts(names, p0, dp, Q, model) if multistart else [p0]):
        x0 = np.clip(np.log([start[n] for n in names]), lb + 1e-9, ub - 1e-9)
        sol = least_squares(resid, x0, bounds=(lb, ub), method="trf", jac=jac, x_scale=1.0, xtol=1e-14, ftol=1e-14, gtol=1e-14, max_nfev=400)
        if best is None or sol.cost < best.cost * (1.0 - 1e-12):
            best = sol
    sol = best
    p = unpack(sol.x)
    r = sol.fun
    n, k = r.size, len(names)
    rss = float(r @ r)
    at_bound = tuple(nm for nm, v, a, b in zip(names, sol.x, lb, ub) if min(v - a, b - v) < 1e-6)
    sig = {"L_eff": 0.0, "dp_I": 0.0}
    corr = math.nan
    J = np.asarray(sol.jac, dtype=float)
    dof = n - k
    free = [i for i, nm in enumerate(names) if nm not in at_bound]
    if dof > 0 and free:
        s2 = rss / dof
        Jf = J[:, free]
        JtJ = Jf.T @ Jf
        cov_f = None
        if np.all(np.isfinite(JtJ)) and np.linalg.cond(JtJ) < 1e14:
            cov_f = s2 * np.linalg.inv(JtJ)
        cov = np.full((k, k), math.nan)
        if cov_f is not None:
            for a, ia in enumerate(free):
                for b, ib in enumerate(free):
                    cov[ia, ib] = cov_f[a, b]
        for i, nm in enumerate(names):
            sig[nm] = p[nm] * math.sqrt(cov[i, i]) if cov[i, i] >= 0 else math.nan
        if k == 2 and np.all(np.isfinite(cov)):
            corr = float(cov[0, 1] / math.sqrt(cov[0, 0] * cov[1, 1])) if cov[0, 0] > 0 and cov[1, 1] > 0 else math.nan
    else:
        for nm in names:
            sig[nm] = math.nan
    for nm in at_bound:
        sig[nm] = math.nan
    msg = str(sol.message)
    if at_bound:
        msg += "; at bound: " + ", ".join(f"{nm} = {p[nm]:.3g}" for nm in at_bound)
    return {"L_eff": p["L_eff"], "dp_I": p["dp_I"], "sigma_L_eff": sig["L_eff"], "sigma_dp_I": sig["dp_I"],
            "correlation": corr, "residual": math.sqrt(rss / n), "residual_max": float(np.max(np.abs(r))),
            "residuals": r.copy(), "Q_model": r * scale + Q, "at_bound": at_bound,
            "success": bool(sol.success) and not at_bound, "message": msg, "cost": float(sol.cost),
            "nfev": int(sol.nfev), "fitted": names}


# ------------------------------------------------------------------------------------------------
# method (c): the membrane alone
# ------------------------------------------------------------------------------------------------
_MEMBRANE_CACHE: dict = {}


@contextlib.contextmanager
def _quiet(name: str, level=logging.ERROR):
    lg = logging.getLogger(name)
    old = lg.level
    lg.setLevel(level)
    try:
        yield
    finally:
        lg.setLevel(old)


def membrane_dp_I(scene: Scene, level: int = MEMBRANE_LEVEL, compressed: str = "lower",
                  rtol: float = 1e-5) -> dict:
    """Membrane-only inflation pressure: uniform load (Pa) at which the window centre deflects by h0.

    The window is ``w_lower x w_upper`` (x across the lower channel), the scene's membrane with
    clamped edges, no contact obstacle, mesh `window_mesh(..., level)`. ``compressed`` is the
    channel the membrane is pushed into ("lower" for dp > 0; "upper" for dp < 0, load negative);
    its centre height h0 is the target. The root of ``log(|zeta_c(p)| / h0)`` in ``log p`` is
    bracketed by steps assuming ``zeta_c ~ p^(1/3)`` (stretching) and refined by Brent's method
    to ``rtol`` in p, with warm starts of the FvK solver.

    Returns
    -------
    dict: ``dp_I`` (Pa), ``h0`` (m), ``level``, ``solves``, ``max_slope`` and ``max_strain`` at
    the root, ``wall_time`` (s).
    """
    from scipy.optimize import brentq
    from .membrane.solver import MembraneSolver, window_mesh

    if compressed not in ("lower", "upper"):
        raise InputError(f"compressed = {compressed!r}: must be 'lower' or 'upper'")
    dev = scene.device
    h0 = dev.channel(compressed).height
    key = (dev.membrane, dev.lower.width, dev.upper.width, h0, compressed, int(level), rtol)
    if key in _MEMBRANE_CACHE:
        return dict(_MEMBRANE_CACHE[key])
    t0 = time.perf_counter()
    sign = 1.0 if compressed == "lower" else -1.0
    with _quiet("fsi_knot.membrane.solver"):
        solver = MembraneSolver(window_mesh(dev.lower.width, dev.upper.width, level), dev.membrane)
        last = {}
        count = [0]

        def g(s):
            res = solver.solve(sign * math.exp(s))
            count[0] += 1
            if not res.converged:
                raise RuntimeError(f"membrane solve did not converge at {math.exp(s):.4g} Pa")
            last[s] = res
            return math.log(max(sign * res.center_deflection, 1e-300) / h0)

        # start from twice the long-strip stretching estimate p = 64 E' tau h0^3 / (3 w^4), E' = E/(1-nu^2)
        # (paper §3.1 with beta >> 1; the clamped square window is stiffer than the strip)
        mem, w = dev.membrane, min(dev.lower.width, dev.upper.width)
        p_strip = 64.0 * mem.E / (1.0 - mem.nu**2) * mem.thickness * h0**3 / (3.0 * w**4)
        s = math.log(2.0 * p_strip)
        gs = g(s)
        lo = hi = None
        for _ in range(40):
            if gs < 0:
                lo = (s, gs)
                if hi is not None:
                    break
                s = s + min(max(-3.0 * gs, 0.2), 3.0) * 1.1     # zeta ~ p^(1/3): d log p = 3 d log zeta
            else:
                hi = (s, gs)
                if lo is not None:
                    break
                s = s - min(max(3.0 * gs, 0.2), 3.0) * 1.1
            if not (math.log(1e-3) < s < math.log(1e9)):
                raise RuntimeError("membrane_dp_I: no pressure in (1 mPa, 1 GPa) deflects the centre by h0")
            gs = g(s)
        if lo is None or hi is None:
            raise RuntimeError("membrane_dp_I: could not bracket the root")
        if lo[1] == 0.0:
            root = lo[0]
        elif hi[1] == 0.0:
            root = hi[0]
        else:
            root = brentq(g, lo[0], hi[0], xtol=rtol * 0.5, rtol=1e-12, maxiter=60)
        res = solver.solve(sign * math.exp(root))
        count[0] += 1
    out = {"dp_I": float(math.exp(root)), "h0": float(h0), "level": int(level), "compressed": compressed,
           "solves": count[0], "center_deflection": float(res.center_deflection), "max_slope": float(res.max_slope),
           "max_strain": float(res.max_strain), "num_dofs": int(res.num_dofs),
           "wall_time": time.perf_counter() - t0}
    if res.max_slope > 1.0:
        log.warning("membrane dp_I: max slope |grad zeta| = %.2f at the root: FvK (small slopes) is stretched",
                    res.max_slope)
    _MEMBRANE_CACHE[key] = dict(out)
    return out


# ------------------------------------------------------------------------------------------------
# one run, many runs
# ------------------------------------------------------------------------------------------------
def _failed(curve: RunCurve, method: str, straight: str, msg: str, fitted) -> CalibrationFit:
    nan = math.nan
    return CalibrationFit(run=curve.run, method=method, straight=straight, L_eff=nan, dp_I=nan, sigma_L_eff=nan,
                          sigma_dp_I=nan, correlation=nan, residual=nan, residual_max=nan,
                          n_points=int(curve.used.sum()), fitted=tuple(fitted), success=False, message=msg,
                          dp=curve.dp, Q=curve.Q, used=curve.used, Q_fit=np.full_like(curve.dp, nan),
                          scene=curve.scene, fidelity=curve.fidelity, level=curve.level)


def calibrate_curve(curve: RunCurve, methods: Iterable[str] = METHODS, straight: str = "exact",
                    membrane_level: int = MEMBRANE_LEVEL, membrane_check: bool = True) -> list[CalibrationFit]:
    """Fit the reduced model to one run by each of ``methods`` (see the module docstring).

    ``membrane_check``: for (c) also solve at ``membrane_level - 1`` (if >= 0) and report the
    difference as ``sigma_dp_I`` (discretisation). Raises `InputError` for fewer than 3 usable
    points or an unknown method; a membrane failure in (c) gives a fit with ``success=False``.
    """
    methods = list(methods)
    for m in methods:
        if m not in METHODS:
            raise InputError(f"method {m!r}: must be one of {', '.join(METHODS)}")
    if straight not in STRAIGHT:
        raise InputError(f"straight = {straight!r}: must be 'exact' or 'paper'")
    used = curve.used
    if used.sum() < MIN_POINTS:
        raise InputError(f"run {curve.run}: {int(used.sum())} usable point(s) (converged, dp != 0); "
                         f"need at least {MIN_POINTS}")
    dp, Q = curve.dp[used], curve.Q[used]
    sc = curve.scene
    fits = []
    for m in methods:
        t0 = time.perf_counter()
        mem = {}
        kind = "fixed"
        sig_dpI = 0.0
        if m == "a":
            names, kw = ("L_eff",), {}
        elif m == "b":
            names, kw = ("L_eff", "dp_I"), {}
            kind = "fit"
        else:
            k = int(np.argmax(np.abs(dp)))
            comp = "lower" if dp[k] > 0 else "upper"
            try:
                mem = membrane_dp_I(sc, level=membrane_level, compressed=comp)
                if membrane_check and membrane_level > 0:
                    coarse = membrane_dp_I(sc, level=membrane_level - 1, compressed=comp)
                    mem["dp_I_coarse"] = coarse["dp_I"]
                    mem["level_coarse"] = coarse["level"]
                    sig_dpI = abs(mem["dp_I"] - coarse["dp_I"])
                    kind = "discretisation"
                else:
                    sig_dpI, kind = math.nan, "none"
            except RuntimeError as exc:
                fits.append(_failed(curve, m, straight, f"membrane solve failed: {exc}", ("L_eff",)))
                continue
            names, kw = ("L_eff",), {"dp_I": mem["dp_I"]}
        r = fit_reduced(dp, Q, sc, names, straight=straight, **kw)
        Q_fit = _model(sc, straight)(curve.dp, r["L_eff"], r["dp_I"])
        fits.append(CalibrationFit(
            run=curve.run, method=m, straight=straight, L_eff=r["L_eff"], dp_I=r["dp_I"],
            sigma_L_eff=r["sigma_L_eff"], sigma_dp_I=r["sigma_dp_I"] if m == "b" else sig_dpI,
            correlation=r["correlation"], residual=r["residual"], residual_max=r["residual_max"],
            n_points=int(dp.size), fitted=names, success=r["success"], message=r["message"],
            dp=curve.dp, Q=curve.Q, used=used, Q_fit=Q_fit, scene=sc, fidelity=curve.fidelity,
            level=curve.level, at_bound=r["at_bound"], sigma_dp_I_kind=kind, membrane=mem,
            wall_time=time.perf_counter() - t0))
    return fits


def calibrate_file(path, runs: Sequence[str] | None = None, methods: Iterable[str] = METHODS,
                   straight: str = "exact", *, write: bool = True, membrane_level: int = MEMBRANE_LEVEL,
                   membrane_check: bool = True) -> list[CalibrationFit]:
    """Calibrate runs of a results file and (``write``) store the fits in it.

    ``runs``: run paths (with or without 'runs/'); default every lubrication/stokes run — those
    with fewer than 3 usable points are then skipped with a warning (an explicitly named one is
    an `InputError`, as are a missing file and an unknown run).
    """
    methods = list(methods)
    with _open(path) as f:
        explicit = runs is not None and len(runs) > 0
        names = [normalise_run(r) for r in runs] if explicit else \
            [r for r, g in _run_groups(f) if str(g.attrs["fidelity"]) in FEM_FIDELITIES]
        if not names:
            raise InputError(f"{path}: no lubrication or stokes run to calibrate")
        curves = [read_run(f, r) for r in names]
    fits = []
    for c in curves:
        if not explicit and c.used.sum() < MIN_POINTS:
            log.warning("run %s: %d usable point(s), skipped (need %d)", c.run, int(c.used.sum()), MIN_POINTS)
            continue
        fits += calibrate_curve(c, methods, straight, membrane_level=membrane_level, membrane_check=membrane_check)
    if not fits:
        raise InputError(f"{path}: no run has {MIN_POINTS} or more usable points")
    if write:
        store_fits(path, fits)
    return fits


# ------------------------------------------------------------------------------------------------
# HDF5
# ------------------------------------------------------------------------------------------------
def _attr(v):
    if isinstance(v, (tuple, list, dict)):
        return json.dumps(v)
    if isinstance(v, (bool, np.bool_)):
        return int(v)
    return v


def store_fits(path, fits: Sequence[CalibrationFit]) -> list[str]:
    """Write fits under /calibration/<run>/<method>, replacing any older calibration of each run."""
    prov = json.dumps(store.provenance())
    written = []
    with _open(path, "a") as f:
        root = f.require_group("calibration")
        root.attrs["residual_definition"] = RESIDUAL_TEXT
        root.attrs["uncertainty"] = UNCERTAINTY_TEXT
        root.attrs["layout"] = "calibration/<scene_id>/<knot>/<fidelity>_L<level>/<method>"
        for run in dict.fromkeys(fit.run for fit in fits):
            gpath = "calibration/" + run
            if gpath in f:
                del f[gpath]
            rg = f.require_group(gpath)
            rg.attrs["run"] = "runs/" + run
            rg.attrs["provenance"] = prov
            for fit in (x for x in fits if x.run == run):
                g = rg.create_group(fit.method)
                d = fit.as_dict(arrays=False)
                membrane = d.pop("membrane")
                d["run_fidelity"] = d.pop("fidelity")
                d["run_level"] = d.pop("level")
                d["run"] = "runs/" + run
                d["residual_definition"] = RESIDUAL_TEXT
                d["uncertainty"] = UNCERTAINTY_TEXT
                d["provenance"] = prov
                d["membrane"] = json.dumps(membrane)
                for k, v in d.items():
                    g.attrs[k] = _attr(v)
                for k, u in (("L_eff", "m"), ("dp_I", "Pa"), ("sigma_L_eff", "m"), ("sigma_dp_I", "Pa"),
                             ("L_eff_paper", "m"), ("dp_I_paper", "Pa"), ("residual", "1"),
                             ("residual_max", "1"), ("correlation", "1"), ("wall_time", "s")):
                    g.attrs[f"{k}_units"] = u
                store.write_dataset(g, "dp", fit.dp, "Pa")
                store.write_dataset(g, "Q", fit.Q, "m^3/s")
                store.write_dataset(g, "Q_fit", fit.Q_fit, "m^3/s")
                store.write_dataset(g, "used", fit.used.astype(np.int8), "1")
                scale = np.max(np.abs(fit.Q[fit.used])) if fit.used.any() else math.nan
                res = np.where(fit.used, (fit.Q_fit - fit.Q) / scale, math.nan)
                store.write_dataset(g, "residual", res, "1")
                written.append(g.name)
    return written


def read_calibration(path, run: str | None = None) -> list[dict]:
    """Stored fits as dicts (attributes decoded, datasets as arrays), optionally of one run."""
    out = []
    with _open(path) as f:
        if "calibration" not in f:
            return out
        want = normalise_run(run) if run else None

        def visit(name, obj):
            if isinstance(obj, h5py.Group) and "method" in obj.attrs:
                r = str(obj.attrs["run"])
                if want and normalise_run(r) != want:
                    return
                d = {}
                for k, v in obj.attrs.items():
                    if isinstance(v, bytes):
                        v = v.decode()
                    if k in ("fitted", "at_bound", "membrane") and isinstance(v, str):
                        v = json.loads(v)
                    d[k] = v.item() if isinstance(v, np.generic) else v
                for k in obj:
                    d[k] = obj[k][()]
                d["path"] = obj.name
                out.append(d)
        f["calibration"].visititems(visit)
    return out
