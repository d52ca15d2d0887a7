"""Partitioned fixed-point acceleration for ``x = G(x)`` (G: fluid + network -> load -> membrane).

Three accelerators share one interface (`Accelerator.update(x, x_tilde) -> next x`):

``constant``
    ``x+ = x + omega r`` with the residual ``r = G(x) - x``.
``aitken``
    dynamic relaxation (Irons-Tuck / Küttler-Wall): ``omega_k = -omega_{k-1} r_{k-1}·Δr / |Δr|^2``.
``iqn-ils``
    interface quasi-Newton with an inverse Jacobian from least squares (Degroote et al. 2009):
    with columns ``V = [Δr_i]``, ``W = [Δx̃_i]`` (x̃ = G(x)), ``c = argmin |V c + r|`` and
    ``x+ = x̃ + W c``. Columns from the last ``reuse`` pressure points are kept (history reuse
    across neighbouring points) and near-dependent columns are dropped by QR filtering.

A `Bounds` projection keeps every iterate admissible (the membrane never crosses the walls): the
map iterated is ``P(G(x))``.
Convergence uses the relative change of ``x`` and of a scalar output (the flow rate Q). Where the
map fails at an iterate (a channel or the membrane finds no solution there), the step from the
last iterate it evaluated is halved (`CouplingOptions.retreats`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..core.errors import InputError, SolverError
from ..core.params import Numerics, check_value, field_meta

_NUMERICS = Numerics()
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CouplingOptions:
    """Options of the partitioned iteration; defaults and ranges are those of `Numerics`
    (`from_numerics` takes a scene's), except the IQN-ILS internals below.

    method : acceleration, one of `COUPLING_METHODS`.
    tol : relative tolerance on the change of x (|r| / max(|x̃|, x_scale)) and of Q.
    max_iterations : iterations per pressure point before it is declared not converged.
    omega : constant relaxation factor, and the first factor of Aitken / IQN-ILS.
    reuse : IQN-ILS: number of previous pressure points whose history is kept.
    filter_eps : IQN-ILS QR filter: drop columns with |R_ii| < filter_eps * |R|_max.
    filter_kind : what ``filter_eps`` is relative to: ``"max"`` the largest |R_ii| (QR1), or
        ``"column"`` the column's own norm (QR2, Haelterman et al. 2016: a test of linear
        dependence that keeps the small columns of the last iterations).
    max_columns : IQN-ILS: cap on stored columns (oldest dropped first).
    stall_window : stop early (not converged, "stagnated") when the best residual of the last
        ``stall_window`` iterations is no better than 0.8 x the best before them; 0 disables.
        Converging iterations gain far more than 20 % per window; a residual floor (e.g. a
        contact set that keeps switching) gains nothing, so this only saves futile work.
    floor : a stagnated iteration whose residual floor is at most ``floor`` and whose scalar
        output (Q) has settled, spreading by at most ``max(tol, floor_q)`` (relative) over the
        whole stall window, is converged in Q: it is accepted, with the floor and the spread in
        its message (the spread is the point's iteration error in Q). A contact line that moves
        by a dof between iterations makes such a floor in the deflection (measured 1.7e-5 to
        2.6e-4 with the neo-Hookean membrane on a channel floor) while Q stays within 1e-6
        (lubrication) to 5e-5 (Stokes, and the rectifier's compressed channel); 0 disables.
    floor_q : the largest Q spread accepted at a floor (1e-4: twenty times below the level-0
        discretisation error of Q, docs/models/speed-accuracy.md "Speed and accuracy").
    retreats : where the map fails at an iterate (a `SolverError`: e.g. a Navier–Stokes channel
        with no steady state it reaches on the membrane an accelerated step proposes), evaluate
        it again half-way back to the last iterate that succeeded, at most ``retreats`` times;
        0 fails the point at the first failure. A box-bounded iterate stays admissible, since
        the segment between two admissible iterates is.
    restart_growth : IQN-ILS: when an iteration's residual exceeds ``restart_growth`` times the
        point's first one, the columns reused from earlier points are dropped (they describe maps
        the point has left: the updates they gave made it worse) and the point goes on with its
        own; 0 never drops them. (Relative to the first residual, not the smallest: a quasi-Newton
        residual may rise a little near convergence, with columns that serve.)
    """

    method: str = _NUMERICS.coupling
    tol: float = _NUMERICS.tol
    max_iterations: int = _NUMERICS.max_iterations
    omega: float = _NUMERICS.omega
    reuse: int = _NUMERICS.reuse
    filter_eps: float = 1e-10
    filter_kind: str = "max"
    max_columns: int = 40
    stall_window: int = 15
    floor: float = 1e-3
    floor_q: float = 1e-4
    retreats: int = 2
    restart_growth: float = 0.0

    def __post_init__(self):
        for name, key in (
            ("method", "coupling"),
            ("tol", "tol"),
            ("max_iterations", "max_iterations"),
            ("omega", "omega"),
            ("reuse", "reuse"),
        ):
            check_value(f"numerics.{key}", getattr(self, name), field_meta(Numerics, key))
        if self.filter_kind not in ("max", "column"):
            raise InputError(f"coupling filter_kind = {self.filter_kind!r}: must be 'max' or 'column'")
        if not (isinstance(self.retreats, int) and self.retreats >= 0):
            raise InputError(f"coupling retreats = {self.retreats!r}: must be an integer >= 0")
        if not (self.restart_growth == 0 or self.restart_growth >= 1):
            raise InputError(f"coupling restart_growth = {self.restart_growth!r}: 0 (off) or >= 1")

    @classmethod
    def from_numerics(cls, numerics: Numerics) -> "CouplingOptions":
        """The coupling options of a scene's ``[numerics]``."""
        return cls(
            method=numerics.coupling,
            tol=numerics.tol,
            max_iterations=numerics.max_iterations,
            omega=numerics.omega,
            reuse=numerics.reuse,
        )


class Accelerator:
    """Base: constant under-relaxation."""

    def __init__(self, options: CouplingOptions):
        self.opt = options
        self.omega = options.omega

    def start_point(self) -> None:
        """Called before the first iteration of every pressure point."""

    def update(self, x: np.ndarray, x_tilde: np.ndarray) -> np.ndarray:
        return x + self.omega * (x_tilde - x)

    def drop_reused(self) -> bool:
        """Forget what was learnt at earlier points; whether there was anything to forget."""
        return False

    def state(self) -> dict:
        """What was learnt from earlier points, between points: ``{name: array}`` (what
        `restore` takes back; a checkpoint of an unsteady point stores it)."""
        return {"omega": np.array(float(self.omega))}

    def restore(self, state) -> None:
        """Put back a `state` (between points)."""
        self.omega = float(state["omega"])


class Aitken(Accelerator):
    def start_point(self) -> None:
        # restart from the last factor (bounded): neighbouring points have similar dynamics
        self._r_prev = None
        self.omega = float(np.clip(abs(self.omega), 0.05, 1.0))

    def update(self, x, x_tilde):
        r = x_tilde - x
        if self._r_prev is not None:
            dr = r - self._r_prev
            denom = float(dr @ dr)
            if denom > 0:
                self.omega = float(np.clip(-self.omega * float(self._r_prev @ dr) / denom, -2.0, 2.0))
                if abs(self.omega) < 1e-3:
                    self.omega = 1e-3 if self.omega >= 0 else -1e-3
        self._r_prev = r.copy()
        return x + self.omega * r


class IQNILS(Accelerator):
    def __init__(self, options: CouplingOptions):
        super().__init__(options)
        self._V: list[list[np.ndarray]] = []  # per point: list of Δr columns
        self._W: list[list[np.ndarray]] = []  # per point: list of Δx̃ columns

    def start_point(self) -> None:
        self._r_prev = self._xt_prev = None
        self._V.append([])
        self._W.append([])
        keep = self.opt.reuse + 1
        self._V, self._W = self._V[-keep:], self._W[-keep:]

    def _matrices(self):
        V = [v for pt in self._V for v in pt]
        W = [w for pt in self._W for w in pt]
        # newest first, capped
        V, W = V[::-1][: self.opt.max_columns], W[::-1][: self.opt.max_columns]
        if not V:
            return None, None
        V, W = np.column_stack(V), np.column_stack(W)
        # at most as many columns as unknowns (the newest): more are dependent, and R not square
        V, W = V[:, : V.shape[0]], W[:, : W.shape[0]]
        while V.shape[1]:
            Q, R = np.linalg.qr(V, mode="reduced")
            d = np.abs(np.diag(R))
            ref = np.linalg.norm(V, axis=0) if self.opt.filter_kind == "column" else max(d.max(), 1e-300)
            bad = np.nonzero(d < self.opt.filter_eps * ref)[0]
            if not bad.size:
                return (Q, R), W
            V, W = np.delete(V, bad[0], axis=1), np.delete(W, bad[0], axis=1)
        return None, None

    def update(self, x, x_tilde):
        r = x_tilde - x
        if self._r_prev is not None:
            self._V[-1].append(r - self._r_prev)
            self._W[-1].append(x_tilde - self._xt_prev)
        self._r_prev, self._xt_prev = r.copy(), x_tilde.copy()
        qr, W = self._matrices()
        if qr is None:
            return x + self.omega * r
        Q, R = qr
        c = np.linalg.solve(R, -(Q.T @ r))
        return x_tilde + W @ c

    def drop_reused(self) -> bool:
        if not any(self._V[:-1]):
            return False
        self._V, self._W = self._V[-1:], self._W[-1:]
        return True

    @property
    def columns(self) -> int:
        return sum(len(p) for p in self._V)

    def state(self) -> dict:
        """The secant columns of the points kept: ``counts`` per point, ``V`` and ``W`` one row
        per column (oldest point first)."""
        n = next((len(v) for pt in self._V for v in pt), 0)
        rows = {k: [v for pt in cols for v in pt] for k, cols in (("V", self._V), ("W", self._W))}
        out = {k: np.array(v, float) if v else np.zeros((0, n)) for k, v in rows.items()}
        return {**super().state(), "counts": np.array([len(p) for p in self._V], int), **out}

    def restore(self, state) -> None:
        super().restore(state)
        counts = np.asarray(state["counts"], int)
        edges = np.concatenate([[0], np.cumsum(counts)])
        self._V, self._W = (
            [[np.array(r, float) for r in np.asarray(state[k])[a:b]] for a, b in zip(edges[:-1], edges[1:])]
            for k in ("V", "W")
        )


def make_accelerator(options: CouplingOptions) -> Accelerator:
    return {"constant": Accelerator, "aitken": Aitken, "iqn-ils": IQNILS}[options.method](options)


@dataclass
class Bounds:
    """Box constraints ``lower <= x <= upper`` (arrays or None) applied to every iterate."""

    lower: np.ndarray | None = None
    upper: np.ndarray | None = None

    def project(self, x: np.ndarray) -> np.ndarray:
        if self.lower is not None:
            x = np.maximum(x, self.lower)
        if self.upper is not None:
            x = np.minimum(x, self.upper)
        return x


@dataclass
class IterationRecord:
    """One coupling iteration: residual norms and the scalar output."""

    iteration: int
    residual: float  # |G(x) - x| / max(|G(x)|, scale)
    q_change: float  # |Q_k - Q_{k-1}| / |Q_k|
    Q: float
    omega: float


@dataclass
class FixedPointResult:
    x: np.ndarray
    converged: bool
    iterations: int
    history: list[IterationRecord] = field(default_factory=list)
    output: object = None
    message: str = ""
    retreats: int = 0  # halved steps where the map failed (`CouplingOptions.retreats`)


def _evaluate(G, x: np.ndarray, x_good: np.ndarray | None, retreats: int):
    """``(x, G(x), halvings)``: where G fails at x and an earlier iterate ``x_good`` succeeded,
    G at ``x_good + (x - x_good) / 2**j`` for the first j <= ``retreats`` where it does not."""
    for j in range(retreats + 1):
        try:
            return x, G(x), j
        except SolverError as exc:
            if x_good is None or j == retreats:
                raise
            log.info("coupling: the map failed at an iterate (%s); halving the step back to the last good one", exc)
            x = x_good + 0.5 * (x - x_good)


def solve_fixed_point(
    G: Callable[[np.ndarray], tuple[np.ndarray, float, object]],
    x0: np.ndarray,
    accelerator: Accelerator,
    options: CouplingOptions,
    bounds: Bounds | None = None,
    x_scale: float = 0.0,
    callback: Callable[[IterationRecord], None] | None = None,
    accept: Callable[[object], bool] | None = None,
) -> FixedPointResult:
    """Iterate ``x̃, Q, out = G(x)`` until |x̃ - x| and the change of Q are below ``options.tol``.

    ``x_scale`` is an absolute floor for the norm of x (so that x ≈ 0 at tiny loads converges).
    ``accept(out)``: a further condition on the map's output for convergence (e.g. a nonlinear
    channel solved inexactly inside the map must have converged too).
    Non-finite outputs stop the iteration and return ``converged=False`` with the history. A map
    that raises `SolverError` at an iterate is retried on the segment back to the last iterate it
    evaluated (``options.retreats`` halvings); where that fails too, or at the first iterate, the
    iteration stops with ``converged=False`` and the error in its message.
    """
    accelerator.start_point()
    bounds = bounds or Bounds()
    x = bounds.project(np.asarray(x0, dtype=float).copy())
    history: list[IterationRecord] = []
    Q_prev = None
    out = None
    x_good, halved = None, 0

    def result(x, converged, k, message, earlier=""):
        if halved:
            message += f" ({halved} {earlier}coupling step(s) halved where the map failed)"
        return FixedPointResult(x, converged, k, history, out, message, halved)

    for k in range(1, options.max_iterations + 1):
        try:
            x, (x_tilde, Q, out), j = _evaluate(G, x, x_good, options.retreats)
        except SolverError as exc:
            tried = f" after {options.retreats} halvings of the step" if x_good is not None and options.retreats else ""
            x_last = x_good if x_good is not None else x
            return result(x_last, False, k - 1, f"evaluation failed{tried}: {exc}", earlier="earlier ")
        halved += j
        x_good = x
        if not (np.all(np.isfinite(x_tilde)) and np.isfinite(Q)):
            return result(x, False, k, "non-finite coupling output")
        # the map iterated is the projected one, x = P(G(x)): a membrane held off a wall by a
        # contact penalty passes the bound by its penetration, which no iterate can remove
        x_tilde = bounds.project(x_tilde)
        res = float(np.linalg.norm(x_tilde - x) / max(np.linalg.norm(x_tilde), x_scale, 1e-300))
        dq = float("inf") if Q_prev is None else abs(Q - Q_prev) / max(abs(Q), 1e-300)
        rec = IterationRecord(k, res, dq, float(Q), float(accelerator.omega))
        history.append(rec)
        if callback:
            callback(rec)
        growth = options.restart_growth
        if growth and k > 1 and res > growth * history[0].residual and accelerator.drop_reused():
            log.debug("coupling iteration %d: residual %.2e grew; columns of earlier points dropped", k, res)
        if res < options.tol and (dq < options.tol or res < 1e-2 * options.tol) and (accept is None or accept(out)):
            return result(x_tilde, True, k, "converged")
        w = options.stall_window
        if w and k >= 2 * w:
            recent = min(h.residual for h in history[-w:])
            before = min(h.residual for h in history[:-w])
            if recent > 0.8 * before:
                Qs = np.array([h.Q for h in history[-w:]])
                spread = float(np.ptp(Qs) / max(np.abs(Qs).mean(), 1e-300))
                if (
                    recent <= options.floor
                    and spread <= max(options.tol, options.floor_q)
                    and (accept is None or accept(out))
                ):
                    return result(
                        x_tilde,
                        True,
                        k,
                        f"converged in Q (spread {spread:.1e} over the last {w} iterations); the deflection "
                        f"stalls at a residual floor of {recent:.1e} (a contact line moving by a dof)",
                    )
                return result(
                    x_tilde,
                    False,
                    k,
                    f"stagnated at residual {recent:.2e} after {k} iterations " f"(no 20 % gain in the last {w})",
                )
        Q_prev = Q
        x = bounds.project(accelerator.update(x, x_tilde))
    return result(x_tilde, False, options.max_iterations, f"not converged in {options.max_iterations} iterations")
