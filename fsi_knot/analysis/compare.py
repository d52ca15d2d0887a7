"""The paper's experiments from first principles: predict first, then fit one constant to one printed
measurement (`fsi-knot compare-experiments`, ``docs/experiments.md``, "First principles beside the
paper").

1. **Predict** every quoted value with the scene's stated constants (E = 1.2 MPa, τ = 35 µm) on one
   rung (`Rung`: fluid, membrane law, walls, level; `choose_rung`, where ``auto``'s choice enters),
   each knot solved directly along a pressure sweep (`Curves`), every point with its estimated
   numerical error (`point_error`) and every prediction with its rung (`Row.rung`).
2. **Calibrate** one constant (`CONSTANTS`: E, τ, or a membrane pre-stress N0) on one printed
   measurement (default the rectifier's Q- = -6.8 ml/min; an ``inferred`` entry is refused:
   `target_entry`) by secant steps (`calibrate_constant`, `calibrate`), with its uncertainty from the
   target's printed precision through the local slope (`Calibration`), then predict every other
   value with it.
3. Beside them: the reduced model (paper constants), the actuation pressures with fitted slopes over
   several ranges (`fit_range_rows`), and the junction's relaxation time against the time-dependent
   experiments' periods (`relaxation`).

Knots of several units are solved by `fsi_knot.coupled.knot.CoupledKnot`, which takes linear fluids
only and no compliant block round the window: their rung is capped (`Rung.for_knot`) and every row
says which rung made it.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from ..core import units as U
from ..core.errors import InputError, SolverError
from ..core.knots import Knot
from ..core.params import KNOT_FIDELITIES, MAX_PRESTRESS, MEMBRANE_MODELS, WALL_MODELS
from ..core.scene import Scene
from ..results.comparison import RUNGLESS
from .experiments import (
    FIT_FRACTIONS,
    PaperValue,
    Row,
    calibration_targets,
    fit_range_rows,
    load_experiments,
    predictions,
    printed_precision,
    reduced_flow,
    reduced_predictions,
    rig_response,
    series_outflow,
    with_spreads,
)

log = logging.getLogger(__name__)

ML_UNIT = "ml/min"
ML_MIN = U.parse_unit(ML_UNIT)[0]
#: the constants one calibration may fit: name -> (what, unit for people)
CONSTANTS = {
    "E": ("the membrane's Young's modulus (the walls keep the scene's)", "MPa"),
    "tau": ("the membrane's thickness", "um"),
    "prestress": ("the membrane's uniform in-plane pre-tension N0 (stated: none)", "N/m"),
}
#: the default calibration target: the rectifier's plateau at -40 kPa (§5.2), printed as -6.8 ml/min
DEFAULT_TARGET = "rectifier_limit_minus"
#: the numbered knots solved by default: [12] and [1234] (actuation pressures, §2.4), the peristaltic
#: knots [12], [1342], [135642] (§5.1)
DEFAULT_KNOTS = ("[12]", "[1234]", "[1342]", "[135642]")
#: the rectifier's sweep (kPa, each sign): the yields' amplitudes 5, 10, 20, 40 and 30 on the way
RECTIFIER_GRID = (5.0, 10.0, 20.0, 30.0, 40.0)
#: a numbered knot's sweep to 40 kPa (kPa): the fit ranges 2, 4, 8 kPa of `FIT_FRACTIONS` hold samples
CURVE_GRID = (2.0, 4.0, 8.0, 12.0, 16.0, 20.0, 25.0, 30.0, 35.0, 40.0)
#: ... and beyond, for the peristaltic knots (the rig's compliance reaches 50-90 kPa behind a
#: flow-limiting knot: `PeristalticSetup.p_stall` = 100 kPa)
RIG_GRID = (50.0, 60.0, 70.0, 80.0, 90.0)
#: the pressure (Pa) of the point with the membrane held flat that gives a knot's initial slope
SLOPE_DP = 100.0
#: the block round the window left rigid (a knot of several units): its effect on Q, measured on the
#: conforming [12], lubrication L0, against the straight-segment-only walls (docs/models/walls.md,
#: "The window's walls": +1.0 % at 10 kPa, +15.5 % at 40 kPa), as c dp^p through those two points
WINDOW_WALLS_POINTS = ((10e3, 0.010), (40e3, 0.155))


# ----------------------------------------------------------------------------------------------
# the data file
# ----------------------------------------------------------------------------------------------
def shipped_experiments():
    """The paper's quoted values from the shipped ``fsi_knot/data/experiments.toml``
    (`fsi_knot.analysis.experiments.load_experiments`); `InputError` (one line) if the file is
    missing, not a file or not UTF-8 text, as an install that lost or damaged it would leave it."""
    from ..core.resources import experiments_text

    where = "the shipped data file fsi_knot/data/experiments.toml"
    fix = "reinstall fsi-knot (pip install -e .) or restore the file from git"
    try:
        text = experiments_text()
    except FileNotFoundError:
        raise InputError(f"{where} is missing: {fix}") from None
    except IsADirectoryError:
        raise InputError(f"{where} is a directory, not the data file: {fix}") from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{where} is not UTF-8 text (byte {exc.start}): {fix}") from None
    except OSError as exc:
        raise InputError(f"{where} cannot be read ({exc.strerror or exc}): {fix}") from None
    return load_experiments(text)


def target_entry(ex, entry_id: str) -> PaperValue:
    """The calibration target: a measured, printed number of the data file. `InputError` for an
    unknown id, for a value inferred through a model (kind ``inferred``: it would fit the model to
    another model) and for anything that is not a printed measurement."""
    ids = {e.id: e for e in ex}
    if entry_id not in ids:
        allowed = ", ".join(e.id for e in calibration_targets(ex))
        raise InputError(f"--target {entry_id!r}: no such entry in experiments.toml (printed measurements: {allowed})")
    e = ids[entry_id]
    if e.kind == "inferred":
        raise InputError(
            f"--target {entry_id!r}: inferred through the paper's reduced model, not printed; a constant is "
            "calibrated only on printed measurements"
        )
    if e not in calibration_targets(ex):
        raise InputError(f"--target {entry_id!r}: not a printed measured number (source {e.source}, kind {e.kind})")
    return e


# ----------------------------------------------------------------------------------------------
# the rung
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Rung:
    """What a prediction is made with: the fluid rung, the membrane law, the walls and the mesh
    level; ``window``: with compliant walls, whether the block round the window deforms too."""

    fluid: str
    membrane: str
    walls: str
    level: int
    window: bool = True

    @property
    def name(self) -> str:
        walls = self.walls if self.walls == "rigid" or self.window else "compliant-segments"
        return f"{self.fluid}/{self.membrane}/{walls} L{self.level}"

    def as_dict(self) -> dict:
        return {**dataclasses.asdict(self), "name": self.name}

    def apply(self, scene: Scene) -> Scene:
        """The scene solved on this rung."""
        dev = scene.device
        dev = dataclasses.replace(
            dev,
            membrane=dataclasses.replace(dev.membrane, model=self.membrane),
            walls=dataclasses.replace(dev.walls, model=self.walls, window=self.window),
        )
        return scene.replace(device=dev, numerics=scene.numerics.replace(fidelity=self.fluid, level=self.level))

    def for_knot(self, knot: str) -> "Rung":
        """The rung a knot can be solved on: a knot of several units takes a linear fluid
        (`KNOT_FIDELITIES`: Navier-Stokes becomes Stokes) and the straight segments' walls only
        (`fsi_knot.coupled.knot.CoupledKnot` has no compliant block round the windows)."""
        if Knot.parse(knot).n_units == 1:
            return self
        fluid = self.fluid if self.fluid in KNOT_FIDELITIES else "stokes"
        return dataclasses.replace(self, fluid=fluid, window=False)


def choose_rung(
    scene: Scene, fidelity: str = "auto", membrane: str = "auto", walls: str = "auto", level: int | None = None
) -> tuple[Rung, dict]:
    """The rung of a comparison, and how it was chosen: each part as given, or ``auto``'s choice for
    the scene (`fsi_knot.analysis.fidelity.resolve_auto`, for the scene's sweep). The one place
    where `auto` enters."""
    from .fidelity import resolve_auto

    for name, v, allowed in (
        ("--fidelity", fidelity, ("auto", "lubrication", "stokes", "navier-stokes")),
        ("--membrane", membrane, ("auto", *MEMBRANE_MODELS)),
        ("--walls", walls, ("auto", *WALL_MODELS)),
    ):
        if v not in allowed:
            raise InputError(f"{name} = {v!r}: must be one of {', '.join(allowed)}")
    info = {"requested": {"fidelity": fidelity, "membrane": membrane, "walls": walls, "level": level}}
    if "auto" in (fidelity, membrane, walls):
        resolved, choice = resolve_auto(scene.replace(numerics=scene.numerics.replace(fidelity="auto")))
        info["auto"] = choice.as_dict() if choice is not None else {}
        auto_fluid = resolved.numerics.fidelity
        if auto_fluid == "reduced":  # the reduced model meets the budget: the cheapest FEM rung
            auto_fluid = "lubrication"
        fidelity = auto_fluid if fidelity == "auto" else fidelity
        membrane = resolved.device.membrane.model if membrane == "auto" else membrane
        walls = resolved.device.walls.model if walls == "auto" else walls
        if level is None:
            level = resolved.numerics.level
    rung = Rung(fidelity, membrane, walls, 0 if level is None else int(level), scene.device.walls.window)
    info["rung"] = rung.as_dict()
    return rung, info


# ----------------------------------------------------------------------------------------------
# the constant
# ----------------------------------------------------------------------------------------------
def stated_constant(scene: Scene, name: str) -> float:
    """The scene's value of the constant ``name`` (SI)."""
    m = scene.device.membrane
    if name == "E":
        return m.E
    if name == "tau":
        return m.thickness
    if name == "prestress":
        return m.prestress
    raise InputError(f"--constant {name!r}: must be one of {', '.join(CONSTANTS)}")


def with_constant(scene: Scene, name: str, value: float) -> Scene:
    """The scene with the constant ``name`` at ``value`` (SI). E is the membrane's: the walls keep
    their modulus (the scene's walls.E, or the membrane's stated E when it is None), so that a
    fitted E changes the membrane only. ``prestress``: the membrane's N0 (N/m)."""
    dev = scene.device
    if name == "E":
        E_walls, _ = dev.walls.elastic(dev.membrane)
        dev = dataclasses.replace(
            dev,
            membrane=dataclasses.replace(dev.membrane, E=float(value)),
            walls=dataclasses.replace(dev.walls, E=float(E_walls)),
        )
    elif name == "tau":
        dev = dataclasses.replace(dev, membrane=dataclasses.replace(dev.membrane, thickness=float(value)))
    elif name == "prestress":
        dev = dataclasses.replace(dev, membrane=dataclasses.replace(dev.membrane, prestress=float(value)))
    else:
        raise InputError(f"--constant {name!r}: must be one of {', '.join(CONSTANTS)}")
    return scene.replace(device=dev)


def prestress_scale(scene: Scene, dp: float) -> float:
    """The pre-stress N0 (N/m) comparable to the tension the membrane's own stretching carries at
    the pressure ``|dp|`` (Pa): the long clamped strip's in its stretching limit, ``T = (C dp² w² /
    24)^(1/3)`` (`fsi_knot.membrane.reference.strip_beta_stretching_limit`: T = β² B / w²), C = E τ /
    (1 − ν²), w the narrower channel. N0 = T at that pressure cuts the strip's deflection by 1.47:
    the start of a pre-stress calibration (15 N/m for the paper's membrane at 40 kPa)."""
    m, dev = scene.device.membrane, scene.device
    w = min(dev.upper.width, dev.lower.width)
    return (m.stretching_stiffness * dp**2 * w**2 / 24.0) ** (1.0 / 3.0)


def with_modulus(scene: Scene, E: float) -> Scene:
    """The scene with the membrane's Young's modulus ``E`` (Pa), everything else (walls too) unchanged."""
    dev = scene.device
    return scene.replace(device=dataclasses.replace(dev, membrane=dataclasses.replace(dev.membrane, E=float(E))))


# ----------------------------------------------------------------------------------------------
# numerical error of a point
# ----------------------------------------------------------------------------------------------
def discretisation_error(scene: Scene, rung: Rung, dp: float, summary: dict | None = None) -> float:
    """The rung's own error in Q at ``|dp|`` from the trade-off data
    (``fsi_knot/data/tradeoff_summary.json``: its error against the grid-convergence reference of
    the Stokes levels at the ladder pressures 2, 10, 40 kPa, per section shape): the worst judged
    error at the ladder pressures up to the first one at or above ``|dp|``, the worse of the two
    channels' shapes. A Navier-Stokes level without a judged error takes the Stokes level's (the
    same meshes and elements: inertia adds no discretisation of its own). NaN where no data exist."""
    from .fidelity import load_summary

    data = summary if summary is not None else load_summary()
    worst = math.nan
    for shape in {scene.device.upper.shape, scene.device.lower.shape}:
        entries = data.get(shape, {})
        names = [f"{rung.fluid}_L{rung.level}"]
        if rung.fluid == "navier-stokes":
            names.append(f"stokes_L{rung.level}")
        for name in names:
            e = _ladder_error(entries.get(name), dp)
            if math.isfinite(e):
                worst = e if not math.isfinite(worst) else max(worst, e)
                break
    return worst


def _ladder_error(entry: dict | None, dp: float) -> float:
    if not entry:
        return math.nan
    points = entry.get("points")
    if not points:
        e = entry.get("error")
        return float(e) if isinstance(e, (int, float)) and math.isfinite(e) else math.nan
    ladder = sorted({p["dp"] for p in points})
    cover = next((p for p in ladder if p >= abs(dp) * (1 - 1e-9)), ladder[-1])
    judged = [p["error"] for p in points if p["dp"] <= cover and p.get("state", "judged") == "judged"]
    judged = [e for e in judged if isinstance(e, (int, float)) and math.isfinite(e)]
    return max(judged) if judged else math.nan


def window_walls_effect(dp: float) -> float:
    """Estimated relative change of Q at ``|dp|`` by the block round the window, left rigid in a
    knot of several units (`WINDOW_WALLS_POINTS`, a power law through the two measured points)."""
    (p1, e1), (p2, e2) = WINDOW_WALLS_POINTS
    p = math.log(e2 / e1) / math.log(p2 / p1)
    return e1 * (abs(dp) / p1) ** p


def point_error(scene: Scene, rung: Rung, dp: float, Q: float, max_slope: float, summary: dict | None = None) -> dict:
    """Estimated relative error in Q of a solved point (SI): the rung's discretisation error
    (`discretisation_error`) plus the effect of every correction the rung leaves off, from the
    measured effect laws of `fsi_knot.analysis.validity` at the point's own abscissa: inertia
    (`inertia_effect` of the window Reynolds number of Q) without Navier-Stokes, finite strain
    (`finite_strain_effect` of the point's membrane slope) with FvK, compliant walls
    (`walls_effect` at dp) with rigid walls, and the block round the window
    (`window_walls_effect`) with the straight segments' walls only. The parts add (an upper bound
    where they partly cancel). The laws were fitted to effects below ``FIT_WINDOW[1]`` (20 %): a
    part beyond it is an extrapolation, listed in ``"extrapolated"``, and enters the total at most
    at 100 % (a correction that changes Q by more is no error estimate, only a sign that the rung
    does not describe the point). Returns ``{"total", part: value, "unknown": [...],
    "extrapolated": [...]}``; a part whose estimate is not available is NaN, listed in
    ``"unknown"`` and left out of the total."""
    from .validity import (
        FIT_WINDOW,
        finite_strain_effect,
        inertia_effect,
        inertia_shapes,
        reduced_reynolds,
        walls_effect,
    )

    parts = {"discretisation": discretisation_error(scene, rung, dp, summary)}
    shapes = inertia_shapes(scene)
    if rung.fluid != "navier-stokes" and math.isfinite(Q):
        parts["inertia"] = inertia_effect(reduced_reynolds(scene, Q), shapes)
    if rung.membrane == "fvk":
        parts["finite_strain"] = finite_strain_effect(max_slope, shapes) if math.isfinite(max_slope) else math.nan
    if rung.walls == "rigid":
        parts["walls"] = walls_effect(scene, dp)
    elif not rung.window:
        parts["window_walls"] = window_walls_effect(dp)
    known = [min(v, 1.0) for v in parts.values() if math.isfinite(v)]
    out: dict = {k: float(v) for k, v in parts.items()}
    out["total"] = float(sum(known)) if known else math.nan
    out["unknown"] = [k for k, v in parts.items() if not math.isfinite(v)]
    out["extrapolated"] = [
        k for k, v in parts.items() if k != "discretisation" and math.isfinite(v) and v > FIT_WINDOW[1]
    ]
    return out


# ----------------------------------------------------------------------------------------------
# the solved points
# ----------------------------------------------------------------------------------------------
#: the columns of a stored point (`fsi_knot.results.comparison` writes them)
POINT_FIELDS = (
    "knot",
    "rung",
    "constant",
    "value",
    "dp",
    "Q",
    "converged",
    "unsteady",
    "Q_rms",
    "coupling_iterations",
    "wall_time",
    "max_slope",
    "max_strain",
    "contact_fraction",
    "volume",
    "error",
    "error_parts",
    "message",
    "kind",
)


def membrane_volume(maps) -> float:
    """The volume (m^3) the membrane sweeps from its plane, ``∫ ζ dA`` over its P1 vertex values
    (`fsi_knot.coupled.junction.MembraneMaps`; the units of a knot side by side: their sum)."""
    pts, cells, z = np.asarray(maps.points), np.asarray(maps.cells), np.asarray(maps.zeta)
    if not len(cells):
        return 0.0
    a, b, c = pts[cells[:, 0]], pts[cells[:, 1]], pts[cells[:, 2]]
    area = 0.5 * np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1]))
    return float(np.sum(area * z[cells].mean(axis=1)))


