"""Junction-law files read with the results files' open-and-check and a schema (issue 39, item 12):
a damaged or malformed law file is one line on stderr and exit 2, in seconds, never a traceback, a
hang or numbers read from nonsense, and the file is left as it was; a law of extreme but valid
values leaks no numpy warnings (item 19). The last test mutates a valid law file in many ways.

The law files are the small synthetic one of `law_helpers.write_synthetic_law` (milliseconds to make).
"""

import json
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest
from law_helpers import patch_walk, write_synthetic_law

from fsi_knot.cli import main
from fsi_knot.core.errors import InputError
from fsi_knot.results import opening


@pytest.fixture(scope="module")
def law_file(tmp_path_factory):
    """A small valid law file (`law_helpers.write_synthetic_law`); copy it before changing it."""
    return write_synthetic_law(tmp_path_factory.mktemp("law") / "law.h5")


@pytest.fixture
def walk_here(monkeypatch):
    """`check_integrity`'s walk in this process (`law_helpers.patch_walk`): for files h5py changed."""
    patch_walk(monkeypatch)


ROOT = Path(__file__).resolve().parents[2]
ARGV = ["reduced", "[1342]", "--dp", "10kPa", "-20kPa", "40kPa", "--json"]


def reduced_with(capsys, path):
    """(status, stdout, stderr lines) of ``reduced [1342] --law path --json``, in process."""
    status = main([*ARGV, "--law", str(path)])
    out, err = capsys.readouterr()
    return status, out, err.strip().splitlines()


def refused(capsys, path, *texts):
    """The law file ``path`` is refused: exit 2, one line naming the file and ``texts``, nothing on
    stdout; the file is left as it was."""
    before = Path(path).read_bytes()
    status, out, lines = reduced_with(capsys, path)
    assert status == 2 and out == "" and len(lines) == 1, (status, out, lines)
    assert lines[0].startswith("fsi-knot reduced: error: ") and Path(path).name in lines[0], lines[0]
    for t in texts:
        assert t in lines[0], (t, lines[0])
    assert Path(path).read_bytes() == before
    return lines[0]


def mutated(src, tmp_path, change, name="law.h5"):
    """A copy of the law file ``src`` with ``change(f)`` applied through h5py."""
    p = tmp_path / name
    shutil.copy(src, p)
    with h5py.File(p, "a") as f:
        change(f)
    return p


def replace(f, where, data, units=None):
    units = f[where].attrs.get("units", "1") if units is None and where in f else units
    del f[where]
    f[where] = data
    if units is not None:
        f[where].attrs["units"] = units


def test_the_synthetic_law_reads(law_file, capsys):
    status, out, lines = reduced_with(capsys, law_file)
    assert status == 0 and lines == [], lines
    d = json.loads(out)
    assert all(d["converged"]) and d["law_fidelity"] == "lubrication"
    # without --dp: the sweep of the scene the law was tabulated for (the paper's, 41 points to 40 kPa)
    assert main(["reduced", "[12]", "--law", str(law_file), "--json"]) == 0
    dp = json.loads(capsys.readouterr().out)["dp"]
    assert len(dp) == 41 and dp[0] == 0 and dp[-1] == 40e3


