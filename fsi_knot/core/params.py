"""Scene parameters as frozen, self-validating dataclasses. SI units throughout.

Each field carries its dimension and allowed range in its metadata; `__post_init__` checks them,
so a bad value fails with one line naming the field, whether it came from a TOML scene
(`fsi_knot.scene`) or from Python. Defaults are the paper's devices (`docs/models/index.md`, "Scope,
coordinates and units").
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

import numpy as np

from . import units as U
from .errors import InputError

SHAPES = ("conforming", "rectangular")
EDGES = ("immovable", "sliding")
#: membrane laws: Föppl–von Kármán plate (moderate rotations, linear elasticity) and a thin
#: incompressible neo-Hookean membrane with bending (finite strain, follower pressure)
MEMBRANE_MODELS = ("fvk", "neo-hookean")
#: largest membrane pre-tension N0 (N/m): far above any elastic membrane's (the paper's PDMS sheet has
#: E tau / (1 - nu^2) = 56 N/m; a 100 um steel foil 2e7 N/m)
MAX_PRESTRESS = 1e6
#: the PDMS around the channels: rigid, or a linear plane-strain slab (docs/models/walls.md)
WALL_MODELS = ("rigid", "compliant")


def quantity(default, dim, *, gt=None, ge=None, lt=None, le=None, doc: str = ""):
    """A float field with a physical dimension and bounds (open: gt/lt, closed: ge/le)."""
    return field(default=default, metadata=dict(dim=dim, gt=gt, ge=ge, lt=lt, le=le, doc=doc))


def integer(default, *, ge=None, le=None, doc: str = ""):
    return field(default=default, metadata=dict(integer=True, ge=ge, le=le, doc=doc))


def choice(default, options, doc: str = ""):
    return field(default=default, metadata=dict(choices=tuple(options), doc=doc))


def field_meta(cls, name: str) -> dict:
    """The metadata (range, dimension, doc) of the field ``name`` of the dataclass ``cls``: one
    definition of an option's allowed values for the parsers that check it before any work."""
    return next(f.metadata for f in fields(cls) if f.name == name)


def range_text(meta: dict) -> str:
    """Human text of a field's allowed range, e.g. ``'(0, 0.01] m'``."""
    if "choices" in meta:
        return "one of " + ", ".join(repr(c) for c in meta["choices"])
    lo = meta.get("gt") if meta.get("gt") is not None else meta.get("ge")
    hi = meta.get("lt") if meta.get("lt") is not None else meta.get("le")
    left = "(" if meta.get("gt") is not None or lo is None else "["
    right = ")" if meta.get("lt") is not None or hi is None else "]"
    unit = "" if meta.get("integer") or meta.get("dim") in (None, U.DIMENSIONLESS) else " " + U.dim_name(meta["dim"])
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    return f"{left}{lo_s}, {hi_s}{right}{unit}"


def _short(value) -> str:
    """``%g`` of a number, or a shortened repr when it has no float value (a huge integer)."""
    try:
        return f"{value:g}"
    except (OverflowError, ValueError, TypeError):
        text = repr(value)
        return text if len(text) <= 24 else text[:10] + "..." + text[-6:]


def check_value(name: str, value: Any, meta: dict) -> None:
    """Raise `InputError` if ``value`` is outside the range described by ``meta``."""
    if "choices" in meta:
        if value not in meta["choices"]:
            raise InputError(f"{name} = {value!r}: must be {range_text(meta)}")
        return
    if meta.get("integer"):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise InputError(f"{name} = {value!r}: must be an integer in {range_text(meta)}")
    elif "dim" in meta:
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
            raise InputError(f"{name} = {value!r}: must be a number in {range_text(meta)}")
        try:
            finite = math.isfinite(value)
        except OverflowError:  # a Python integer beyond any float
            finite = False
        if not finite:
            raise InputError(f"{name} = {_short(value)}: must be finite, in {range_text(meta)}")
    else:
        return
    bad = (
        (meta.get("gt") is not None and not value > meta["gt"])
        or (meta.get("ge") is not None and not value >= meta["ge"])
        or (meta.get("lt") is not None and not value < meta["lt"])
        or (meta.get("le") is not None and not value <= meta["le"])
    )
    if bad:
        unit = (
            "" if meta.get("integer") or meta.get("dim") in (None, U.DIMENSIONLESS) else " " + U.dim_name(meta["dim"])
        )
        raise InputError(f"{name} = {_short(value)}{unit}: must be in {range_text(meta)}")