@dataclass
class Curves:
    """Direct sweeps of knots on one rung at values of one constant, point by point.

    ``scene`` is the numbered knots' unit, ``rectifier`` the [AB] unit, both at the stated
    constants; ``points`` the points already solved (dicts of `POINT_FIELDS`, e.g. read back from
    a comparison file: a resumed run solves only the others, its predictor seeded with their
    converged states, `_seed`); ``on_point(point)`` is called after every new point (to store
    it). A sweep is solved in order of increasing |dp| per sign with one solver, each point
    predicted from the previous ones; points that do not converge are kept (``converged`` False)
    and left out of the curves.
    """

    scene: Scene
    rectifier: Scene
    rung: Rung
    constant: str = "E"
    points: list = field(default_factory=list)
    on_point: Callable | None = None
    progress: Callable | None = None
    summary: dict | None = None
    #: the unsteady point in flight when the run was killed (`read_comparison`'s "transient"):
    #: its integration continues from that state (its steady attempt is not repeated)
    transient: dict | None = None
    #: ``on_transient(t)`` with ``{"point", "elapsed", "state"}`` at each of an unsteady point's
    #: checkpoints (`UnsteadyOptions.checkpoint_every`), to store it
    on_transient: Callable | None = None

    def _scene(self, knot: str, value: float) -> Scene:
        k = Knot.parse(knot)
        base = self.rectifier if k.letters else self.scene
        return self.rung.for_knot(str(k)).apply(with_constant(base, self.constant, value)).replace(knot=str(k))

    def _key(self, p: dict) -> tuple:
        return (p["knot"], p["rung"], p["constant"], _round(p["value"]), _round(p["dp"]), p.get("kind", "point"))

    def _stored(self) -> dict:
        return {self._key(p): p for p in self.points}

    def sweep(self, knot: str, value: float, grid: Sequence[float]) -> list[dict]:
        """The points of ``knot`` at the constant ``value`` over the signed pressures ``grid`` (Pa),
        solving those not yet stored; returns them in the order of ``grid``."""
        knot = str(Knot.parse(knot))
        rung = self.rung.for_knot(knot)
        stored = self._stored()
        key = lambda dp: (knot, rung.name, self.constant, _round(value), _round(dp), "point")
        todo = [dp for dp in grid if key(dp) not in stored]
        if todo:
            self._solve(knot, value, todo, rung)
            stored = self._stored()
        return [stored[key(dp)] for dp in grid]

    def _solve(self, knot: str, value: float, todo: Sequence[float], rung: Rung) -> None:
        from ..coupled.knot import coupled_solver
        from ..fem.compat import MPI

        sc = self._scene(knot, value)
        log.info("%s on %s at %s = %.5g: %d point(s)", knot, rung.name, self.constant, value, len(todo))
        with coupled_solver(sc, MPI.COMM_SELF) as s:
            for sign in (1, -1):
                mine = sorted((d for d in todo if np.sign(d) == sign), key=abs)
                if mine:
                    self._seed(s, knot, rung, value, mine[0])
                for dp in mine:
                    point = {"knot": knot, "rung": rung.name, "constant": self.constant, "value": value, "dp": dp}
                    resumed = self._in_flight(point)
                    carried = resumed["elapsed"] if resumed else 0.0
                    try:
                        r = s.solve(
                            float(dp), first_failed=resumed is not None, transient=self._transient(point, resumed)
                        )
                    except (SolverError, InputError, FloatingPointError) as exc:  # one point lost, not the run
                        self._add(knot, rung, value, dp, None, message=f"{type(exc).__name__}: {exc}")
                        continue
                    if resumed:
                        self.transient = None
                        r.wall_time += carried
                        r.message += f" (resumed from a checkpoint: wall time includes {carried:.0f} s before it)"
                    volume, state = math.nan, None
                    if r.converged:
                        state = next((x for d, x in s.converged_states() if d == float(dp)), None)
                        try:
                            volume = membrane_volume(s.membrane_maps())
                        except Exception as exc:  # the volume is a by-product: never lose the point for it
                            log.warning("%s at %g Pa: no membrane volume (%s)", knot, dp, exc)
                    self._add(knot, rung, value, dp, r, volume=volume, scene=sc, state=state)

    def _in_flight(self, point: dict) -> dict | None:
        """The stored in-flight state of ``point`` (`transient`), or None (none, or another
        point's)."""
        t = self.transient
        if not t or self._key(t["point"]) != self._key(point):
            return None
        log.info("%s %+.4g Pa: the unsteady integration continues from its checkpoint", point["knot"], point["dp"])
        return t

    def _transient(self, point: dict, resumed: dict | None):
        """`CoupledJunction.solve`'s ``transient = (save, resume)`` for ``point``."""
        save = None
        if self.on_transient is not None:
            t0, carried = time.perf_counter(), resumed["elapsed"] if resumed else 0.0

            def save(state):
                self.on_transient({"point": point, "elapsed": carried + time.perf_counter() - t0, "state": state})

        return save, (resumed["state"] if resumed else None)

    def _seed(self, solver, knot: str, rung: Rung, value: float, first: float) -> None:
        """Start ``solver``'s predictor from the stored converged points of this sweep (knot, rung,
        constant value) of ``first``'s sign below it, as an unbroken sweep would have it: a resumed
        run's first new point is then predicted from its neighbours, not solved from a flat
        membrane (and an unsteady one starts from the nearest steady state, not from rest). The
        points' coupled states are those their own solver converged to (``"_state"``); without
        any, nothing is seeded."""
        sweep = (knot, rung.name, self.constant, _round(value))
        same = [
            p
            for p in self.points
            if p.get("_state") is not None
            and p.get("converged")
            and self._key(p)[:4] == sweep
            and np.sign(p["dp"]) == np.sign(first)
            and abs(p["dp"]) < abs(first)
        ]
        if not same:
            return
        same.sort(key=lambda p: abs(p["dp"]))
        log.info("%s at %s = %.5g: predictor seeded with %d stored point(s)", knot, self.constant, value, len(same))
        solver.seed(
            [(float(p["dp"]), p["_state"]) for p in same[-4:]],
            unsteady=[float(p["dp"]) for p in same if p.get("unsteady")],
        )

    def _add(self, knot, rung, value, dp, r, volume=math.nan, message="", scene=None, state=None) -> None:
        p = {f: math.nan for f in POINT_FIELDS}
        p.update(knot=knot, rung=rung.name, constant=self.constant, value=float(value), dp=float(dp), kind="point")
        if r is None:
            p.update(converged=False, unsteady=False, coupling_iterations=0, message=message, error_parts="{}")
        else:
            err = point_error(scene, rung, dp, r.Q, r.max_slope, self.summary) if r.converged else {"total": math.nan}
            p.update(
                Q=float(r.Q),
                converged=bool(r.converged),
                unsteady=bool(getattr(r, "unsteady", False)),
                Q_rms=float(getattr(r, "Q_rms", math.nan)),
                coupling_iterations=int(r.coupling_iterations),
                wall_time=float(r.wall_time),
                max_slope=float(r.max_slope),
                max_strain=float(r.max_strain),
                contact_fraction=float(r.contact_fraction),
                volume=float(volume),
                error=float(err["total"]),
                error_parts=json.dumps(err),
                message=r.message,
            )
            if state is not None:
                p["_state"] = state
        self.points.append(p)
        log.info(
            "%s %+.4g Pa: Q = %.5g ml/min (%s)", knot, dp, p["Q"] / ML_MIN, "converged" if p["converged"] else "failed"
        )
        if self.on_point:
            self.on_point(p)
        if self.progress:
            self.progress(1)

    def initial_slope(self, knot: str, value: float) -> float:
        """The knot's slope at the origin (m^3/(s Pa)): Q / dp at `SLOPE_DP` with every membrane
        held flat (`CoupledJunction.rigid_flow`): the linear regime's slope (exact for a linear
        fluid; Navier-Stokes at 100 Pa differs from Stokes by < 1e-6)."""
        from ..coupled.knot import coupled_solver
        from ..fem.compat import MPI

        knot = str(Knot.parse(knot))
        rung = self.rung.for_knot(knot)
        k = (knot, rung.name, self.constant, _round(value), _round(SLOPE_DP), "slope")
        stored = self._stored()
        if k not in stored:
            with coupled_solver(self._scene(knot, value), MPI.COMM_SELF) as s:
                Q = float(s.rigid_flow(SLOPE_DP))
            p = {f: math.nan for f in POINT_FIELDS}
            p.update(
                knot=knot,
                rung=rung.name,
                constant=self.constant,
                value=float(value),
                dp=SLOPE_DP,
                Q=Q,
                converged=True,
                unsteady=False,
                coupling_iterations=0,
                error_parts="{}",
                message="membrane held flat",
                kind="slope",
            )
            self.points.append(p)
            if self.on_point:
                self.on_point(p)
            stored = self._stored()
        return stored[k]["Q"] / SLOPE_DP

    def flow(self, value: float, grids: dict) -> Callable:
        """``flow(knot, dp) -> Q`` (SI) for `predictions`: the knot's converged points at ``value``
        over ``grids[knot]`` (solved on first use), interpolated linearly from (0, 0); NaN beyond
        the last converged point of a sign. ``flow.initial_slope(knot)``; ``flow.errors(knot)``:
        the (dp, relative error) of its converged points."""

        def curve(knot: str):
            k = str(Knot.parse(knot))
            pts = [p for p in self.sweep(k, value, grids[k]) if p["converged"]]
            dp = np.array([0.0] + [p["dp"] for p in pts])
            Q = np.array([0.0] + [p["Q"] for p in pts])
            o = np.argsort(dp)
            return dp[o], Q[o], pts

        def flow(knot: str, dp) -> np.ndarray:
            g, q, _ = curve(knot)
            return np.interp(np.asarray(dp, dtype=float), g, q, left=np.nan, right=np.nan)

        flow.curve = curve  # type: ignore[attr-defined]
        flow.initial_slope = lambda knot: self.initial_slope(knot, value)  # type: ignore[attr-defined]
        return flow