@pytest.mark.parametrize(
    "change, texts",
    [
        (lambda f: f.__delitem__("law/R_upper"), ["dataset /law/R_upper is missing"]),
        (lambda f: f.move("law/R_lower", "law/R_low"), ["dataset /law/R_lower is missing"]),
        (lambda f: f.move("check/Q", "check/Q2"), ["dataset /check/Q is missing"]),
        (lambda f: replace(f, "law/R_upper", np.full((1, 5, 4), "5e9", dtype="S8")), ["not floating-point"]),
        (lambda f: replace(f, "law/zeta_max", np.zeros((1, 5, 3))), ["shape (1, 5, 3), not (1, 5, 4)"]),
        (lambda f: replace(f, "law/s", np.array([0.01, 0.2, np.nan, 0.9])), ["/law/s holds NaN"]),
        (lambda f: replace(f, "law/P", np.array([0.0, 1e4, 5e3, 2e4, 4e4])), ["/law/P does not increase"]),
        (lambda f: replace(f, "law/P", np.array([1.0, 1e4, 2e4, 3e4, 4e4])), ["/law/P does not start at 0"]),
        (lambda f: replace(f, "law/P", np.array([0.0, 1e4, 2e4, 3e4, 5e4])), ["not at dp_max"]),
        (lambda f: f["law/P"].attrs.__setitem__("units", "kPa"), ["units 'kPa', not 'Pa'"]),
        (lambda f: (f.__delitem__("law/Q"), f.create_group("law/Q")), ["/law/Q is not a dataset"]),
        (lambda f: (f.__delitem__("law/P"), f.__setitem__("law/P", h5py.SoftLink("/law/P"))), ["/law/P"]),
        (lambda f: f.__setitem__("law/loop", f["law"]), ["link cycle"]),
        (lambda f: f.__delitem__("check"), ["/check is missing"]),
        (lambda f: f.attrs.__delitem__("R_tube"), ["attribute 'R_tube' is missing"]),
        (lambda f: f.attrs.__setitem__("first", "upper"), ["attribute first is not JSON"]),
        (lambda f: f.attrs.__setitem__("level", "zero"), ["attribute level = 'zero' is not an integer"]),
        (lambda f: f.attrs.__setitem__("symmetric", 0), ["needs first = ['upper', 'lower']"]),
        (lambda f: f.attrs.__setitem__("scene", "[membrane]\nE = -1\n"), ["attribute scene is not a valid scene"]),
        (lambda f: f.attrs.__setitem__("format_version", 7), ["version 7 is newer"]),
        (lambda f: f.attrs.__setitem__("error", json.dumps({"R_upper": 1e300})), ["attribute error: R_upper"]),
    ],
)
def test_malformed_law_files_are_one_line(law_file, tmp_path, capsys, walk_here, change, texts):
    """Missing, renamed, retyped or reshaped datasets and attributes, axes with NaN or that do not
    increase, a group where a dataset belongs, a link loop, a link cycle: one line, exit 2."""
    refused(capsys, mutated(law_file, tmp_path, change), *texts)


@pytest.mark.parametrize("value", [-5e9, 0.0, np.nan, np.inf, 1e-300, 1e300])
def test_bad_resistances_are_refused(law_file, tmp_path, capsys, walk_here, value):
    """Negative, zero, NaN, infinite or absurd resistances in the table or the lumped network: refused
    (they used to be read, giving numbers or "not converged")."""

    def table(f):
        a = f["law/R_lower"][()]
        a[0, 2, 1] = value
        replace(f, "law/R_lower", a)

    refused(capsys, mutated(law_file, tmp_path, table), "/law/R_lower holds resistances outside")
    lumped = mutated(law_file, tmp_path, lambda f: f.attrs.__setitem__("R_straight_upper", value), "lumped.h5")
    if not 0.0 <= value < 1.0:  # a straight length of 0 m has no resistance: 0 (and next to it) is valid
        refused(capsys, lumped, "attribute R_straight_upper")


