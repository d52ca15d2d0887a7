"""The results writer: moving runs between files (the MPI part files of a study), checkpoints."""

import h5py
import numpy as np

from fsi_knot.results.writer import RunWriter, checksummed, create_store, h5_open, merge_runs


def test_merge_copies_runs_with_many_attributes_exactly(tmp_path):
    """A run group with more attributes than HDF5 keeps compact (dense storage: > 8), checksummed
    chunked datasets, a variable-length string attribute and a nested group: merged into the
    results file unchanged. (HDF5 1.10.8's H5Ocopy crashes with a segmentation fault on such a
    group in the checksummed format; this test then dies instead of failing.)"""
    part = tmp_path / "r.h5.part0"
    data = np.linspace(0.0, 1.0, 7)
    with h5_open(part, "w") as f:
        g = f.require_group("runs/scene/k12/stokes_L0")
        for i in range(12):
            g.attrs[f"a{i}"] = float(i)
        g.attrs["warnings"] = '["a warning"]'
        g.attrs["fidelity"] = "stokes"  # what makes it a run (results.schema.is_run)
        g.attrs["n_done"] = np.int64(7)
        d = g.create_dataset("Q", data=data, **checksummed(data))
        d.attrs["units"] = "m^3/s"
        g.create_group("history/p0000").create_dataset("residual", data=np.array([1.0, 1e-7]))
        g.create_dataset("fidelity_name", data="stokes")
    out = tmp_path / "r.h5"
    with h5_open(out, "w") as f:
        f.attrs["study"] = "x"
    merge_runs(out, [part])
    assert not part.exists()
    with h5py.File(out, "r") as f:
        g = f["runs/scene/k12/stokes_L0"]
        assert {k: g.attrs[k] for k in g.attrs if k.startswith("a")} == {f"a{i}": float(i) for i in range(12)}
        assert g.attrs["warnings"] == '["a warning"]' and g.attrs["n_done"] == 7
        assert g.attrs.get_id("n_done").dtype == np.int64
        assert np.array_equal(g["Q"][()], data) and g["Q"].fletcher32 and g["Q"].attrs["units"] == "m^3/s"
        assert np.array_equal(g["history/p0000/residual"][()], [1.0, 1e-7])
        assert g["fidelity_name"][()] == b"stokes"
        assert f.attrs["study"] == "x"


def test_the_checkpoint_seeds_a_resumed_run_without_fields_and_is_rewritten_in_place(tmp_path):
    """A run stored without membrane maps still restarts its predictor: `seeds` returns the last
    checkpointed states (sub-steps of a point not stored included), in order, as written; the
    checkpoint is rewritten in place, so a long sweep does not grow the file by a copy per point;
    a checkpoint with another number of dofs replaces the old one. The sub-step sequence it was
    taken in is kept for its point, and dropped by a checkpoint taken outside sub-steps."""
    path = tmp_path / "r.h5"
    create_store(path, {"study": "", "study_name": "t"})
    w = RunWriter(path, "runs/s/k12/stokes_L0")
    w.start({"scene": "", "fidelity": "stokes", "level": 0, "knot": "[12]", "n_points": 9})
    assert w.seeds() == []  # nothing converged yet
    rng = np.random.default_rng(0)
    states = [(1e3 * (k + 1), rng.standard_normal(5000)) for k in range(6)]
    w.append({"dp": 1e3, "Q": 1e-11, "converged": True})
    w.checkpoint(states[:1])
    w.checkpoint(states[:3])
    size = path.stat().st_size
    for k in range(4, 7):  # three more points' states, at most 4 kept
        w.checkpoint(states[k - 4 : k])
    assert path.stat().st_size <= size + 4096
    seeds = w.seeds()
    assert [d for d, _ in seeds] == [3e3, 4e3, 5e3, 6e3]
    for (d, z), (d0, z0) in zip(seeds, states[2:6]):
        assert d == d0 and np.array_equal(z, z0)
    assert [d for d, _ in w.seeds(count=2)] == [5e3, 6e3]
    assert w.carried_time(0) == 0.0  # a checkpoint without its point says nothing was carried
    w.checkpoint(states[2:6], point=3, elapsed=12.5)
    assert w.carried_time(3) == 12.5 and w.carried_time(4) == 0.0
    assert w.sequence(3) == ()  # written outside sub-steps
    w.checkpoint(states[2:6], point=3, elapsed=13.0, sequence=[4.5e3, 6e3, 8e3])
    assert w.sequence(3) == (4.5e3, 6e3, 8e3) and w.sequence(2) == ()  # only for its own point
    w.checkpoint(states[2:6], point=3, elapsed=14.0)  # out of the sub-steps again: the sequence goes
    assert w.sequence(3) == ()
    w.checkpoint([(7e3, np.ones(3))])
    assert [(d, list(z)) for d, z in w.seeds()] == [(7e3, [1.0, 1.0, 1.0])]
    with h5py.File(path, "r") as f:
        c = f["runs/s/k12/stokes_L0/checkpoint"]
        assert c["zeta_dofs"].fletcher32 and c["dp"].attrs["units"] == "Pa" and c["zeta_dofs"].attrs["units"] == "m"