class Validated:
    """Mixin: validate every field against its metadata after construction."""

    section: ClassVar[str] = ""

    def __post_init__(self) -> None:
        for f in fields(self):  # type: ignore[arg-type]
            if getattr(self, f.name) is None and f.default is None:
                continue  # optional field left unset
            check_value(f"{self.section}.{f.name}" if self.section else f.name, getattr(self, f.name), f.metadata)

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)


PAPER_HEIGHT = {"conforming": 250e-6, "rectangular": 120e-6}


@dataclass(frozen=True)
class Channel(Validated):
    """One channel of a unit device: a straight segment, the window, a straight segment.

    ``height`` is the centre height h0; a conforming section has depth ``h0 (1 - 4 s^2 / w^2)``
    across the width, a rectangular one is uniform. ``length`` is the straight length L on each
    side of the window. A missing height takes the paper's value for the shape.
    """

    section: ClassVar[str] = "channel"
    shape: str = choice("conforming", SHAPES, "cross-section shape")
    width: float = quantity(0.96e-3, U.LENGTH, gt=0.0, le=0.1, doc="channel width w")
    height: float | None = quantity(None, U.LENGTH, gt=0.0, le=0.1, doc="centre height h0")
    length: float = quantity(1.0e-2, U.LENGTH, ge=0.0, le=10.0, doc="straight segment length L")

    def __post_init__(self) -> None:
        if self.height is None and self.shape in SHAPES:
            object.__setattr__(self, "height", PAPER_HEIGHT[self.shape])
        super().__post_init__()

    @property
    def area(self) -> float:
        """Cross-section area (m^2): 2/3 w h0 (parabolic) or w h0."""
        return (2.0 / 3.0 if self.shape == "conforming" else 1.0) * self.width * self.height

    def depth(self, s):
        """Channel depth h(s) (m) at transverse coordinate s (meaningful for |s| <= w/2).

        Uniform for a rectangle; the parabola is clipped at 0, so points a rounding error
        outside the side walls get depth 0 (conforming) or h0 (rectangular), never garbage.
        """
        s = np.asarray(s, dtype=float)
        if self.shape == "rectangular":
            return np.full_like(s, self.height)
        return np.clip(self.height * (1.0 - 4.0 * s**2 / self.width**2), 0.0, None)


@dataclass(frozen=True)
class Membrane(Validated):
    """PDMS membrane in the window: thickness tau, Young's modulus E, Poisson ratio nu.

    ``edges``: in-plane condition on the clamped edges, ``immovable`` (u = 0) or ``sliding``
    (only the normal in-plane displacement held). nu defaults to 0.5 (the paper gives none).
    ``model``: the membrane law (`MEMBRANE_MODELS`; ``docs/models/membrane.md``).
    ``prestress``: a uniform isotropic in-plane pre-tension N0 (N/m, a stress resultant) of the
    flat membrane, e.g. a residual tension of the bonded, clamped PDMS sheet. An assumption, not a
    value of the paper (which gives none): default 0. A compressive one (N0 < 0) would make the
    flat state buckle and is refused (``docs/models/membrane.md``, "Pre-stress").
    """

    section: ClassVar[str] = "membrane"
    thickness: float = quantity(35e-6, U.LENGTH, gt=0.0, le=1e-2, doc="thickness tau")
    E: float = quantity(1.2e6, U.PRESSURE, gt=0.0, le=1e12, doc="Young's modulus")
    nu: float = quantity(0.5, U.DIMENSIONLESS, gt=-1.0, le=0.5, doc="Poisson ratio")
    edges: str = choice("immovable", EDGES, "in-plane edge condition")
    model: str = choice("fvk", MEMBRANE_MODELS, "membrane law")
    prestress: float = quantity(0.0, U.TENSION, ge=0.0, le=MAX_PRESTRESS, doc="uniform in-plane pre-tension N0")

    @property
    def bending_stiffness(self) -> float:
        """B = E tau^3 / (12 (1 - nu^2)) (N m)."""
        return self.E * self.thickness**3 / (12.0 * (1.0 - self.nu**2))

    @property
    def stretching_stiffness(self) -> float:
        """Plane-stress membrane stiffness E tau / (1 - nu^2) (N/m)."""
        return self.E * self.thickness / (1.0 - self.nu**2)