def _round(x: float) -> float:
    return float(f"{float(x):.9g}")


# ----------------------------------------------------------------------------------------------
# one column: every quoted value at one value of the constant
# ----------------------------------------------------------------------------------------------
def rectifier_grid(dp_max: float = 40e3) -> tuple[float, ...]:
    g = [x * 1e3 for x in RECTIFIER_GRID if x * 1e3 <= dp_max]
    return tuple(g) + tuple(-x for x in g)


def knot_grid(knot: str, peristaltic: bool) -> tuple[float, ...]:
    return tuple(x * 1e3 for x in CURVE_GRID + (RIG_GRID if peristaltic else ()))


def default_grids(knots: Sequence[str] = DEFAULT_KNOTS, rectifier: str = "[AB]") -> dict:
    """The sweep of each knot (signed Pa): numbered knots to 40 kPa, those of the peristaltic rig
    (§5.1: [12], [1342], [135642]) on to 90 kPa; the rectifier to ±40 kPa."""
    rig = {"[12]", "[1342]", "[135642]"}
    out = {str(Knot.parse(k)): knot_grid(k, str(Knot.parse(k)) in rig) for k in knots}
    out[str(Knot.parse(rectifier))] = rectifier_grid()
    return out


def _rows_complete(flow, knot: str, dp_max: float) -> bool:
    """Whether the knot's curve reaches dp_max (the flow at 40 kPa and every sample below exist)."""
    g, _, _ = flow.curve(knot)
    return bool(g.max() >= dp_max * (1 - 1e-9))


