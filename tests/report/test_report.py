"""`fsi-knot report` from a results file alone: the sections, the values shown against the file,
failed points with their reasons, the stored analyses, the XDMF of the maps, and bad input."""

from __future__ import annotations

import html
import json
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest
from synthetic import FAILED, RUN, WHY, build

from fsi_knot.core.units import convert
from fsi_knot.results.xdmf import read_step


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """(results file, comparison file, index.html) of the synthetic report."""
    return build(tmp_path_factory.mktemp("report"))


def _text(index) -> str:
    return index.read_text(encoding="utf-8")


def test_sections_and_figures(synthetic):
    _, _, index = synthetic
    page = _text(index)
    for anchor in (
        "files",
        "runs",
        "validity",
        "curves",
        "histories",
        "failures",
        "calibration",
        "knots",
        "tradeoff",
        "experiments",
        "laws",
        "fields",
        "provenance",
    ):
        assert f'<section id="{anchor}">' in page, anchor
        assert f'href="#{anchor}"' in page, anchor
    figs = re.findall(r'<img src="([^"]+)"', page)
    assert figs and all((index.parent / f).is_file() for f in figs)
    assert any("curves" in f for f in figs) and any("history" in f for f in figs) and any("tradeoff" in f for f in figs)


def test_every_point_value_is_the_files(synthetic):
    """Each numeric cell carries its SI value: every Q shown for the run equals the stored Q, and
    the shown text is that value in ml/min."""
    path, _, index = synthetic
    page = _text(index)
    block = page.split(f'<details id="run-f0-{RUN.replace("/", "-")}">', 1)[1].split("</details>", 1)[0]
    cells = re.findall(r'<td class="num" data-si="([^"]+)" data-unit="ml/min">([^<]+)</td>', block)
    with h5py.File(path, "r") as f:
        Q = f[RUN]["Q"][:]
    assert len(cells) == len(Q)
    for (si, shown), q in zip(cells, Q):
        assert float(si) == q
        assert float(html.unescape(shown)) == pytest.approx(convert(q, "ml/min"), rel=1e-3)


def test_failed_point_and_its_reason(synthetic):
    path, _, index = synthetic
    page = _text(index)
    section = page.split('<section id="failures">', 1)[1].split("</section>", 1)[0]
    assert html.escape(WHY) in section
    with h5py.File(path, "r") as f:
        dp = f[RUN]["dp"][FAILED]
        assert json.loads(f[RUN].attrs["failures"])[str(FAILED)] == WHY
    assert f'data-si="{dp!r}"' in section


def test_validity_flags_named_from_the_file(synthetic):
    path, _, index = synthetic
    with h5py.File(path, "r") as f:
        legend = json.loads(f.attrs["validity_flags"])
        assert json.loads(f[RUN]["validity"].attrs["validity_flags"]) == legend
    section = _text(index).split('<section id="validity">', 1)[1].split("</section>", 1)[0]
    for text in legend.values():
        name, meaning = text.split(": ", 1)
        assert html.escape(meaning) in section and f">{name}<" in section


def test_stored_analyses_are_tabulated(synthetic):
    path, _, index = synthetic
    page = _text(index)
    cal = page.split('<section id="calibration">', 1)[1].split("</section>", 1)[0]
    with h5py.File(path, "r") as f:
        L = f[f"calibration/{RUN.split('/', 1)[1]}/b"].attrs["L_eff"]
    assert f'data-si="{L!r}" data-unit="mm"' in cal
    assert "stokes_L1" in page.split('<section id="tradeoff">', 1)[1]
    exp = page.split('<section id="experiments">', 1)[1].split("</section>", 1)[0]
    assert "Q_40" in exp and 'data-si="775000.0" data-unit="MPa"' in exp and 'data-si="8900.0"' in exp
    assert "2 (inferred)" in exp and "-6.8 ± 0.05 (target)" in exp and "fig-experiments.png" in exp
    joined = exp.split('class="experiments-joined"', 1)[1].split("</table>", 1)[0]
    # stated -5.1 within 30 % of -6.8; fitted: only the target, not counted; reduced -1.02 not within
    assert "within 30 %" in joined and "<td>1 / 1</td><td>0 / 0</td><td>0 / 1</td>" in joined
    laws = page.split('<section id="laws">', 1)[1].split("</section>", 1)[0]
    with h5py.File(path.parent / "law.h5", "r") as f:
        dp_max, error = float(f.attrs["dp_max"]), json.loads(f.attrs["error"])
    assert f'data-si="{dp_max!r}" data-unit="kPa"' in laws
    assert f'data-si="{error["R_lower"]!r}" data-unit="%"' in laws and f'data-si="{error["R_upper"]!r}"' in laws


def test_xdmf_steps_through_the_sweep(synthetic):
    """The membrane maps' XDMF: its time values are the stored dp, and a step read back through
    its references is the stored row."""
    path, _, index = synthetic
    files = sorted((index.parent / "fields").glob("*.xdmf"))
    assert len(files) == 1
    root = ET.parse(files[0]).getroot()
    times = [float(t.get("Value")) for t in root.iter("Time")]
    with h5py.File(path, "r") as f:
        dp, zeta = f[RUN]["dp"][:], f[RUN]["fields/zeta"][:]
    assert times == list(dp)
    for step in (0, len(times) - 1):
        t, z = read_step(files[0], step, "zeta")
        assert t == dp[step] and np.array_equal(z, zeta[step])


def test_every_dataset_is_described(synthetic):
    path, _, _ = synthetic
    missing = []
    with h5py.File(path, "r") as f:
        f.visititems(
            lambda name, obj: missing.append(name)
            if isinstance(obj, h5py.Dataset) and not obj.attrs.get("description")
            else None
        )
    assert not missing


def test_cli_refuses_a_file_that_is_not_results(tmp_path):
    bad = tmp_path / "x.h5"
    bad.write_text("not hdf5")
    r = subprocess.run(
        [sys.executable, "-m", "fsi_knot", "report", str(bad), "-o", str(tmp_path / "r")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "x.h5" in r.stderr
    assert not (tmp_path / "r").exists()


def test_cli_writes_the_report(synthetic, tmp_path):
    path, comp, _ = synthetic
    r = subprocess.run(
        [sys.executable, "-m", "fsi_knot", "report", str(path), str(comp), "-o", str(tmp_path / "r"), "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["index"].endswith("index.html") and (tmp_path / "r" / "index.html").is_file() and d["figures"]