@dataclass(frozen=True)
class Fluid(Validated):
    """Newtonian liquid (water at room temperature by default)."""

    section: ClassVar[str] = "fluid"
    viscosity: float = quantity(0.9e-3, U.VISCOSITY, gt=0.0, le=1e3, doc="dynamic viscosity eta")
    density: float = quantity(1000.0, U.DENSITY, gt=0.0, le=1e5, doc="density rho")


# Tube length for Rc = 0.5 R0 with the paper's conforming channel (the paper: Rc ≈ 0.5 R0):
# Lc = 0.5 (105/4) L pi a^4 / (8 w h0^3) = 0.214757 m (independent of viscosity), rounded.
PAPER_TUBE_LENGTH = 0.21476


@dataclass(frozen=True)
class Tube(Validated):
    """Connector tube at each channel end: Hagen-Poiseuille, Rc = 8 eta Lc / (pi a^4)."""

    section: ClassVar[str] = "tube"
    radius: float = quantity(0.5e-3, U.LENGTH, gt=0.0, le=0.1, doc="inner radius a")
    length: float = quantity(PAPER_TUBE_LENGTH, U.LENGTH, ge=0.0, le=100.0, doc="length Lc")


@dataclass(frozen=True)
class Reduced(Validated):
    """Constants of the paper's reduced model: inflation pressure dp_I and fitted length L_eff."""

    section: ClassVar[str] = "reduced"
    dp_I: float = quantity(2.0e3, U.PRESSURE, gt=0.0, le=1e9, doc="inflation pressure dp_I")
    L_eff: float = quantity(0.35e-3, U.LENGTH, gt=0.0, le=1.0, doc="effective junction length L_eff")