#: the configurations of the peristaltic rig the paper measured (§5.1)
RIG_CONFIGURATIONS = ("baseline", "[12]", "[1342]", "[135642]")


def column(
    curves: Curves,
    value: float,
    ex,
    knots: Sequence[str] = DEFAULT_KNOTS,
    rectifier: str | None = "[AB]",
    grids: dict | None = None,
    dp_max: float = 40e3,
    fractions: Sequence[float] = FIT_FRACTIONS,
) -> list[Row]:
    """Every quoted value predicted at the constant's ``value``: `predictions` over the knots whose
    curves reached ``dp_max`` (and the rectifier if both its sweeps did), the fit-range rows, the
    peristaltic rig (`peristaltic_column`); each row with its rung and estimated numerical error
    (`with_errors`)."""
    grids = dict(grids or default_grids(knots, rectifier or "[AB]"))
    knots = [str(Knot.parse(k)) for k in knots]
    grids = {k: g for k, g in grids.items() if k in knots or k == rectifier}
    flow = curves.flow(value, grids)
    ok = [k for k in knots if _rows_complete(flow, k, dp_max)]
    rect_ok = False
    if rectifier is not None:
        g, _, _ = flow.curve(rectifier)
        rect_ok = g.max() >= dp_max * (1 - 1e-9) and g.min() <= -dp_max * (1 - 1e-9)
    rows: list[Row] = []
    if ok or rect_ok:
        rows += predictions(flow, ex, knots=ok, rectifier=rectifier if rect_ok else None, dp_max=dp_max)
    serial = [k for k in ("[12]", "[1234]") if k in ok]
    if serial:
        rows += fit_range_rows(flow, ex, knots=serial, dp_max=dp_max, fractions=fractions)
    rows = with_errors(rows, flow, curves, ex)
    rows += peristaltic_column(
        ex, flow, curves, configurations=["baseline", *(k for k in RIG_CONFIGURATIONS if k in knots)]
    )
    return with_spreads(rows, ex)