def test_the_checkpoint_keeps_the_fluids_state_at_one_of_its_states(tmp_path):
    """`checkpoint`'s ``flow`` (the junction's `flow_seed`: a channel state per side) comes back
    from `flow_seed` as written, with its pressure drops (and an unsteady point's coupled state
    where given); it is rewritten in place (a sweep of
    60 000 values a side per point does not grow the file), removed by a checkpoint without one,
    and ignored when its dp is not among the checkpoint's states (it could not seed them)."""
    path = tmp_path / "r.h5"
    create_store(path, {"study": "", "study_name": "t"})
    w = RunWriter(path, "runs/s/k12/navier-stokes_L0")
    w.start({"scene": "", "fidelity": "navier-stokes", "level": 0, "knot": "[12]", "n_points": 9})
    assert w.flow_seed() is None
    rng = np.random.default_rng(1)
    z = [(1e3, rng.standard_normal(50)), (2e3, rng.standard_normal(50))]
    flow = {"upper": (1500.0, rng.standard_normal(60000)), "lower": (500.0, rng.standard_normal(40000))}
    w.checkpoint(z, flow=(2e3, flow))
    size = path.stat().st_size
    for k in range(3):
        w.checkpoint(z, flow=(2e3, {s: (d + k, v + k) for s, (d, v) in flow.items()}))
    assert path.stat().st_size <= size + 4096
    dp, got, x = w.flow_seed()
    assert dp == 2e3 and set(got) == {"upper", "lower"} and x is None
    for side, (drop, values) in flow.items():
        assert got[side][0] == drop + 2 and np.array_equal(got[side][1], values + 2)
    w.checkpoint(z, flow=(2e3, flow, np.arange(7.0)))  # an unsteady point's last step
    dp, got, x = w.flow_seed()
    assert np.array_equal(x, np.arange(7.0)) and np.array_equal(got["upper"][1], flow["upper"][1])
    w.checkpoint(z, flow=(2e3, flow))
    assert w.flow_seed()[2] is None
    w.checkpoint(z[:1], flow=(2e3, flow))  # 2 kPa is not a state of this checkpoint
    assert w.flow_seed() is None
    w.checkpoint(z)
    assert w.flow_seed() is None
    with h5py.File(path, "r") as f:
        assert "flow" not in f["runs/s/k12/navier-stokes_L0/checkpoint"]


