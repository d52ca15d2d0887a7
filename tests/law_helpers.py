"""Helpers of the command-line and report tests: a small junction-law file of the layout `fsi-knot law`
writes (`write_synthetic_law`), and the integrity check's walk in process (`patch_walk`). In tests/,
beside conftest.py, so that every test folder imports the one writer; not a conftest.py: other test
modules import the top-level one as `conftest`, which a second conftest module would shadow."""

import numpy as np

from fsi_knot.results.law import FIELDS  # the table's fields and their units (docs/results.md)


def write_synthetic_law(path, scale: float = 1.0):
    """A 5 x 4 junction-law file with every dataset and attribute `fsi-knot law` writes, and smooth
    made-up resistances (no unit solves: milliseconds). The reader and `reduced --law` take it as a
    real one; the numbers mean nothing physical beyond their size (about the paper's unit)."""
    from fsi_knot.core.scene import Scene, scene_to_toml
    from fsi_knot.reduced.law import law_grid, validation_points
    from fsi_knot.results.law import write_law

    scene = Scene.paper()
    P, s = law_grid(4e4, 5, 4)
    cP, cs = validation_points(P, s)

    def table(PP, SS):
        t = np.sqrt(PP / 4e4)
        Ru = 5e9 * scale * (1 - 0.3 * t * SS)
        Rl = 5e9 * scale * np.exp(2 * t * (1 - SS))
        z = 1e-5 * t
        return {
            "Q": PP / (Ru + Rl + 4e10),
            "R_upper": Ru,
            "R_lower": Rl,
            "zeta_max": z,
            "min_gap_ratio": 1 - z / 2.5e-4,
            "max_strain": 1e3 * z,
            "max_slope": 1e4 * z,
            "converged": np.ones(np.shape(PP), np.int8),
        }

    PP, SS = np.meshgrid(P, s, indexing="ij")
    law = {"P": (P, "Pa"), "s": (s, "1"), **{k: (v[None], FIELDS[k]) for k, v in table(PP, SS).items()}}
    check = {"P": (cP, "Pa"), "s": (cs, "1"), **{k: (v[None], FIELDS[k]) for k, v in table(cP, cs).items()}}
    attrs = {
        "fidelity": "lubrication",
        "level": 0,
        "dp_max": 4e4,
        "fluid_solves": 2 * len(cP) + PP.size,
        "refinements": 0,
        "refine_to": -1.0,
        "wall_time": 1.0,
        "R0_upper": 5e9 * scale,
        "R0_lower": 5e9 * scale,
        "scene": scene_to_toml(scene),
        "scene_name": scene.name,
        "first": ["upper"],
        "symmetric": True,
        "R_tube": 7.9e9,
        "R_straight_upper": 1.6e10,
        "R_straight_lower": 1.6e10,
        "error": {"R_upper": 1e-3, "R_upper_median": 1e-4, "R_lower": 1e-2, "R_lower_median": 1e-3},
        "n_failed": 0,
    }
    write_law(path, law, check, attrs, force=True)
    return path


def walk_in_process(p, kind):
    """`fsi_knot.results.opening._check_in_child` without the child: the same walk, in this process."""
    import contextlib
    import io

    from fsi_knot.core.errors import InputError
    from fsi_knot.results import opening

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        status = opening.walk_file(str(p), kind)
    if status == 2:
        raise InputError(err.getvalue().strip().splitlines()[-1])
    if status:
        raise opening.damaged(p, err.getvalue().strip().splitlines()[-1], kind=kind)


def patch_walk(monkeypatch) -> None:
    """Put `walk_in_process` in place of `check_integrity`'s child: for files h5py wrote or changed,
    well-formed HDF5 that cannot make the library loop (a second saved each); byte-level damage
    keeps the child."""
    from fsi_knot.results import opening

    monkeypatch.setattr(opening, "_check_in_child", lambda p, t, kind="results": walk_in_process(p, kind))