def _relerr(flow, knot: str, dp: float) -> float:
    """Relative numerical error of the knot's Q at ``dp``: that of the nearest converged point of
    the same sign."""
    _, _, pts = flow.curve(knot)
    pts = [p for p in pts if np.sign(p["dp"]) == np.sign(dp)]
    if not pts:
        return math.nan
    return float(min(pts, key=lambda p: abs(p["dp"] - dp))["error"])


def with_errors(rows: Sequence[Row], flow, curves: Curves, ex) -> list[Row]:
    """Rows with their rung (the knots' rungs, joined by `` + `` where they differ) and the
    numerical error of the prediction, propagated from the points' relative errors ``e``
    (`point_error`; as bounds: magnitudes add): a flow ``e |Q|``; a ratio of two flows ``(e1 +
    e2) |r|``; an actuation pressure ``Q(40 kPa) / C``: ``(e40 + e_C) Δp_A`` with ``e_C`` the slope
    rung's discretisation error at low pressure; a ratio of two actuation pressures, and a
    measured-over-predicted factor, likewise; a yield ``Y = Q+/|Q-| - 1``: ``(e+ + e-) (1 + Y)``.
    Qualitative rows and trends get none."""
    ids = {e.id: e for e in ex}
    out = []
    for r in rows:
        knots = [k for k in r.knots if _solved(curves, k)]
        rung = " + ".join(sorted({curves.rung.for_knot(k).name for k in knots})) if knots else curves.rung.name
        err = None
        if isinstance(r.predicted, float) and not isinstance(r.predicted, bool) and math.isfinite(r.predicted):
            err = _row_error(r, flow, curves, ids)
        out.append(dataclasses.replace(r, rung=rung, error=err))
    return out


def _solved(curves: Curves, knot: str) -> bool:
    try:
        Knot.parse(knot)
    except InputError:
        return False
    return any(p["knot"] == knot for p in curves.points)


def _row_error(r: Row, flow, curves: Curves, ids: dict) -> float | None:
    v = abs(float(r.predicted))
    at = [ids[i].at for i in r.entries if i in ids and ids[i].at is not None]

    def e_dpa(k):
        base = curves.rectifier if Knot.parse(k).letters else curves.scene
        e_c = discretisation_error(base, curves.rung.for_knot(k), 2e3, curves.summary)
        return _relerr(flow, k, 40e3) + (e_c if math.isfinite(e_c) else 0.0)

    q, k = r.quantity, r.knots
    if q == "flow_rate" and len(k) == 1:
        return _relerr(flow, k[0], at[0] if at else 40e3) * v
    if q == "limiting_flow_ratio" and len(k) == 2:
        return (_relerr(flow, k[0], 40e3) + _relerr(flow, k[1], 40e3)) * v
    if q in ("actuation_pressure", "actuation_factor") and len(k) == 1:
        return e_dpa(k[0]) * v
    if q == "actuation_pressure_ratio" and len(k) == 2:
        return (e_dpa(k[0]) + e_dpa(k[1])) * v
    if q == "yield" and at:
        e = _relerr(flow, k[0], at[0]) + _relerr(flow, k[0], -at[0])
        return e * (1.0 + float(r.predicted) / 100.0) * 100.0
    return None


def peristaltic_column(ex, flow, curves: Curves | None, setup=None, configurations=RIG_CONFIGURATIONS) -> list[Row]:
    """The peristaltic rig (§5.1) with each measured configuration: the baseline (the resistor
    alone) and the knots [12], [1342], [135642] from ``flow`` (their curves ``flow.curve(knot)``
    with R_D in series, `series_outflow`), `rig_response`. Rows: the smoothing efficacy of each and
    the mean flow where the paper prints one; the baseline's mean flow is the rig's input (``Q_nom``
    is set so that the baseline delivers it: role ``rig input``). The error of a knot's rows: the
    rig again with its outflow scaled by ``1 ± e`` (e the largest relative error of the knot's
    points), half the difference. A knot whose curve does not cover the pressures the rig reaches
    is flagged in the note (beyond its last point the flow is held). An error of 100 % or more
    (the rung leaves off corrections beyond their laws' ranges) bounds nothing: the rows' error
    is infinite, and the note says so."""
    from ..reduced.applications import PeristalticSetup

    s = setup or PeristalticSetup()
    rows = []
    for conf in configurations:
        knots = () if conf == "baseline" else (conf,)
        note, err_e, rung = "peristaltic rig (§5.1), `PeristalticSetup`", 0.0, RUNGLESS
        if conf == "baseline":
            law, cover = (lambda p: np.asarray(p) / s.R_D), math.inf
        else:
            dp, Q, pts = flow.curve(conf)
            if len(dp) < 3:
                continue
            law, cover = series_outflow(dp, Q, s.R_D)
            errs = [p["error"] for p in pts if math.isfinite(p["error"])]
            err_e = max(errs) if errs else (0.0 if curves is None else math.nan)
            rung = curves.rung.for_knot(conf).name if curves else "reduced"
        res, p_top = rig_response(law, s, conf)
        if p_top > cover * (1 + 1e-9):
            note += (
                f"; the rig reaches {p_top / 1e3:.3g} kPa, the knot's curve ends at {cover / 1e3:.3g} kPa "
                "(held flat beyond)"
            )
        e_eff = e_mean = None
        if knots and math.isfinite(err_e) and err_e >= 1:  # the flow is not bounded away from 0: no bound
            e_eff = e_mean = math.inf
            note += f"; the knot's points have an estimated error of {100 * err_e:.0f} %: the rig's rows are unbounded"
        elif knots and math.isfinite(err_e) and err_e > 0:
            hi, _ = rig_response(lambda p, f=law: (1 + err_e) * f(p), s, conf)
            lo, _ = rig_response(lambda p, f=law: (1 - err_e) * f(p), s, conf)
            e_eff, e_mean = abs(hi.efficacy - lo.efficacy) / 2, abs(hi.mean_flow - lo.mean_flow) / 2 / ML_MIN
        elif not knots or err_e == 0:
            e_eff = e_mean = 0.0
        for quantity, value, unit, err in (
            ("smoothing_efficacy", res.efficacy, "1", e_eff),
            ("mean_flow", res.mean_flow / ML_MIN, ML_UNIT, e_mean),
        ):
            got = [e for e in ex if e.quantity == quantity and tuple(e.knots) == knots and e.source == "measured"]
            if quantity == "smoothing_efficacy" or got:
                role = "rig input" if (quantity == "mean_flow" and not knots) else "prediction"
                extra = "; the pump's Q_nom is set so that the baseline delivers this" if role == "rig input" else ""
                rows.append(
                    Row(
                        quantity,
                        knots or ("baseline",),
                        unit,
                        got[0].value if got else None,
                        float(value),
                        entries=tuple(e.id for e in got),
                        note=note + extra,
                        kind=got[0].kind if got else "",
                        role=role,
                        error=err,
                        rung=rung,
                    )
                )
    return rows