def test_the_unsteady_points_of_a_run_are_named_for_its_resume(tmp_path):
    path = tmp_path / "r.h5"
    create_store(path, {"study": "", "study_name": "t"})
    w = RunWriter(path, "runs/s/k12/navier-stokes_L0")
    w.start({"scene": "", "fidelity": "navier-stokes", "level": 0, "knot": "[12]", "n_points": 9})
    assert w.unsteady_points() == []
    for dp, u in ((24e3, 0), (28e3, 1), (32e3, 0), (36e3, 1)):
        w.append({"dp": dp, "Q": 1e-7, "converged": True, "unsteady": u})
    assert w.unsteady_points() == [28e3, 36e3]


def test_an_unsteady_points_integration_state_comes_back_as_written_and_goes_with_its_point(tmp_path):
    """`checkpoint_transient` keeps the state of an unsteady point in flight: read back by
    `transient` exactly (nested names, 0-d values, empty and 2-D arrays), rewritten in place as
    its series grow (24 hand-overs of 2 h do not grow the file by a copy each), names no longer
    in the state dropped; it is read only for its own point, counts the point's elapsed time,
    is unreadable while being written (its ``point`` -1), and goes with a new set of states
    (`checkpoint`) and with the point's `append`."""
    path = tmp_path / "r.h5"
    create_store(path, {"study": "", "study_name": "t"})
    w = RunWriter(path, "runs/s/k12/navier-stokes_L0")
    w.start({"scene": "", "fidelity": "navier-stokes", "level": 0, "knot": "[12]", "n_points": 9})
    rng = np.random.default_rng(2)
    w.checkpoint([(28e3, rng.standard_normal(50))], point=8, elapsed=40.0)  # the failed steady attempt
    assert w.transient(8) is None

    def state(n):
        return {
            "dp": np.array(32e3),
            "loop/since": np.array(3.0),
            "fluid/upper/w": rng.standard_normal(6000),
            "fluid/upper/x_hist1": rng.standard_normal((400, 3)),
            "accelerator/V": np.zeros((0, 50)) if n < 2 else rng.standard_normal((n, 50)),
            "accelerator/counts": np.arange(n, dtype=int),
            "run/t": np.arange(10.0 * (n + 1)),
            "recent/x": rng.standard_normal((min(10 * (n + 1), 150), 50)),
        }

    first = state(0)
    w.checkpoint_transient(first, point=8, elapsed=100.0)
    got = w.transient(8)
    assert set(got) == set(first) and all(np.array_equal(got[k], v) for k, v in first.items())
    assert got["accelerator/counts"].dtype.kind == "i" and got["accelerator/V"].shape == (0, 50)
    assert w.carried_time(8) == 100.0 and w.transient(9) is None
    size = path.stat().st_size
    for n in range(1, 25):
        last = state(n)
        if n == 24:
            del last["fluid/upper/x_hist1"], last["loop/since"]
        w.checkpoint_transient(last, point=8, elapsed=100.0 + n)
    got = w.transient(8)
    assert set(got) == set(last) and all(np.array_equal(got[k], v) for k, v in last.items())
    assert path.stat().st_size <= size + 24 * 6000 * 8 / 4, path.stat().st_size - size  # in place
    with h5py.File(path, "a") as f:
        f["runs/s/k12/navier-stokes_L0/checkpoint/transient"].attrs["point"] = -1  # killed while writing
    assert w.transient(8) is None
    w.checkpoint_transient(last, point=8, elapsed=130.0)
    w.append({"dp": 32e3, "Q": 1e-7, "converged": True, "unsteady": 1})  # point 0 here: not point 8's
    assert w.transient(8) is not None
    w.checkpoint([(32e3, rng.standard_normal(50))], point=8)
    assert w.transient(8) is None
    w.checkpoint([(32e3, rng.standard_normal(50))], point=1)
    w.checkpoint_transient(last, point=1, elapsed=1.0)
    assert w.transient(1) is not None
    w.append({"dp": 36e3, "Q": 1e-7, "converged": True, "unsteady": 1})  # point 1 stored
    assert w.transient(1) is None
    with h5py.File(path, "r") as f:
        assert "transient" not in f["runs/s/k12/navier-stokes_L0/checkpoint"]
