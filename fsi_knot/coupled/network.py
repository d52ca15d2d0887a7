"""The single-junction knot [12] as a lumped network around the two meshed parts.

See `docs/models/network.md`, "Ports and the lumped network".

Flow order for dp > 0: inlet -> tube -> straight (L - m) of the upper channel -> meshed upper part
(R_upper) -> straight -> tube -> tube -> straight of the lower channel -> meshed lower part
(R_lower) -> straight -> tube -> outlet (p = 0). The straight lengths use the exact duct
resistance of their section (`fsi_knot.fluid.duct`), the tubes Hagen-Poiseuille. With rigid walls
everything is linear, so either sign of dp works unchanged (dp < 0 runs the same network
backwards). With compliant walls (`[walls] model = "compliant"`) each straight length is a
`fsi_knot.walls.segment.StraightSegment` whose drop depends on its gauge pressure: Q is then the
root of the chain's inlet pressure (`_solve_chain`), with the lower of the two ports at gauge 0
(the pressurised end is the inlet for dp > 0, the outlet for dp < 0).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from ..core.errors import InputError, SolverError
from ..core.knots import Knot
from ..core.params import Device, Fluid
from ..fluid.duct import duct_resistance
from ..reduced.laws import tube_resistance
from ..walls.segment import StraightSegment

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PortPressures:
    """Network solution for given meshed-part resistances (SI)."""

    Q: float
    upper_in: float
    upper_out: float
    lower_in: float
    lower_out: float
    #: False: a coupling iterate's projected chain (`JunctionNetwork.solve` with ``project``),
    #: whose drops do not sum to dp: not a solution, only a bounded evaluation
    exact: bool = True

    @property
    def dp_upper(self) -> float:
        return self.upper_in - self.upper_out

    @property
    def dp_lower(self) -> float:
        return self.lower_in - self.lower_out


@dataclass(frozen=True)
class JunctionNetwork:
    """Lumped resistances (Pa s/m^3) of the unmeshed parts of a [12] knot."""

    R_tube: float
    R_straight_upper: float  # one straight length L - m of the upper channel (undeformed)
    R_straight_lower: float
    #: compliant walls: the straight length L - m of each channel (upper, lower); None: rigid
    segments: tuple | None = None

    @classmethod
    def build(cls, device: Device, fluid: Fluid, margin_upper: float, margin_lower: float) -> "JunctionNetwork":
        """``margin_*``: meshed length beyond the window of each channel (m)."""
        for side, m in (("upper", margin_upper), ("lower", margin_lower)):
            L = device.channel(side).length
            if m > L:
                raise InputError(f"numerics.margin = {m:g} m: must not exceed channel.{side}.length = {L:g} m")
        segments = None
        if device.walls.compliant:
            segments = tuple(
                StraightSegment(
                    device.channel(side), device.walls, fluid, device.channel(side).length - m, device.membrane, side
                )
                for side, m in (("upper", margin_upper), ("lower", margin_lower))
            )
        return cls(
            R_tube=tube_resistance(device.tube, fluid),
            R_straight_upper=duct_resistance(device.upper, fluid, device.upper.length - margin_upper),
            R_straight_lower=duct_resistance(device.lower, fluid, device.lower.length - margin_lower),
            segments=segments,
        )

    def straight(self, side: str):
        """The straight length of ``side``: a `StraightSegment` (compliant walls) or None (rigid)."""
        if self.segments is None:
            return None
        return self.segments[0] if side == "upper" else self.segments[1]

    @property
    def R_lumped(self) -> float:
        """Everything but the meshed parts: 4 tubes and 4 straight lengths."""
        return 4 * self.R_tube + 2 * self.R_straight_upper + 2 * self.R_straight_lower

    def solve(
        self,
        dp: float,
        R_upper: float,
        R_lower: float,
        offset_upper: float = 0.0,
        offset_lower: float = 0.0,
        project: bool = False,
    ) -> PortPressures:
        """Flow and port pressures for applied pressure ``dp`` (Pa) and meshed parts whose drops are
        ``R Q + offset`` (Pa s/m^3, Pa; offset 0: a resistance; an affine law: the linearisation of
        a nonlinear channel). ``project``: where no flow keeps the compliant chain inside its
        segments' tables (a `SolverError` otherwise), return the projected chain (`_project_chain`,
        ``exact`` False) instead: a coupling iterate then still has bounded drops and loads."""
        if self.segments is not None:
            chain = [("upper", R_upper, offset_upper), ("lower", R_lower, offset_lower)]
            try:
                Q, ports = _solve_chain(self, dp, chain)
                exact = True
            except SolverError as exc:
                if not project:
                    raise
                Q, ports = _project_chain(self, dp, chain)
                exact = False
                log.info("compliant chain projected onto the segments' tables (Q %.4g m^3/s): %s", Q, exc)
            (ui, uo), (li, lo) = ports
            return PortPressures(Q, ui, uo, li, lo, exact)
        Q = (dp - offset_upper - offset_lower) / (self.R_lumped + R_upper + R_lower)
        ui = dp - Q * (self.R_tube + self.R_straight_upper)
        uo = ui - (Q * R_upper + offset_upper)
        li = uo - Q * (self.R_straight_upper + 2 * self.R_tube + self.R_straight_lower)
        lo = li - (Q * R_lower + offset_lower)
        return PortPressures(Q, ui, uo, li, lo)


@dataclass(frozen=True)
class KnotPath:
    """The lumped network of a knot of identical units: its 2N channels in flow order, each
    with a tube and a straight length at both ends of its meshed part (as in `JunctionNetwork`,
    which is the case N = 1), in series. See `docs/models/network.md`, "Knots".

    Each channel is traversed from its inlet port to its outlet port in flow order; a unit's
    junction is symmetric under that reversal, so the choice only fixes which end is "in".
    """

    knot: Knot
    network: JunctionNetwork

    def lumped(self, side: str) -> float:
        """Tubes and straight lengths of one channel (Pa s/m^3)."""
        rs = self.network.R_straight_upper if side == "upper" else self.network.R_straight_lower
        return 2.0 * (self.network.R_tube + rs)

    def solve(self, dp: float, R: dict) -> tuple[float, list[PortPressures]]:
        """Q and every unit's port pressures for applied ``dp`` (Pa) and the meshed parts'
        resistances ``R[(unit, side)]`` (Pa s/m^3); the outlet is at p = 0."""
        net = self.network
        if net.segments is not None:
            Q, ports = _solve_chain(net, dp, [(side, R[(u, side)], 0.0) for u, side in self.knot.order])
            at = dict(zip(self.knot.order, ports))
            return Q, [PortPressures(Q, *at[(u, "upper")], *at[(u, "lower")]) for u in range(self.knot.n_units)]
        total = sum(self.lumped(side) + R[(u, side)] for u, side in self.knot.order)
        Q = dp / total
        p = dp
        ports: dict = {}
        for u, side in self.knot.order:
            rs = net.R_straight_upper if side == "upper" else net.R_straight_lower
            p_in = p - Q * (net.R_tube + rs)
            p_out = p_in - Q * R[(u, side)]
            ports[(u, side)] = (p_in, p_out)
            p = p_out - Q * (rs + net.R_tube)
        units = [PortPressures(Q, *ports[(u, "upper")], *ports[(u, "lower")]) for u in range(self.knot.n_units)]
        return Q, units


def _solve_chain(net: JunctionNetwork, dp: float, channels: list) -> tuple[float, list]:
    """Q and each channel's meshed (inlet, outlet) pressures for a chain of ``channels`` =
    [(side, R, offset), ...] in flow order, each with a tube and a compliant straight length at
    both ends (`JunctionNetwork.segments`), under the applied ``dp`` (Pa). The lower port is at
    gauge 0 for the walls; pressures are returned with the outlet at 0, as for rigid walls."""
    from scipy.optimize import brentq

    p0 = max(0.0, -dp)  # gauge pressure of the outlet: the lower port is at atmospheric pressure

    def walk(Q: float):
        """Meshed-part pressures walking upstream from the outlet at ``p0``; +-inf where a
        segment leaves its table: every pressure of the walk grows with Q, so a pressure above
        the table (or a flow that needs an inlet pressure above it) means Q too large (+inf),
        below it Q too small (-inf). The sign is the pressure's, not the flow's: an iterate's
        offsets (a staged channel law, ``Q R + c``) may take the walk below the table at a
        positive Q (measured: the top rung's -40 kPa rectifier point, where +inf there made the
        jump at Q = 0 the "root" at every halving of its step)."""
        p = p0
        out = []
        seg = None

        def outside(p_out: float) -> int:
            """+1 above the segment's table, -1 below it, 0 inside (or no table)."""
            t = getattr(seg, "table", None)
            return 0 if t is None or t.lo <= p_out <= t.hi else (1 if p_out > t.hi else -1)

        def through(p_out: float) -> float:
            if outside(p_out):  # also at Q = 0 (a zero drop is not checked)
                raise InputError("outside the table")
            return p_out + seg.drop(Q, p_out)

        try:
            for side, R, c in reversed(channels):
                seg = net.straight(side)
                p += Q * net.R_tube
                p = through(p)
                p_out = p
                p = p + Q * R + c
                p_in = p
                p = through(p)
                p += Q * net.R_tube
                out.append((p_in, p_out))
        except InputError:  # p: the segment's outlet end; inside, the inlet a flow needs is beyond
            return (outside(p) or (1 if Q > 0 else -1)) * math.inf, None
        return p, out[::-1]

    if dp == 0 and all(c == 0 for _, _, c in channels):
        return 0.0, [(0.0, 0.0)] * len(channels)
    target = p0 + dp
    rigid = sum(
        2 * net.R_tube + R + 2 * (net.R_straight_upper if side == "upper" else net.R_straight_lower)
        for side, R, _ in channels
    )
    offsets = sum(c for _, _, c in channels)
    guess = (dp - offsets) / rigid
    f = lambda Q: walk(Q)[0] - target  # increasing in Q
    step = max(abs(guess), abs(dp) / rigid, 1e-18)
    a = b = guess
    for _ in range(60):  # expand a bracket [a, b] around the rigid guess
        if f(b) >= 0:
            break
        a, b = b, b + step
        step *= 2
    step = max(abs(guess), abs(dp) / rigid, 1e-18)
    for _ in range(60):
        if f(a) <= 0:
            break
        a, b = a - step, a
        step *= 2
    # no such flow is a failed solve, not bad input: the meshed parts' laws come from a coupling
    # iterate (a channel's staged step), which may ask for what no flow through the chain gives
    fa, fb = f(a), f(b)
    if not (fa <= 0 <= fb):
        raise SolverError(f"dp = {dp:g} Pa: no flow through the compliant-wall chain matches it")
    # the flows whose walk stays in the tables are an interval (each pressure grows with Q):
    # bisect into it until both ends are in, then Brent (which the infinities would mislead)
    for _ in range(200):
        if math.isfinite(fa) and math.isfinite(fb) or b - a <= 1e-16 * max(abs(a), abs(b), 1e-30):
            break
        m = 0.5 * (a + b)
        fm = f(m)
        if fm <= 0:
            a, fa = m, fm
        else:
            b, fb = m, fm
    if not (math.isfinite(fa) and math.isfinite(fb)):
        raise SolverError(
            f"dp = {dp:g} Pa: no flow through the compliant-wall chain matches it (near Q = {0.5 * (a + b):.3g} "
            "m^3/s a straight segment leaves its table)"
        )
    Q = brentq(f, a, b, xtol=1e-16, rtol=1e-13, maxiter=200)
    p_in, ports = walk(Q)
    # brentq's "root" may be where a segment leaves its table (f jumps to inf there): the chain's
    # drop then falls short of dp (or the walk fails just beyond)
    if ports is None or not abs(p_in - target) <= 1e-6 * max(abs(target), abs(dp)):
        raise SolverError(
            f"dp = {dp:g} Pa: no flow through the compliant-wall chain matches it (Q = {Q:.3g} m^3/s takes a "
            "straight segment out of its table)"
        )
    shift = -p0
    return Q, [(pi + shift, po + shift) for pi, po in ports]