@dataclass(frozen=True)
class Walls(Validated):
    """The PDMS slab around the straight channel segments (``docs/models/walls.md``).

    ``model``: ``rigid`` (the walls do not move) or ``compliant`` (each channel's cross-section
    is a cavity in a linear plane-strain slab, loaded by the channel pressure). ``E`` and ``nu``
    of the slab: None means the membrane's (the one source of those defaults is `Membrane`; use
    `elastic`). The slab, in the device's coordinates (membrane plane ``y = 0``): PDMS of
    ``upper_thickness`` above the membrane plane (the upper slab, free top face) and
    ``lower_thickness`` below it (the lower slab, bonded to a rigid glass slide), ``slab_width``
    across each channel (centred on it, free side faces). ``window``: with compliant walls, the
    PDMS block round the window and the meshed margins deforms as well, in 3D
    (`fsi_knot.walls.block`); False keeps it rigid (the straight segments alone are compliant).
    """

    section: ClassVar[str] = "walls"
    model: str = choice("rigid", WALL_MODELS, "wall model")
    E: float | None = quantity(None, U.PRESSURE, gt=0.0, le=1e12, doc="slab Young's modulus (None: the membrane's)")
    nu: float | None = quantity(None, U.DIMENSIONLESS, gt=-1.0, le=0.5, doc="slab Poisson ratio (None: the membrane's)")
    upper_thickness: float = quantity(4e-3, U.LENGTH, gt=0.0, le=1.0, doc="PDMS above the membrane plane")
    lower_thickness: float = quantity(4e-3, U.LENGTH, gt=0.0, le=1.0, doc="PDMS below it, down to the glass")
    slab_width: float = quantity(10e-3, U.LENGTH, gt=0.0, le=1.0, doc="slab width across a channel")
    window: bool = choice(True, (True, False), "compliant: the block round the window and margins deforms too")

    @property
    def compliant(self) -> bool:
        return self.model == "compliant"

    @property
    def window_compliant(self) -> bool:
        """Whether the block round the window and the meshed margins deforms (`window`)."""
        return self.compliant and self.window

    def elastic(self, membrane: "Membrane") -> tuple[float, float]:
        """(E, nu) of the slab: its own values, or the membrane's where they are None."""
        return (membrane.E if self.E is None else self.E, membrane.nu if self.nu is None else self.nu)

    def check_fits(self, upper: "Channel", lower: "Channel") -> None:
        """`InputError` unless a compliant slab holds both channels (thicker than their heights,
        wider than their widths)."""
        if not self.compliant:
            return
        for name, slab, ch, side in (
            ("upper_thickness", self.upper_thickness, upper, "upper"),
            ("lower_thickness", self.lower_thickness, lower, "lower"),
        ):
            if not slab > ch.height:
                raise InputError(f"walls.{name} = {slab:g} m: must exceed the {side} channel's height {ch.height:g} m")
        wmax = max(upper.width, lower.width)
        if not self.slab_width > 2 * wmax:
            raise InputError(
                f"walls.slab_width = {self.slab_width:g} m: must exceed twice the channel width {wmax:g} m"
            )


@dataclass(frozen=True)
class Device:
    """A unit device: upper (expanding when pressurised first) and lower channel, membrane, tubes.

    In knot notation the odd channel of a unit is ``upper`` and the even one ``lower``
    (letters: A, C, ... upper; B, D, ... lower).
    """

    upper: Channel = field(default_factory=Channel)
    lower: Channel = field(default_factory=Channel)
    membrane: Membrane = field(default_factory=Membrane)
    tube: Tube = field(default_factory=Tube)
    walls: Walls = field(default_factory=Walls)

    def __post_init__(self) -> None:
        self.walls.check_fits(self.upper, self.lower)

    @property
    def symmetric(self) -> bool:
        """True when both channels are identical (then flow reversal is a relabelling)."""
        return self.upper == self.lower

    def channel(self, side: str) -> Channel:
        return self.upper if side == "upper" else self.lower

    @classmethod
    def paper(cls, shape: str = "conforming") -> "Device":
        """The paper's unit device with both channels of ``shape``."""
        check_value("shape", shape, dict(choices=SHAPES))
        ch = Channel(shape=shape)
        return cls(upper=ch, lower=ch)

    @classmethod
    def paper_rectifier(cls) -> "Device":
        """The paper's direction-dependent resistor: rounded channel A over rectangular channel B."""
        return cls(upper=Channel(shape="conforming"), lower=Channel(shape="rectangular"))


@dataclass(frozen=True)
class PressureSweep(Validated):
    """Applied pressures dp (Pa): ``points`` values evenly spaced in [min, max], or explicit ``values``."""

    section: ClassVar[str] = "pressure"
    min: float = quantity(0.0, U.PRESSURE, ge=-1e8, le=1e8, doc="lowest applied pressure")
    max: float = quantity(40e3, U.PRESSURE, ge=-1e8, le=1e8, doc="highest applied pressure")
    points: int = integer(41, ge=1, le=100000, doc="number of pressures")
    values: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.values is not None:
            vals = tuple(float(v) for v in self.values)
            if not vals:
                raise InputError("pressure.values: must list at least one pressure")
            for v in vals:
                check_value("pressure.values", v, fields(self)[0].metadata)
            object.__setattr__(self, "values", vals)
        elif self.max < self.min:
            raise InputError(f"pressure.max = {self.max:g} Pa: must be >= pressure.min = {self.min:g} Pa")

    @property
    def dp(self) -> np.ndarray:
        if self.values is not None:
            return np.array(self.values)
        return np.linspace(self.min, self.max, self.points)

    @property
    def dp_max(self) -> float:
        return float(np.max(np.abs(self.dp)))