def test_damaged_bytes_are_one_line_and_never_hang(law_file, tmp_path):
    """A bad checksum (a flipped byte in a data chunk) and a zeroed global heap block (where the string
    attributes live; HDF5 1.10 loops forever reading it) give one line and exit 2, in seconds: the
    real command line, in a subprocess that a hang would time out."""
    good = law_file.read_bytes()
    with h5py.File(law_file, "r") as f:
        chunk = f["law/R_upper"].id.get_chunk_info(0).byte_offset
    flipped = bytearray(good)
    flipped[chunk : chunk + 8] = bytes(b ^ 0x5A for b in flipped[chunk : chunk + 8])
    heap = bytearray(good)
    i = heap.index(b"GCOL")
    heap[i + 16 : i + 16 + 2000] = bytes(2000)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    procs = {}
    for name, data in (("checksum", flipped), ("heap", heap)):
        p = tmp_path / f"{name}.h5"
        p.write_bytes(bytes(data))
        procs[name] = (
            p,
            bytes(data),
            subprocess.Popen(
                [sys.executable, "-m", "fsi_knot", *ARGV, "--law", str(p)],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
                env=env,
            ),
        )
    for name, (p, data, proc) in procs.items():
        try:
            out, err = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            pytest.fail(f"reduced --law on a law file with a damaged {name} did not end")
        lines = err.strip().splitlines()
        assert proc.returncode == 2 and out == "" and len(lines) == 1, (name, err)
        assert "is damaged" in lines[0] and p.name in lines[0], lines[0]
        assert p.read_bytes() == data


def test_a_fifo_or_a_directory_is_not_a_law_file(tmp_path, capsys):
    fifo = tmp_path / "law.h5"
    os.mkfifo(fifo)
    status, out, lines = reduced_with(capsys, fifo)
    assert status == 2 and len(lines) == 1 and "not a regular file" in lines[0], lines
    status, out, lines = reduced_with(capsys, tmp_path)
    assert status == 2 and len(lines) == 1 and "is a directory" in lines[0], lines


def test_extreme_valid_values_leak_no_numpy_warnings(law_file, tmp_path, capsys, walk_here):
    """Resistances at the ends of the allowed range and a network without lumped parts: the command
    answers (converged or not, each point reported) without a numpy warning; beyond the range, the
    file is refused (it used to be read, with overflow and division warnings)."""

    def extreme(f):
        for name in ("R_upper", "R_lower"):
            a = f[f"law/{name}"][()]
            replace(f, f"law/{name}", np.where(a > 5e9, 1e20, 1.0))
        for key in ("R_tube", "R_straight_upper", "R_straight_lower"):
            f.attrs[key] = 0.0

    p = mutated(law_file, tmp_path, extreme)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        status = main(["reduced", "[135642]", "--law", str(p), "--dp", "-1e8", "-40kPa", "0", "1", "40kPa", "1e8"])
    out, err = capsys.readouterr()
    assert status in (0, 1) and "Warning" not in err, err
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)], [str(w.message) for w in caught]

    def tiny(f):
        extreme(f)
        replace(f, "law/R_upper", np.full((1, 5, 4), 1e-300))

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        refused(capsys, mutated(law_file, tmp_path, tiny, "tiny.h5"), "/law/R_upper holds resistances outside")
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)]


def test_law_files_are_checked_in_a_child_with_a_time_limit(law_file, tmp_path, monkeypatch):
    """`read_law` runs the same check as results files: a read that does not end is damage, after the
    time limit (here the child's walk is made to sleep)."""
    from fsi_knot.results.law import read_law

    calls = []
    real = opening._check_in_child
    monkeypatch.setattr(opening, "_check_in_child", lambda p, t, kind="results": calls.append(kind) or real(p, t, kind))
    read_law(law_file)
    assert calls == ["law"]
    monkeypatch.setattr(opening, "CHECK_BASE_TIME", 0.01)
    monkeypatch.setattr(opening, "CHECK_RATE", 1e15)
    with pytest.raises(InputError, match="did not finish within|is damaged"):
        read_law(law_file)