def reduced_column(
    scene: Scene, rectifier: Scene, ex, knots: Sequence[str] = DEFAULT_KNOTS, dp_max: float = 40e3
) -> list[Row]:
    """The paper's reduced model (its constants) in the same rows: `reduced_predictions` over the
    same knots, the fit-range rows and the rig (its knots' curves to 100 kPa with R_D in series)."""
    knots = [str(Knot.parse(k)) for k in knots]
    rows = reduced_predictions(scene=scene, experiments=ex, knots=knots, dp_max=dp_max, rectifier=rectifier.device)
    flow = reduced_flow(scene.device, scene.fluid, scene.reduced, rectifier.device)
    serial = [k for k in ("[12]", "[1234]") if k in knots]
    if serial:
        rows += fit_range_rows(flow, ex, knots=serial, dp_max=dp_max)
    grid = np.linspace(0.0, 100e3, 2001)
    flow.curve = lambda knot: (grid, flow(knot, grid), [])  # type: ignore[attr-defined]
    rows = [dataclasses.replace(r, rung="reduced") for r in rows]
    rig = peristaltic_column(
        ex, flow, None, configurations=["baseline", *(k for k in RIG_CONFIGURATIONS if k in knots)]
    )
    return with_spreads(rows + rig, ex)


# ----------------------------------------------------------------------------------------------
# the calibration
# ----------------------------------------------------------------------------------------------
@dataclass
class Calibration:
    """One constant fitted to one printed measurement (SI).

    ``value``: the fitted constant; ``stated``: the scene's; ``target``: the entry's id,
    ``measured`` its printed value and ``precision`` its printed precision (its unit); ``slope``:
    the local ``d ln|y| / d ln x`` of the prediction y at the fit (the last secant); ``sigma``: the
    constant's uncertainty from the printed precision, ``sigma_numerical`` from the prediction's
    estimated numerical error, both through the slope; ``evaluations``: [(x, y)]; ``converged``."""

    constant: str
    stated: float
    value: float
    target: str
    measured: float
    precision: float
    slope: float
    sigma: float
    sigma_numerical: float
    evaluations: list
    rung: str
    converged: bool = True
    message: str = ""

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def calibrate(
    f: Callable[[float], float],
    target: float,
    x0: float,
    y0: float | None = None,
    x1: float | None = None,
    bounds: tuple[float, float] | None = None,
    rtol: float = 1e-3,
    max_evaluations: int = 10,
    slope_guess: float = 1.0,
    retreats: int = 2,
) -> tuple[float, list[tuple[float, float]], float]:
    """x with f(x) = target (same sign) for an f monotone near the root, by secant steps in
    (log x, log|f|) from ``x0`` (``y0`` = f(x0) if known) and ``x1``, kept inside ``bounds``
    (default [x0/100, 100 x0]); once the root is bracketed, regula falsi (Illinois) keeps it
    bracketed. Stops when ``|f/target - 1| <= rtol``. Returns (x, the evaluations [(x, f(x))], the
    last secant slope d ln|f| / d ln x); `SolverError` if no root is found within
    ``max_evaluations`` (the message lists the evaluations).

    ``x1`` (default): the step to the root if ``d ln|f| / d ln x`` were ``slope_guess``, at least
    1 % and at most a factor 2 (a stated constant that nearly meets the target is probed next to
    it, not at half of it: the neo-Hookean rectifier at the stated E is 0.3 % from its target, and
    its sweep at E/2 did not converge). ``retreats``: an evaluation that fails (`SolverError`, a
    point that did not converge) is tried again half-way (in log x) back to the last x that
    succeeded, at most this many times."""
    if target == 0:
        raise InputError("calibration target 0: the secant works on log |f|")
    lo, hi = bounds or (x0 / 100.0, x0 * 100.0)
    evals: list[tuple[float, float]] = []

    def g(x):
        for attempt in range(retreats + 1):
            try:
                y = float(f(x))
                break
            except SolverError as exc:
                if not evals or attempt == retreats:
                    raise
                x_back = math.sqrt(x * evals[-1][0])
                log.warning("calibration: f(%.6g) failed (%s); trying %.6g, half-way back", x, exc, x_back)
                x = x_back
        evals.append((x, y))
        log.info("calibration: f(%.6g) = %.6g (target %.6g)", x, y, target)
        if not math.isfinite(y) or y == 0 or np.sign(y) != np.sign(target):
            raise SolverError(f"calibration: f({x:.5g}) = {y:.5g}, not of the target's sign; evaluations {evals}")
        return math.log(abs(y) / abs(target))

    a, ga = math.log(x0), (g(x0) if y0 is None else _pre(evals, x0, y0, target))
    if abs(ga) <= math.log1p(rtol):
        return x0, evals, math.nan
    if x1 is None:
        step = min(max(abs(ga / slope_guess), 0.01), math.log(2.0))
        x1 = x0 * math.exp(-math.copysign(step, ga * slope_guess))
    gb = g(x1)
    b = math.log(evals[-1][0])  # where f was evaluated (a retreat moves it)
    side = 0  # Illinois: which end was kept last
    bracket = ga * gb < 0
    while True:
        slope = (gb - ga) / (b - a) if b != a else math.nan
        if abs(gb) <= math.log1p(rtol):
            return math.exp(b), evals, slope
        if len(evals) >= max_evaluations:
            raise SolverError(f"calibration: no root within rtol = {rtol:g} after {len(evals)} evaluations: {evals}")
        if not (math.isfinite(slope) and slope != 0):
            raise SolverError(
                f"calibration: f does not change between {math.exp(a):.5g} and {math.exp(b):.5g}: {evals}"
            )
        c = b - gb / slope
        c = min(max(c, math.log(lo)), math.log(hi))
        if c in (a, b):
            raise SolverError(f"calibration: the root lies outside [{lo:.4g}, {hi:.4g}]: evaluations {evals}")
        gc = g(math.exp(c))
        c = math.log(evals[-1][0])
        if bracket:
            if gc * gb < 0:
                a, ga, side = b, gb, 0
            else:
                ga = ga / 2 if side == 1 else ga  # Illinois: halve the end kept twice
                side = 1
            b, gb = c, gc
        else:
            a, ga, b, gb = b, gb, c, gc
            bracket = ga * gb < 0


