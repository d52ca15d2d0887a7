"""A small results file written by the real writer (no solver): one scene, a reduced run and a
coupled-looking run with a failed point, validity flags, coupling histories and membrane maps,
plus a calibration, a trade-off analysis, a knots summary and a comparison file; the junction-law
file is the command-line tests' (`law_helpers.write_synthetic_law`)."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from law_helpers import write_synthetic_law

from fsi_knot.core.scene import Scene, scene_to_toml
from fsi_knot.reduced.network import KnotNetwork
from fsi_knot.results import comparison, schema
from fsi_knot.results.writer import RunWriter, create_store, write_calibration, write_tradeoff

RUN = "runs/paper_conforming/k12/lubrication_L0"
REDUCED = "runs/paper_conforming/k12/reduced"
DP = np.array([0.0, 5e3, 10e3, 20e3, 40e3])
FAILED = 3  # index of the point that did not converge
WHY = "coupling: 40 iterations without convergence (residual 3.1e-03)"


def _mesh():
    """A 3 x 3 vertex square window mesh in (x, z) [m] with 8 triangles."""
    x, z = np.meshgrid(np.linspace(-4.8e-4, 4.8e-4, 3), np.linspace(-4.8e-4, 4.8e-4, 3))
    pts = np.column_stack([x.ravel(), z.ravel()])
    cells = []
    for i in range(2):
        for j in range(2):
            a, b, c, d = 3 * i + j, 3 * i + j + 1, 3 * (i + 1) + j, 3 * (i + 1) + j + 1
            cells += [(a, b, d), (a, d, c)]
    return pts, np.array(cells, np.int32)


def write_synthetic(directory: Path) -> tuple[Path, Path]:
    """(results file, comparison file) in ``directory``."""
    sc = Scene.paper("conforming")
    path = directory / "synthetic.h5"
    knots = {"table": {"[12]": {"lubrication_L0": {"Q40": 2.8e-7, "dp_A": 9.5e3, "non_monotonic": False}}}}
    create_store(path, {"study": "synthetic", "study_name": "synthetic", "knots_summary": json.dumps(knots)})
    attrs = {
        "scene": scene_to_toml(sc),
        "scene_name": sc.name,
        "scene_id": sc.name,
        "knot": sc.knot,
        "grid": {},
        "n_points": len(DP),
    }
    net = KnotNetwork(sc.knot, sc.device, sc.fluid, sc.reduced)
    Q_red = net.Q(DP)
    w = RunWriter(path, REDUCED)
    w.start({**attrs, "fidelity": "reduced", "level": -1})
    for dp, q in zip(DP, Q_red):
        w.append({"dp": dp, "Q": q, "converged": 1, "validity": 0})
    w.finish(wall_time=0.01)

    pts, cells = _mesh()
    w = RunWriter(path, RUN)
    w.start({**attrs, "fidelity": "lubrication", "level": 0}, fields_mesh=(pts, cells, 4))
    rng = np.random.default_rng(1)
    for k, dp in enumerate(DP):
        Q = 2.0e-11 * dp**0.9
        mask = (1 << schema.VALIDITY_FLAGS.index("walls")) * (dp >= 10e3) + (1 << 0) * (dp >= 20e3)
        hist = [
            SimpleNamespace(iteration=i + 1, residual=10.0 ** -(i + 1), q_change=1e-3, Q=Q, omega=0.5) for i in range(4)
        ]
        w.append(
            {
                "dp": dp,
                "Q": Q,
                "converged": int(k != FAILED),
                "coupling_iterations": len(hist),
                "wall_time": 0.5 + k,
                "zeta_max": 1e-9 * dp,
                "validity": int(mask),
            },
            history=hist,
            fields={"zeta": rng.random(len(pts)) * 1e-5, "q": rng.random(len(pts)) * dp, "zeta_dofs": np.zeros(4)},
            warnings=["rigid walls at dp = 1e+04 Pa: (synthetic)"] if k == 2 else [],
            failure=WHY if k == FAILED else None,
        )
    w.finish()

    fit = SimpleNamespace(
        run=RUN.split("/", 1)[1],
        method="b",
        dp=DP,
        Q=2.0e-11 * DP**0.9,
        Q_fit=1.95e-11 * DP**0.9,
        used=DP > 0,
        as_dict=lambda arrays=False: {
            "method": "b",
            "fidelity": "lubrication",
            "level": 0,
            "straight": "exact",
            "L_eff": 3.87e-4,
            "dp_I": 35.1e3,
            "sigma_L_eff": 3.5e-5,
            "sigma_dp_I": 1.3e3,
            "correlation": 0.988,
            "residual": 5.0e-3,
            "success": True,
        },
    )
    write_calibration(path, [fit], "rms of (Q_fit - Q) / max|Q|", "1 sigma")
    rows = [
        SimpleNamespace(shape="conforming", rung=r, dp=dp, Q=q, error_Q=e, time=t, level=lv)
        for r, dp, q, e, t, lv in [
            ("lubrication_L0", 2e3, 1.9e-8, 4e-3, 0.8, 0),
            ("stokes_L0", 2e3, 1.88e-8, 7e-3, 9.0, 0),
            ("stokes_L1", 2e3, 1.88e-8, 2e-3, 40.0, 1),
        ]
    ]
    write_tradeoff(
        path,
        rows,
        {"conforming": {"dp_ref": np.array([2e3]), "Q_ref": np.array([1.881e-8]), "levels": [0, 1]}},
        "synthetic",
        [("dp_ref", "Pa"), ("Q_ref", "m^3/s")],
        [("dp", "Pa"), ("Q", "m^3/s"), ("error_Q", "1"), ("time", "s"), ("level", "1")],
    )
    comp = directory / "experiments.h5"
    rung = "lubrication/fvk/rigid L0"

    def q_minus(predicted, role="prediction", rung=rung):
        return {"quantity": "flow_rate", "knots": ["[AB]"], "unit": "ml/min", "measured": -6.8,
                "predicted": predicted, "entries": ["rectifier_limit_minus"], "kind": "value", "role": role,
                "error": 0.05, "rung": rung}  # fmt: skip

    inferred = {
        "quantity": "Q_40",
        "knots": ["[12]"],
        "unit": "ml/min",
        "measured": 2.0,
        "kind": "inferred",
        "rung": rung,
    }
    calibration = {"constant": "E", "stated": 1.2e6, "value": 7.75e5, "target": "rectifier_limit_minus",
                   "measured": -6.8, "precision": 0.05, "slope": 0.64, "sigma": 8.9e3, "sigma_numerical": 2e4,
                   "evaluations": [], "rung": rung, "converged": True, "message": ""}  # fmt: skip
    comparison.write_comparison(
        comp,
        {
            "E_paper": 1.2e6,
            "E_calibrated": 7.75e5,
            "constant": "E",
            "stated": 1.2e6,
            "rung_name": rung,
            "calibration": calibration,
            "status": "done",
        },  # fmt: skip
        {
            "stated": [q_minus(-5.1), inferred],
            "fitted": [q_minus(-6.8, "calibration target"), inferred],
            "reduced": [q_minus(-1.02, rung="reduced")],
        },
        {"calibration_12": {"dp": (DP, "Pa"), "Q": (2.0e-11 * DP**0.9, "m^3/s")}},
        table_attrs={"stated": {"title": f"{rung}, stated E"}, "fitted": {"title": f"{rung}, E fitted"}},
    )
    write_synthetic_law(directory / "law.h5")
    return path, comp


def build(directory: Path) -> tuple[Path, Path, Path]:
    """(results file, comparison file, index.html) with the report built in ``directory``."""
    from fsi_knot.report import build_report

    path, comp = write_synthetic(directory)
    return path, comp, build_report([path, comp, directory / "law.h5"], directory / "report")