def _project_chain(net: JunctionNetwork, dp: float, channels: list) -> tuple[float, list]:
    """`_solve_chain`'s walk with every segment's pressures held inside its table: the outlet-end
    pressure a segment sees is clipped to the table, and a flow that needs an inlet pressure
    beyond it gets the table's end. The walk's inlet pressure is then continuous and strictly
    increasing in Q (the tubes' ``Q Rc``), so one Q matches ``dp`` whatever the meshed parts'
    offsets. The channels' pressures returned are clipped to the tables too: their drops, and
    the load they give the membrane, stay within the pressures the walls are tabulated for.

    Not a solution of the chain where a clip acts (the drops then do not follow the segments'
    laws): the evaluation of a coupling iterate whose staged channel laws no flow through the
    chain serves (each pins its own flux where dQ/d(drop) is small), which would otherwise fail
    the iterate. Where `_solve_chain` has a solution no clip acts and both agree (tested)."""
    from scipy.optimize import brentq

    p0 = max(0.0, -dp)

    def clip(p: float, t) -> float:
        return min(max(p, t.lo), t.hi)

    def end(seg, Q: float, p_out: float) -> float:
        """The inlet-end pressure of ``seg`` carrying Q, its outlet end clipped to the table."""
        t = seg.table
        pc = clip(p_out, t)
        try:
            return pc + seg.drop(Q, pc)
        except InputError:  # the inlet pressure Q needs is beyond the table
            return t.hi if Q > 0 else t.lo

    def walk(Q: float):
        p, out = p0, []
        for side, R, c in reversed(channels):
            seg = net.straight(side)
            p = end(seg, Q, p + Q * net.R_tube)
            p_out = p
            p_in = clip(p + Q * R + c, seg.table)
            p = end(seg, Q, p + Q * R + c)
            p += Q * net.R_tube
            out.append((p_in, p_out))
        return p, out[::-1]

    target = p0 + dp
    f = lambda Q: walk(Q)[0] - target
    scale = max(abs(dp), 1.0) / (4 * net.R_tube)  # a flow at which the tubes alone drop |dp|
    a, b = -scale, scale
    for _ in range(200):
        if f(a) <= 0:
            break
        a *= 2
    for _ in range(200):
        if f(b) >= 0:
            break
        b *= 2
    Q = brentq(f, a, b, xtol=1e-18, rtol=1e-13, maxiter=200)
    _, ports = walk(Q)
    return Q, [(pi - p0, po - p0) for pi, po in ports]