def calibrate_constant(
    f: Callable[[float], float],
    target: float,
    name: str,
    stated: float,
    y0: float | None = None,
    scale: float | None = None,
    rtol: float = 1e-3,
    max_evaluations: int = 10,
) -> tuple[float, list[tuple[float, float]], float]:
    """The constant ``name`` with f(x) = target, as `calibrate` (x, evaluations, last secant slope).

    E and τ: the secant in log x from the ``stated`` value (``y0`` = f(stated) if known). The
    pre-stress is stated as 0, where no log-secant can start, and must stay > 0: the secant starts
    from ``scale`` (`prestress_scale` at the target's pressure) and its half, within [scale/1000,
    min(100 scale, `MAX_PRESTRESS`)]. f(0) is kept among the evaluations (it is the stated
    prediction); it is the fit when it already meets the target, and when f(scale) lies farther
    from the target than f(0) on the same side, no N0 > 0 reaches it (a pre-stress only stiffens:
    the target asks for a softer membrane) and `SolverError` says so after one evaluation."""
    if name != "prestress":
        return calibrate(f, target, stated, y0, rtol=rtol, max_evaluations=max_evaluations)
    if target == 0:
        raise InputError("calibration target 0: the secant works on log |f|")
    if not (scale is not None and scale > 0 and math.isfinite(scale)):
        raise InputError(f"prestress calibration: the start {scale!r} N/m must be a positive number")
    y0 = float(f(stated)) if y0 is None else float(y0)
    first = [(float(stated), y0)]
    if np.sign(y0) == np.sign(target) and abs(math.log(abs(y0) / abs(target))) <= math.log1p(rtol):
        return float(stated), first, math.nan
    x0 = min(scale, MAX_PRESTRESS)
    y1 = float(f(x0))
    if math.isfinite(y1) and y0 and y1 and np.sign(y0) == np.sign(y1) == np.sign(target):
        g0, g1 = math.log(abs(y0) / abs(target)), math.log(abs(y1) / abs(target))
        if g0 * g1 > 0 and abs(g1) >= abs(g0):
            raise SolverError(
                f"calibration: no pre-stress N0 > 0 reaches the target {target:.5g}: f(0) = {y0:.5g}, "
                f"f({x0:.4g} N/m) = {y1:.5g} lies farther from it (a pre-stress stiffens the membrane; the target "
                "asks for a softer one)"
            )
    x, evals, slope = calibrate(
        f,
        target,
        x0,
        y1,
        bounds=(x0 / 1000.0, min(100.0 * x0, MAX_PRESTRESS)),
        rtol=rtol,
        max_evaluations=max_evaluations - 1,
    )
    return x, first + evals, slope


def _pre(evals, x0, y0, target):
    evals.append((x0, float(y0)))
    return math.log(abs(y0) / abs(target))


# ----------------------------------------------------------------------------------------------
# the relaxation time of the junction (item 4)
# ----------------------------------------------------------------------------------------------
def relaxation(points: Sequence[dict], knot: str, period: float) -> dict:
    """The junction's relaxation time against an experiment's ``period`` (s) from the converged
    points of one knot (any rung): between neighbouring points of a sign, the compliance
    ``C = |ΔV / Δdp|`` of the membrane's swept volume V (`membrane_volume`) and the resistance
    ``R = dp / Q`` at the upper point; ``τ = R C``, the time in which the junction's displaced
    volume follows a step in the applied pressure. Returns the largest τ, where it is, ``τ /
    period``, and the volume the membrane displaces between the two signs at each amplitude
    against the volume a half-period carries (``ΔV / (|Q| period / 2)``: the fraction of a
    half-period's flow that the quasi-steady curve misses at a switch)."""
    pts = [p for p in points if p["knot"] == knot and p.get("kind", "point") == "point" and p["converged"]]
    pts = [p for p in pts if math.isfinite(p["volume"])]
    taus = []
    for sign in (1, -1):
        s = sorted((p for p in pts if np.sign(p["dp"]) == sign), key=lambda p: abs(p["dp"]))
        s = [{"dp": 0.0, "Q": 0.0, "volume": 0.0}] + s
        for lo, up in zip(s, s[1:]):
            C = abs((up["volume"] - lo["volume"]) / (up["dp"] - lo["dp"]))
            R = abs(up["dp"] / up["Q"]) if up["Q"] else math.inf
            taus.append({"dp": up["dp"], "C": C, "R": R, "tau": R * C})
    out = {"knot": knot, "period": period, "steps": taus}
    if taus:
        top = max(taus, key=lambda t: t["tau"])
        out.update(tau=top["tau"], at=top["dp"], ratio=top["tau"] / period)
    by_amp = {}
    for p in pts:
        by_amp.setdefault(_round(abs(p["dp"])), {})[int(np.sign(p["dp"]))] = p
    switch = []
    for amp, d in sorted(by_amp.items()):
        if 1 in d and -1 in d:
            dV = abs(d[1]["volume"] - d[-1]["volume"])
            Qm = min(abs(d[1]["Q"]), abs(d[-1]["Q"]))
            switch.append({"dp": amp, "dV": dV, "fraction": dV / (Qm * period / 2) if Qm else math.inf})
    out["switch"] = switch
    return out


# ----------------------------------------------------------------------------------------------
# the whole comparison
# ----------------------------------------------------------------------------------------------
@dataclass
class Comparison:
    """What `compare_experiments` found (SI): the rung and how it was chosen, the calibration, the
    columns of rows, the points, the relaxation times."""

    rung: Rung
    rung_info: dict
    calibration: Calibration | None
    rows: dict  # column name -> list[Row]
    points: list
    relaxation: dict
    stated: float
    constant: str

    def attrs(self) -> dict:
        c = self.calibration
        return {
            "rung": self.rung.as_dict(),
            "rung_name": self.rung.name,
            "rung_choice": self.rung_info,
            "constant": self.constant,
            "stated": self.stated,
            "calibration": c.as_dict() if c else {},
            "fitted": c.value if c else math.nan,
            "relaxation": self.relaxation,
            # the fields the report's summary shows (and older comparison files carry)
            "E_paper": self.stated if self.constant == "E" else math.nan,
            "E_calibrated": c.value if (c and self.constant == "E") else math.nan,
        }


def column_names(rung: Rung, constant: str, calibration: Calibration | None) -> dict:
    """The names of the columns: stated constants, fitted constant, reduced model."""
    unit = CONSTANTS[constant][1]
    out = {"stated": f"{rung.name}, stated {constant}", "reduced": "reduced model (paper constants)"}
    if calibration is not None:
        out["fitted"] = (
            f"{rung.name}, {constant} fitted to {calibration.target} "
            f"({U.convert(calibration.value, unit):.4g} {unit})"
        )
    return out


