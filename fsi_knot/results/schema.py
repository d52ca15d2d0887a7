"""The results-file schema: one definition of every group, dataset, unit and attribute.

The layout is written out for people in ``docs/results.md``; this module is its code. The writer
(`fsi_knot.results.writer`) and the reader (`fsi_knot.results.reader`) both take their names,
dtypes and units from here, and nothing else in the package spells them::

    /                                   format, format_version, created, provenance, study, study_name
    /runs/<scene_id>/<knot>/<tail>/     a run: attribute ``fidelity`` (see `is_run`), RUN_ATTRS
        <column> for column in POINT_COLUMNS      one value per point, attribute ``units``
        reduced/dp, reduced/Q                     the reduced model of the same scene
        history/pNNNN/<column> for HISTORY_COLUMNS  per-point coupling history
        fields/points, fields/cells, fields/<name> for FIELD_COLUMNS  membrane maps per point
        checkpoint/dp, checkpoint/zeta_dofs       the predictor's last converged states (resume)
        checkpoint/flow/<side>                    the fluid's state at the last of them (resume)
    /calibration/<scene_id>/<knot>/<tail>/<method>/  fits of the reduced model (CALIBRATION_*)
    /tradeoff/<shape>/                  the speed/accuracy analysis of a trade-off study

``<tail>`` is the fidelity (``reduced``, ``auto``) or ``<fidelity>_L<level>``; ``<knot>`` is
`knot_key` of the knot.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

FORMAT = "fsi-knot-results"
FORMAT_VERSION = 1
#: the ``format`` attribute of a junction-law file (`fsi_knot.results.law`, its own layout)
LAW_FORMAT = "fsi-knot-law"
RUNS = "runs"
CALIBRATION = "calibration"
TRADEOFF = "tradeoff"


@dataclass(frozen=True)
class Column:
    """One per-point dataset: name, numpy dtype, SI unit, meaning."""

    name: str
    dtype: type
    unit: str
    doc: str

    def cast(self, value):
        """``value`` as stored: counts and flags as integers (NaN -> 0), the rest as float."""
        if self.dtype is np.float64:
            return np.nan if value is None else float(value)
        if self.name == "converged":
            return int(bool(value))
        return int(value) if value is not None and value == value else 0


POINT_COLUMNS: tuple[Column, ...] = (
    Column("dp", np.float64, "Pa", "applied pressure (inlet of the knot minus its outlet)"),
    Column("Q", np.float64, "m^3/s", "flow rate through the knot"),
    Column("converged", np.int8, "1", "1 if the coupled point converged"),
    Column("coupling_iterations", np.int32, "1", "partitioned iterations of the point"),
    Column("wall_time", np.float64, "s", "wall time of the point"),
    Column("dp_m_mean", np.float64, "Pa", "window-averaged transmural pressure"),
    Column("zeta_max", np.float64, "m", "signed membrane deflection of largest magnitude (+ into the lower channel)"),
    Column("zeta_center", np.float64, "m", "membrane deflection at the window centre"),
    Column("R_upper", np.float64, "Pa s/m^3", "resistance of the meshed part of the upper channel"),
    Column("R_lower", np.float64, "Pa s/m^3", "resistance of the meshed part of the lower channel"),
    Column("min_jacobian", np.float64, "1", "smallest det J / det J_ref of the moved fluid cells (stokes)"),
    Column("min_gap_ratio", np.float64, "1", "smallest open gap over the undeformed depth in the window"),
    Column("membrane_newton", np.int32, "1", "membrane Newton iterations of the last coupling iteration"),
    Column("max_strain", np.float64, "1", "largest principal mid-plane membrane strain"),
    Column("max_slope", np.float64, "1", "largest membrane slope |grad zeta|"),
    Column("contact_fraction", np.float64, "1", "window area fraction in contact with a channel wall"),
    Column("wall_max", np.float64, "m", "largest displacement of the compliant walls round the window (0: rigid)"),
    Column("unsteady", np.int8, "1", "1 if the flow did not settle: Q is then its time mean (the unsteady rung)"),
    Column("Q_rms", np.float64, "m^3/s", "rms fluctuation of Q about its time mean (unsteady rung; 0 when settled)"),
    Column("frequency", np.float64, "Hz", "dominant frequency of Q(t) (unsteady rung; 0 when settled)"),
    Column("time_integrated", np.float64, "s", "time integrated by the unsteady rung (0: a steady solve only)"),
    Column("reynolds", np.float64, "1", 'reduced Reynolds number of the point (docs/models/validity.md)'),
    Column(
        "validity", np.int32, "1", "bit mask of the models' assumptions the point leaves (VALIDITY_FLAGS); 0: inside"
    ),
)
POINT_NAMES = tuple(c.name for c in POINT_COLUMNS)
#: bit i of the ``validity`` column: the point leaves the assumption VALIDITY_FLAGS[i]
#: (the checks of `fsi_knot.analysis.validity`, which sets them)
VALIDITY_FLAGS = ("reynolds", "slope", "strain", "thickness", "beta", "walls")
#: what each bit means (the checks of `fsi_knot.analysis.validity`; docs/models/validity.md);
#: written into every results file beside the mask (`validity_legend`)
VALIDITY_MEANINGS = {
    "reynolds": "inertia: a rung without inertia at a window Reynolds number where inertia changes Q by more "
    "than numerics.Q_tol",
    "slope": "FvK membrane at a slope where finite strain changes Q by more than numerics.Q_tol",
    "strain": "membrane strain beyond the membrane law's range (linear elasticity for FvK, a stretch of 1.5 for "
    "neo-Hookean)",
    "thickness": "membrane thickness above 0.1 of the window width (thin-plate theory)",
    "beta": "reduced model: stretching parameter beta < 5, its stretching-dominated junction law does not hold",
    "walls": "rigid walls at a pressure where compliant PDMS walls change Q by more than numerics.Q_tol",
}


def validity_legend() -> str:
    """JSON text ``{"<bit>": "<name>: <meaning>"}`` of the ``validity`` bits (the attribute
    ``validity_flags`` of the file's root and of every ``validity`` dataset)."""
    return json.dumps({str(i): f"{name}: {VALIDITY_MEANINGS[name]}" for i, name in enumerate(VALIDITY_FLAGS)})


def validity_names(mask: int) -> list[str]:
    """The names of the flags set in a ``validity`` bit mask."""
    return [name for i, name in enumerate(VALIDITY_FLAGS) if int(mask) >> i & 1]


POINT_UNITS = {c.name: c.unit for c in POINT_COLUMNS}

HISTORY_COLUMNS: tuple[Column, ...] = (
    Column("iteration", np.float64, "1", "coupling iteration, from 1"),
    Column("residual", np.float64, "1", "|G(x) - x| / |G(x)| of the deflection"),
    Column("q_change", np.float64, "1", "|Q_k - Q_k-1| / |Q_k|"),
    Column("Q", np.float64, "m^3/s", "flow rate at the iteration"),
    Column("omega", np.float64, "1", "relaxation factor of the accelerator"),
)
HISTORY_NAMES = tuple(c.name for c in HISTORY_COLUMNS)

#: per-point membrane maps (rows = points) and the static mesh they live on
FIELD_COLUMNS = (
    ("zeta", "m", "deflection at the P1 vertices"),
    ("q", "Pa", "transmural load at the P1 vertices"),
    ("zeta_dofs", "m", "deflection at the membrane's P2 dofs"),
)
FIELD_MESH = (("points", "m", "vertex coordinates (x, z)"), ("cells", "1", "triangles (vertex indices)"))
#: the junction's last converged states, pressure sub-steps of the point in flight included,
#: rewritten after each: what a resumed run seeds its predictor from, with or without fields
CHECKPOINT_GROUP = "checkpoint"
CHECKPOINT_COLUMNS = (
    ("dp", "Pa", "applied pressure of each state"),
    ("zeta_dofs", "m", "deflection at the membrane's P2 dofs, one row per state"),
)
#: ... and the fluid's state at the last of them that has one (a nonlinear fluid on one process,
#: `CoupledJunction.flow_seed`): per channel side a dataset of its velocity-pressure dof values,
#: attribute ``drop`` its pressure drop [Pa]; the group's attribute ``dp`` the state's applied pressure;
#: for an unsteady point's last step also ``x``, its coupled state (deflection dofs, then the walls')
CHECKPOINT_FLOW = "flow"
#: ... and the integration state of the unsteady point in flight (`RunWriter.checkpoint_transient`):
#: its datasets and attributes are `fsi_knot.coupled.unsteady.integrate_unsteady`'s ``save`` state;
#: attribute ``point`` the point's index (-1 while being written)
CHECKPOINT_TRANSIENT = "transient"

#: attributes of a run group
RUN_ATTRS = {
    "scene": "the run's scene as TOML text (SI numbers)",
    "scene_name": "name of the base scene",
    "scene_id": "scene name plus grid values",
    "knot": "knot notation",
    "fidelity": "rung (reduced, lubrication, stokes, auto)",
    "level": "mesh level (-1: none)",
    "grid": "JSON: dotted scene parameter -> SI value of the study grid point",
    "n_points": "points planned",
    "membrane": "membrane law of the run: fvk | neo-hookean (reduced runs: reduced, the paper's junction law)",
    "walls": "wall model of the run: rigid | compliant (reduced runs: rigid, the paper's straight segments)",
    "walls_window": "the PDMS block round the window: deforms (compliant walls, one junction) | rigid",
    "n_done": "points written (a point counts once all its data are written)",
    "status": "running | done",
    "provenance": "JSON: versions, git revision, time, machine",
    "warnings": "JSON list: validity warnings of the run",
    "failures": "JSON: point index -> why it failed",
    "notes": "JSON: point index -> how it converged (pressure sub-steps)",
    "auto_choice": "JSON: the rung `auto` chose and why",
    "fidelity_chosen": "rung chosen by auto",
    "level_chosen": "level chosen by auto",
    "fluid_dofs": "fluid unknowns",
    "membrane_dofs": "membrane unknowns",
    "setup_time": "s to build the junction",
    "mesh_size": "m, measured fluid cell size (|mesh| / cells)^(1/dim) (grid-convergence analysis)",
    "wall_time": "s of a reduced run",
}
REDUCED_GROUP = "reduced"
#: the ``membrane`` attribute of a reduced run: the paper's junction law, neither FvK nor neo-Hookean
REDUCED_MEMBRANE = "reduced"
#: scalar attributes of a stored reduced-model curve and their units
REDUCED_ATTRS = (
    ("Q_limit", "m^3/s"),
    ("Q_at_dp_max", "m^3/s"),
    ("dp_max", "Pa"),
    ("dp_actuation", "Pa"),
    ("R_linear", "Pa s/m^3"),
)
#: dataset units outside POINT_COLUMNS (reduced curves, per-unit arrays)
UNITS = {**POINT_UNITS, "dp_m": "Pa", "R_j": "Pa s/m^3", "residual": "1"}

#: the ``description`` attribute of every dataset the writer stores, by dataset name; a name used
#: in several groups with different meanings is keyed ``<group>/<name>`` (the longer key wins)
DESCRIPTIONS = {
    **{c.name: c.doc for c in POINT_COLUMNS},
    **{f"history/{c.name}": c.doc for c in HISTORY_COLUMNS},
    **{f"fields/{name}": doc for name, _, doc in FIELD_COLUMNS + FIELD_MESH},
    **{f"{CHECKPOINT_GROUP}/{name}": doc for name, _, doc in CHECKPOINT_COLUMNS},
    **{
        f"{CHECKPOINT_FLOW}/{side}": f"the {side} channel's velocity-pressure dof values at the checkpoint's last flow"
        for side in ("upper", "lower")
    },
    f"{CHECKPOINT_FLOW}/x": "the coupled state (deflection dofs, then the walls') of the unsteady step whose flow it is",
    f"{REDUCED_GROUP}/dp": "applied pressure of the reduced-model curve",
    f"{REDUCED_GROUP}/Q": "flow rate of the reduced model (the paper's constants of the scene)",
    "dp_m": "transmural pressure of each junction (rows: units) of the reduced model",
    "R_j": "resistance of each junction (rows: units) of the reduced model",
    f"{CALIBRATION}/Q": "flow rate of the calibrated run at its stored points",
    f"{CALIBRATION}/Q_fit": "flow rate of the fitted reduced model at every dp",
    f"{CALIBRATION}/used": "1 for a point the fit uses",
    f"{CALIBRATION}/residual": "(Q_fit - Q) / max |Q used|; NaN where not used",
    f"{CALIBRATION}/dp": "applied pressure of the calibrated run's points",
    f"{TRADEOFF}/dp_ref": "reference pressures of the speed/accuracy analysis",
    f"{TRADEOFF}/Q_ref": "reference flow rate (grid-convergence analysis of the Stokes levels)",
    f"{TRADEOFF}/order_Q": "observed order of the Stokes levels in Q (NaN: not in the asymptotic range)",
    f"{TRADEOFF}/zeta_ref": "reference largest deflection",
    f"{TRADEOFF}/order_zeta": "observed order of the Stokes levels in the largest deflection",
    f"{TRADEOFF}/rung": "rung of each row (e.g. stokes_L1)",
    f"{TRADEOFF}/dp": "pressure of each (rung, pressure) row",
    f"{TRADEOFF}/Q": "flow rate of the rung at the pressure",
    f"{TRADEOFF}/error_Q": "relative error in Q against the reference (inf: failed, or no reference)",
    f"{TRADEOFF}/error_zeta": "relative error in the largest deflection against the reference",
    f"{TRADEOFF}/time": "wall time of the point",
    f"{TRADEOFF}/dofs": "unknowns of the rung",
    f"{TRADEOFF}/iterations": "coupling iterations of the point",
    f"{TRADEOFF}/level": "mesh level of the rung (-1: reduced)",
    "law/P": "span of the unit, p_first,in - p_second,out (tabulated axis)",
    "law/s": "offset share of the span, (p_first,out - p_second,in) / P (tabulated axis)",
    "check/P": "span of the unit at the validation points",
    "check/s": "offset share at the validation points",
    "Q_error": "bound on the relative error in Q from the junction law's stated error",
    "inside": "1 where every unit's (P, s) lies inside the law's table",
}


def description(path: str) -> str:
    """The ``description`` of the dataset at HDF5 path ``path`` (`DESCRIPTIONS`: the entry
    ``<group>/<name>`` of the nearest enclosing named group, else ``<name>``); '' if unknown."""
    parts = path.strip("/").split("/")
    name = parts[-1]
    for group in reversed(parts[:-1]):
        if group.startswith("p") and group[1:].isdigit():  # history/pNNNN/<name>
            continue
        key = f"{group}/{name}"
        if key in DESCRIPTIONS:
            return DESCRIPTIONS[key]
    return DESCRIPTIONS.get(name, "")


def knot_key(knot: str) -> str:
    """HDF5-friendly name of a knot: ``'[1342]' -> 'k1342'``."""
    return "k" + "".join(c for c in str(knot) if c.isalnum() or c == "_")


def run_tail(fidelity: str, level: int, label: str | None = None) -> str:
    """Last path component of a run: ``label`` if given, ``reduced``, or ``<fidelity>_L<level>``."""
    return label or (fidelity if fidelity == "reduced" else f"{fidelity}_L{level}")


def run_path(scene_id: str, knot: str, fidelity: str, level: int, label: str | None = None) -> str:
    """``runs/<scene_id>/<knot_key>/<tail>``."""
    return f"{RUNS}/{scene_id}/{knot_key(knot)}/{run_tail(fidelity, level, label)}"


def is_run(obj) -> bool:
    """A run group is an HDF5 group with a ``fidelity`` attribute (the one rule of the layout)."""
    return isinstance(obj, h5py.Group) and "fidelity" in obj.attrs


# ---- MPI part files ----------------------------------------------------------------------------
#: a study under MPI writes each rank's runs to ``<out>.part<rank>`` beside the results file
#: (docs/results.md, "MPI part files"); they are merged into it when the study ends or resumes
_PART = re.compile(r"(.+)\.part(\d+)$")


def part_path(out: Path, rank: int) -> Path:
    """The part file of ``rank`` beside the results file ``out``."""
    return Path(out).with_name(f"{Path(out).name}.part{rank}")


def part_files(out: Path) -> list[Path]:
    """The part files beside the results file ``out`` (a study under MPI running, or killed)."""
    out = Path(out)
    return sorted(p for p in out.parent.glob(out.name + ".part*") if _PART.match(p.name))


def part_owner(path: Path) -> tuple[Path, int] | None:
    """``(results file, rank)`` if ``path`` is named as a part file, else None."""
    m = _PART.match(Path(path).name)
    return (Path(path).with_name(m.group(1)), int(m.group(2))) if m else None