#: the two channels of a unit device
SIDES = ("upper", "lower")
#: the fluid rungs the coupled junction solves (cheapest first), and every fidelity a scene may name
COUPLED_FIDELITIES = ("lubrication", "stokes", "navier-stokes")
#: the fluid rungs a junction law is tabulated with (linear channels: unit solves)
KNOT_FIDELITIES = ("lubrication", "stokes")
#: the fluid rungs a knot of several units is solved with directly
KNOT_SOLVE_FIDELITIES = ("lubrication", "stokes", "navier-stokes")
FIDELITIES = ("reduced", *COUPLED_FIDELITIES, "auto")
#: the mesh level of the coupled junction (numerics.level, study levels)
MAX_LEVEL = 6
LEVEL_META = dict(integer=True, ge=0, le=MAX_LEVEL)
COUPLING_METHODS = ("constant", "aitken", "iqn-ils")
STOKES_SOLVERS = ("auto", "reuse", "mumps", "iterative")


@dataclass(frozen=True)
class Numerics(Validated):
    """How a scene is solved: fidelity, mesh level, coupling and solver options.

    ``margin``: meshed channel length beyond the window on each side (m); None = the wider of the
    two channel widths (see the margin sensitivity test). ``eps_gap``: the membrane keeps at least
    this fraction of the local depth open. ``tol``: relative coupling tolerance on the deflection
    and on Q. ``Q_tol``: with ``fidelity = "auto"``, the accepted relative error in Q.
    """

    section: ClassVar[str] = "numerics"
    fidelity: str = choice("stokes", FIDELITIES, "model fidelity")
    level: int = integer(0, ge=0, le=MAX_LEVEL, doc="mesh refinement level")
    margin: float | None = quantity(None, U.LENGTH, gt=0.0, le=1.0, doc="meshed length beyond the window")
    eps_gap: float = quantity(0.02, U.DIMENSIONLESS, gt=0.0, lt=1.0, doc="residual gap fraction")
    coupling: str = choice("iqn-ils", COUPLING_METHODS, "coupling acceleration")
    tol: float = quantity(1e-6, U.DIMENSIONLESS, gt=0.0, lt=0.1, doc="coupling tolerance")
    max_iterations: int = integer(60, ge=1, le=10000, doc="coupling iterations per point")
    substeps: int = integer(1, ge=0, le=3, doc="failed point: retry levels of pressure sub-stepping (4^k steps)")
    ns_retry: str = choice(
        "unsteady", ("unsteady", "substeps"), "navier-stokes: a failed first attempt continues in time or in dp"
    )
    unsteady_budget: float = quantity(
        0.0, U.TIME, ge=0.0, le=1e6, doc="unsteady rung: wall time of a point's integration (0: no limit)"
    )
    omega: float = quantity(0.5, U.DIMENSIONLESS, gt=0.0, le=1.5, doc="(initial) relaxation")
    reuse: int = integer(8, ge=0, le=100, doc="IQN-ILS: previous points whose history is kept")
    stokes_solver: str = choice("auto", STOKES_SOLVERS, "Stokes linear solver (auto: LU below 150k dofs)")
    mesh: str = choice("layered", ("layered", "unstructured"), "stokes mesh: extruded layers or gmsh tets")
    wall_correction: bool = choice(True, (True, False), "lubrication side-wall correction")
    Q_tol: float = quantity(0.02, U.DIMENSIONLESS, gt=0.0, lt=1.0, doc="auto fidelity: error budget in Q")