def compare_experiments(
    scene: Scene,
    rectifier: Scene,
    rung: Rung,
    rung_info: dict | None = None,
    target: str = DEFAULT_TARGET,
    constant: str = "E",
    knots: Sequence[str] = DEFAULT_KNOTS,
    points: list | None = None,
    on_point: Callable | None = None,
    on_stage: Callable | None = None,
    progress: Callable | None = None,
    calibrate_only: bool = False,
    rtol: float = 1e-3,
    max_evaluations: int = 10,
    transient: dict | None = None,
    on_transient: Callable | None = None,
) -> Comparison:
    """Predict, calibrate, predict again (module docstring). ``points``: points solved before (a
    resumed run), ``on_point(point)`` after each new one, ``on_stage(comparison)`` after each stage
    with what is known so far (to store it). ``calibrate_only``: only the target's knot, at the
    stated and the fitted constant. ``transient``/``on_transient``: an unsteady point's
    checkpoints (`Curves`)."""
    ex = shipped_experiments()
    e = target_entry(ex, target)
    stated = stated_constant(scene, constant)
    curves = Curves(
        scene,
        rectifier,
        rung,
        constant,
        list(points or []),
        on_point,
        progress,
        transient=transient,
        on_transient=on_transient,
    )
    knots = tuple(str(Knot.parse(k)) for k in knots)
    rect = str(Knot.parse(rectifier.knot)) if Knot.parse(rectifier.knot).letters else "[AB]"
    grids = default_grids(knots, rect)
    tk = [k for k in e.knots]
    tk = tk[0] if tk else "[12]"
    if tk not in grids:
        grids[tk] = knot_grid(tk, tk in ("[12]", "[1342]", "[135642]"))
    col_knots = (tk,) if calibrate_only and tk != rect else (() if calibrate_only else knots)
    relax = {}

    def comparison(cal, rows):
        return Comparison(rung, rung_info or {}, cal, rows, curves.points, relax, stated, constant)

    rows = {"reduced": reduced_column(scene, rectifier, ex, knots)}
    if on_stage:  # the file exists before the first solve: every point is stored as it comes
        on_stage(comparison(None, rows))

    def stage_rows(value):
        return column(curves, value, ex, col_knots, rect, grids)

    # 1. predict with the stated constants
    rig_knots = [k for k in RIG_CONFIGURATIONS if k in col_knots]
    rows["stated"] = stage_rows(stated) if not calibrate_only else []
    relax.update(_relaxations(curves.points, rect, rig_knots, [stated]))
    if on_stage:
        on_stage(comparison(None, rows))

    # 2. calibrate on the target
    def predicted(value):
        for r in _target_rows(curves, value, ex, e, grids, rect):
            if e.id in r.entries and isinstance(r.predicted, float):
                return float(r.predicted)
        raise SolverError(f"{e.id}: no prediction at {constant} = {value:.5g} (a point did not converge)")

    y0 = predicted(stated)
    # a pre-stress calibration starts at the N0 of the target's pressure (`prestress_scale`)
    target_scene = rectifier if Knot.parse(tk).letters else scene
    scale = prestress_scale(target_scene, abs(e.at) if e.at else scene.pressure.dp_max)
    try:
        x, evals, slope = calibrate_constant(
            predicted, e.value, constant, stated, y0, scale, rtol=rtol, max_evaluations=max_evaluations
        )
        converged, msg = True, ""
    except SolverError as exc:
        x, evals, slope, converged, msg = math.nan, [], math.nan, False, str(exc)
        log.warning("calibration failed: %s", exc)
    cal = None
    if math.isfinite(x):
        prec = printed_precision(e)
        if not math.isfinite(slope):
            slope = _local_slope(evals, x)
        rel_err = _target_error(curves, x, ex, e, grids, rect)
        sigma = x * (prec / abs(e.value)) / abs(slope) if slope else math.inf
        sigma_num = x * rel_err / abs(slope) if slope and math.isfinite(rel_err) else math.nan
        cal = Calibration(
            constant, stated, x, e.id, e.value, prec, slope, sigma, sigma_num, evals, rung.name, converged, msg
        )
    else:
        cal = Calibration(
            constant,
            stated,
            math.nan,
            e.id,
            e.value,
            printed_precision(e),
            math.nan,
            math.nan,
            math.nan,
            evals,
            rung.name,
            False,
            msg,
        )
    if on_stage:
        on_stage(comparison(cal, rows))

    # 3. predict with the fitted constant
    if math.isfinite(x):
        fitted = stage_rows(x)
        rows["fitted"] = [dataclasses.replace(r, role="calibration target") if e.id in r.entries else r for r in fitted]
    relax.update(_relaxations(curves.points, rect, rig_knots, [stated, x] if math.isfinite(x) else [stated]))
    out = comparison(cal, rows)
    if on_stage:
        on_stage(out)
    return out


def _target_rows(curves: Curves, value: float, ex, e: PaperValue, grids: dict, rect: str) -> list[Row]:
    """The rows that hold the target's prediction at ``value``, solving only what it needs: the
    rectifier's sweep of the target's sign (a plateau) or both (a yield), or the target knot's
    curve (its rows and the rig)."""
    k = e.knots[0] if e.knots else "[12]"
    if k != rect:
        return column(curves, value, ex, (k,), None, grids)
    need = tuple(d for d in grids[rect] if e.quantity == "yield" or np.sign(d) == np.sign(e.at or -1.0))
    pts = curves.sweep(rect, value, need)
    flow = curves.flow(value, {rect: need})
    if e.quantity != "yield":
        hit = [p for p in pts if p["converged"] and _round(p["dp"]) == _round(e.at)]
        if not hit:
            return []
        row = Row("flow_rate", (rect,), ML_UNIT, e.value, hit[0]["Q"] / ML_MIN, entries=(e.id,), kind=e.kind)
        return with_errors([row], flow, curves, ex)
    if not all(p["converged"] for p in pts):
        return []
    return with_errors(predictions(flow, ex, knots=[], rectifier=rect), flow, curves, ex)


def _target_error(curves, value, ex, e, grids, rect) -> float:
    for r in _target_rows(curves, value, ex, e, grids, rect):
        if e.id in r.entries and r.error is not None and isinstance(r.predicted, float) and r.predicted:
            return abs(r.error / r.predicted)
    return math.nan


def _local_slope(evals, x):
    """d ln|y| / d ln x between the two evaluations nearest x (in log x; x > 0 only: a pre-stress
    calibration's f(0) has no log)."""
    if not x > 0:
        return math.nan
    pts = sorted((p for p in evals if p[0] > 0), key=lambda p: abs(math.log(p[0] / x)))[:2]
    if len(pts) < 2 or pts[0][0] == pts[1][0]:
        return math.nan
    (x1, y1), (x2, y2) = pts
    return math.log(abs(y2) / abs(y1)) / math.log(x2 / x1)


def _relaxations(points, rect: str, rig_knots: Sequence[str], values: Sequence[float]) -> dict:
    """Item 4: the junction's τ against the rectifier's pulse period (the rectifier's points) and
    against the peristaltic pump's period (each rig knot's points), at each constant value of
    ``values`` that has points."""
    from ..reduced.applications import PeristalticSetup

    ex = load_experiments()
    period = ex["rectifier_pulse_period"].value_si
    T_pump = 1.0 / PeristalticSetup().frequency
    out = {}
    for v in values:
        pts = [p for p in points if _round(p["value"]) == _round(v)]
        d = {}
        for name, k, T in [("rectifier", rect, period)] + [(f"peristaltic {k}", k, T_pump) for k in rig_knots]:
            r = relaxation(pts, k, T)
            if "tau" in r:
                d[name] = r
        if d:
            out[f"{v:.6g}"] = d
    return out


def rows_table(rows: Sequence[Row]) -> list[dict]:
    """Rows as the dicts a comparison file stores."""
    return [r.as_dict() for r in rows]


def summary_lines(c: Comparison) -> list[str]:
    """The comparison in a few lines for people (the constant, its uncertainty, the rung)."""
    unit = CONSTANTS[c.constant][1]
    lines = [f"rung: {c.rung.name} (knots of several units: {c.rung.for_knot('[1234]').name})"]
    cal = c.calibration
    if cal is not None and math.isfinite(cal.value):
        lines.append(
            f"{c.constant} fitted to {cal.target} (measured {cal.measured:g} ± {cal.precision:g}, printed precision): "
            f"{U.convert(cal.value, unit):.4g} ± {U.convert(cal.sigma, unit):.2g} {unit} from the precision, "
            f"± {U.convert(cal.sigma_numerical, unit):.2g} {unit} from the numerical error "
            f"(stated {U.convert(c.stated, unit):.4g} {unit}; d ln|y|/d ln {c.constant} = {cal.slope:.3g}; "
            f"{len(cal.evaluations)} evaluations)"
        )
    elif cal is not None:
        lines.append(f"{c.constant}: calibration failed ({cal.message})")
    return lines