# ---- fuzz: many mutations of a valid law file ------------------------------------------------------
def _structural_mutations(f0):
    """(label, change) pairs: every dataset deleted, renamed, and retyped, reshaped or made a group
    (in turn); every root attribute deleted, and set to text, NaN or a list (in turn)."""
    out = []
    datasets = [f"{g}/{n}" for g in ("law", "check") for n in f0[g]]
    changes = (
        ("text", lambda f, d: replace(f, d, np.full(f[d].shape, "x", dtype="S1"))),
        ("shorter", lambda f, d: replace(f, d, f[d][()][..., :-1])),
        ("group", lambda f, d: (f.__delitem__(d), f.create_group(d))),
    )
    for i, d in enumerate(datasets):
        op, change = changes[i % len(changes)]
        out.append((f"delete {d}", lambda f, d=d: f.__delitem__(d)))
        out.append((f"rename {d}", lambda f, d=d: f.move(d, d + "_old")))
        out.append((f"{op} {d}", lambda f, d=d, change=change: change(f, d)))
    values = (("text", "garbage"), ("nan", np.nan), ("list", [1.0, 2.0]))
    for i, key in enumerate(f0.attrs):
        op, value = values[i % len(values)]
        out.append((f"delete attr {key}", lambda f, k=key: f.attrs.__delitem__(k)))
        out.append((f"{op} attr {key}", lambda f, k=key, v=value: f.attrs.__setitem__(k, v)))
    return out


def _byte_mutations(data: bytes, rng):
    """(label, bytes) pairs: truncations, zeroed blocks and flipped bytes at seeded offsets."""
    n = len(data)
    out = [(f"truncate {k}", data[: int(n * k)]) for k in (0.5, 0.999)]
    for off in rng.integers(0, n - 512, 3):
        z = bytearray(data)
        z[off : off + 512] = bytes(512)
        out.append((f"zero 512 at {off}", bytes(z)))
    for off in rng.integers(0, n - 16, 3):
        b = bytearray(data)
        b[off : off + 16] = bytes(x ^ 0xA5 for x in b[off : off + 16])
        out.append((f"flip 16 at {off}", bytes(b)))
    return out


def test_fuzz_law_file(law_file, tmp_path, capsys, monkeypatch):
    """Every mutation of the valid law file gives one line and exit 2, or reads exactly as the intact
    file (the same JSON, but for its wall time and path); none changes the file. Mutations made
    through h5py (well-formed HDF5: no loops) are checked with the child's walk run in process (fast);
    byte-level ones (truncation, zeroed blocks, flipped bytes; seed fixed) with the real child."""
    _, base, _ = reduced_with(capsys, law_file)

    def same(out):
        a, b = json.loads(out), json.loads(base)
        return {k: v for k, v in a.items() if k not in ("wall_time", "law")} == {
            k: v for k, v in b.items() if k not in ("wall_time", "law")
        }

    def check(label, p):
        before = p.read_bytes()
        status, out, lines = reduced_with(capsys, p)
        assert p.read_bytes() == before, label
        if status == 0:
            assert same(out) and not lines, (label, lines)
            return "same"
        assert status == 2 and out == "" and len(lines) == 1, (label, status, lines)
        assert lines[0].startswith("fsi-knot reduced: error: ") and p.name in lines[0], (label, lines[0])
        return "refused"

    outcomes = {}
    with h5py.File(law_file, "r") as f0:
        structural = _structural_mutations(f0)
    with monkeypatch.context() as m:  # h5py-made files: the child's walk in process
        patch_walk(m)
        for i, (label, change) in enumerate(structural):
            outcomes[label] = check(label, mutated(law_file, tmp_path, change, f"s{i}.h5"))
    rng = np.random.default_rng(39)
    for i, (label, data) in enumerate(_byte_mutations(law_file.read_bytes(), rng)):
        p = tmp_path / f"b{i}.h5"
        p.write_bytes(data)
        outcomes[label] = check(label, p)
    refused_ = [k for k, v in outcomes.items() if v == "refused"]
    assert len(outcomes) > 100 and len(refused_) > 0.8 * len(outcomes), outcomes
    # what the layout holds is required: any change to a dataset is refused, never read as other
    # numbers; so is any change to an attribute the reader uses
    assert all(v == "refused" for k, v in outcomes.items() if k.split()[0] in ("delete", "rename") and "attr" not in k)
    used = ("first", "R_tube", "R_straight_upper", "R_straight_lower", "error", "symmetric", "dp_max", "scene")
    assert all(v == "refused" for k, v in outcomes.items() if "attr" in k and k.split()[-1] in used), outcomes
