"""The paper's quoted values (fsi_knot/data/experiments.toml), its definitions, and the predictions table."""

import math

import numpy as np
import pytest

from fsi_knot.analysis.experiments import (
    Row,
    actuation_pressure,
    calibration_targets,
    fit_range_rows,
    flow_at,
    format_rows,
    is_non_monotonic,
    linear_slope,
    load_experiments,
    net_flow_yield,
    predictions,
    printed_precision,
    reduced_flow,
    reduced_predictions,
    rig_response,
    series_outflow,
)
from fsi_knot.core.errors import InputError
from fsi_knot.core.knots import TABLE1
from fsi_knot.core.params import Device, Fluid, Membrane, Reduced
from fsi_knot.core.resources import experiments_text
from fsi_knot.core.scene import Scene
from fsi_knot.reduced.network import KnotNetwork

ML_MIN = 1e-6 / 60.0

# The paper's sections, numbered as typeset (written out from its table of contents).
PAPER_SECTIONS = {
    "1 Introduction",
    "2 Experiments",
    "2.1 Microfluidic device fabrication",
    "2.2 Experimental setup",
    "2.3 Basic junction notation",
    "2.4 Observations on elementary intertwined configurations",
    "3 Theoretical model",
    "3.1 Single junction",
    "3.1.1 General considerations and approximations",
    "3.1.2 The conforming junction",
    "3.1.3 The rectangular junction",
    "3.2 The simple overlap",
    "3.2.1 General conditions",
    "3.3 Multiple junctions",
    "3.4 Considerations on multiple junctions with non-identical geometries",
    "4 Comparison between experiments and theory",
    "5 Applications to rectification of fluid flow",
    "5.1 Smoothing the flow rate output from a peristaltic pump",
    "5.2 Valveless flow rectification in a direction-dependent resistor",
    "6 Discussion and conclusion",
}


@pytest.fixture(scope="module")
def ex():
    return load_experiments()


# ---------------------------------------------------------------------------------------- the file
def test_file_loads_and_every_entry_cites_a_place(ex):
    assert len(ex) >= 50
    assert len({e.id for e in ex}) == len(ex)
    for e in ex:
        assert e.section in PAPER_SECTIONS, (e.id, e.section)
        assert e.where.strip() and len(e.quote) > 20 and e.uncertainty.strip(), e.id
        assert e.place.startswith("§" + e.section)
        if e.kind == "qualitative":
            assert e.value is None and e.claim
        else:
            assert e.value is not None and e.unit and e.relation


def test_quoted_values_of_the_issue(ex):
    """The values issue 16 lists, as the file holds them (value as printed, SI conversion)."""
    q = ex["flow_12_at_40kpa"]
    assert (q.knots, q.kind, q.value, q.unit, q.at) == (("[12]",), "inferred", 2.0, "ml/min", 40e3)
    assert q.value_si == pytest.approx(2.0 * ML_MIN, rel=1e-12)
    assert ex["limit_ratio_1342_model"].value == 0.24 and ex["limit_ratio_1342_model"].source == "model"
    assert ex["limit_ratio_1342_measured"].kind == "qualitative"
    assert ex["actuation_factor_serial"].value == 2 and ex["actuation_factor_nested_mixed"].value == 4
    serial = {k for k, c in TABLE1.items() if c == "serial"}
    assert set(ex["actuation_factor_serial"].knots) == serial
    assert set(ex["actuation_factor_nested_mixed"].knots) == set(TABLE1) - serial
    assert ex["actuation_1234"].value_si == 20e3 and ex["actuation_12"].value_si == 10e3
    assert ex["rectifier_limit_plus"].value == 11.0 and ex["rectifier_limit_minus"].value == -6.8
    yields = {e.at: e.value for e in ex.select("yield", "[AB]")}
    assert yields == {5e3: 3, 10e3: 6, 20e3: 21, 40e3: 63}
    assert {e.id for e in ex.select("monotonicity", source="measured")} == {
        "non_monotonic_serial",
        "non_monotonic_some_mixed",
        "monotonic_nested",
    }


def test_device_entries_match_the_codes_paper_defaults(ex):
    """The parameters the code took from the paper (core.params) equal the file's quoted values."""
    conf, rect, m, f = Device.paper("conforming"), Device.paper("rectangular"), Membrane(), Fluid()
    assert ex["membrane_thickness"].value_si == pytest.approx(m.thickness, rel=1e-12)
    assert ex["membrane_youngs_modulus"].value_si == pytest.approx(m.E, rel=1e-12)
    assert ex["rounded_center_height"].value_si == pytest.approx(conf.upper.height, rel=1e-12)
    assert ex["rectangular_height"].value_si == pytest.approx(rect.upper.height, rel=1e-12)
    assert ex["channel_width"].value_si == pytest.approx(conf.upper.width, rel=1e-12)
    assert ex["channel_length"].value_si == pytest.approx(conf.upper.length, rel=1e-12)
    assert ex["viscosity"].value_si == pytest.approx(f.viscosity, rel=1e-12)
    assert ex["inflation_pressure"].value_si == pytest.approx(Reduced().dp_I, rel=1e-12)
    assert ex["effective_length"].value_si == pytest.approx(Reduced().L_eff, rel=1e-12)
    assert ex["tube_inner_diameter"].value_si == pytest.approx(2 * conf.tube.radius, rel=1e-12)
    assert ex["membrane_thickness"].plus_minus_si == pytest.approx(5e-6, rel=1e-12)


def test_quoted_rectifier_plateaus_give_the_quoted_yield(ex):
    """Y = (Q+ - |Q-|)/|Q-| of the quoted plateaus 11.0 / -6.8 ml/min is 62 %: the quoted 63 % at 40 kPa."""
    Y = net_flow_yield(ex["rectifier_limit_plus"].value, ex["rectifier_limit_minus"].value)
    assert Y == pytest.approx(ex["rectifier_yield_40kpa"].value / 100, abs=0.02)


def _with(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new, 1)


ENTRY = """schema = 1
[[entry]]
id = "a"
knots = ["[12]"]
device = "conforming"
quantity = "flow_rate"
source = "measured"
kind = "value"
relation = "≈"
value = 2.0
unit = "ml/min"
at = "40 kPa"
uncertainty = "approximate, read from text"
section = "4 Comparison between experiments and theory"
where = "first paragraph"
quote = "a sentence of the paper, long enough"
"""


def test_a_minimal_file_loads():
    e = load_experiments(ENTRY)["a"]
    assert e.value_si == pytest.approx(2.0 * ML_MIN) and e.at == 40e3


@pytest.mark.parametrize(
    "old,new,field",
    [
        ('quote = "a sentence of the paper, long enough"\n', "", "quote"),
        ('section = "4 Comparison between experiments and theory"\n', 'section = ""\n', "section"),
        ('kind = "value"', 'kind = "guess"', "kind"),
        ('source = "measured"', 'source = "folklore"', "source"),
        ("value = 2.0", 'value = "2.0"', "value"),
        ("value = 2.0", "value = nan", "value"),
        ('unit = "ml/min"', 'unit = "furlong/min"', "unit"),
        ('at = "40 kPa"', "at = 40", "at"),
        ('at = "40 kPa"', 'at = "40 mm"', "at"),
        ('knots = ["[12]"]', 'knots = ["[13]"]', "knots"),
        ('knots = ["[12]"]', 'knots = "[12]"', "knots"),
        ('relation = "≈"', 'relation = "~"', "relation"),
        ('relation = "≈"', 'relation = "±"', "plus_minus"),
        ('device = "conforming"', 'device = "teapot"', "device"),
        ('id = "a"', 'id = "A b"', "id"),
        ('unit = "ml/min"\n', 'unit = "ml/min"\ncolour = "blue"\n', "colour"),
        ('kind = "value"', 'kind = "qualitative"', "value"),
    ],
)
def test_malformed_entries_name_the_entry_and_field(old, new, field):
    with pytest.raises(InputError) as err:
        load_experiments(_with(ENTRY, old, new), name="bad.toml")
    msg = str(err.value)
    assert "bad.toml: entry 1" in msg and f"'{field}'" in msg and "\n" not in msg


def test_malformed_files():
    for text, words in [
        ("schema = 1\n[[entry]\n", "not valid TOML"),
        (ENTRY.replace("schema = 1", "schema = 2"), "schema"),
        ("schema = 1\n", "no [[entry]]"),
        (ENTRY + ENTRY.replace("schema = 1\n", ""), "duplicate id"),
        (ENTRY + "other = 3\n", "unknown"),
    ]:
        with pytest.raises(InputError, match=words.replace("[", r"\[")):
            load_experiments(text)
    second = ENTRY + ENTRY.replace("schema = 1\n", "").replace('id = "a"', 'id = "b"').replace("value = 2.0", "")
    with pytest.raises(InputError, match=r"entry 2 \(id 'b'\): field 'value'"):
        load_experiments(second)


def test_shipped_text_is_the_file(ex):
    assert load_experiments(experiments_text()) == ex


# ---------------------------------------------------------------------------------------- definitions
C, DP_A = 3.1e-11, 12.0e3  # m^3/(s Pa), Pa


def piecewise(dp):
    return C * np.minimum(dp, DP_A)


@pytest.mark.parametrize("fraction", [0.01, 0.05, 0.1, 0.25, 0.3])
def test_actuation_pressure_of_a_piecewise_linear_curve_is_exact(fraction):
    """Slope C up to DP_A, flat after: Δp_A = Q_max / C = DP_A for any fit range inside the linear part."""
    dp = np.linspace(0.0, 40e3, 401)
    assert actuation_pressure(dp, piecewise(dp), 40e3, linear_fraction=fraction) == pytest.approx(DP_A, rel=1e-12)
    # unsorted, non-uniform samples; dp_max between samples (on the flat part)
    rng = np.random.default_rng(1)
    dp2 = rng.permutation(np.concatenate([[0.0], rng.uniform(1.0, 45e3, 300)]))
    assert actuation_pressure(dp2, piecewise(dp2), 40e3, fraction) == pytest.approx(DP_A, rel=1e-12)
    assert linear_slope(dp2, piecewise(dp2), fraction * 40e3) == pytest.approx(C, rel=1e-12)


def test_actuation_pressure_arguments():
    dp = np.linspace(0.0, 40e3, 41)
    with pytest.raises(InputError, match="no sampled point"):
        actuation_pressure(dp, piecewise(dp), 40e3, linear_fraction=0.01)  # first sample at 1 kPa
    with pytest.raises(InputError, match="linear_fraction"):
        actuation_pressure(dp, piecewise(dp), 40e3, linear_fraction=0.0)
    with pytest.raises(InputError, match="initial slope"):  # neither the definition's slope nor a fit range
        actuation_pressure(dp, piecewise(dp), 40e3)
    with pytest.raises(InputError, match="outside the sampled range"):
        actuation_pressure(dp, piecewise(dp), 50e3, slope=C)
    with pytest.raises(InputError, match="same length"):
        actuation_pressure(dp, piecewise(dp)[:-1], slope=C)
    assert actuation_pressure(dp, piecewise(dp), slope=2 * C) == pytest.approx(DP_A / 2, rel=1e-12)


def test_actuation_pressure_of_the_reduced_12():
    """The reduced [12]: the definition's slope (the curve's at the origin, `initial_slope`) gives
    `KnotNetwork.actuation_pressure`; a fitted slope lowers C because the curve bends from the
    start (f - 1 ~ dp_m^(1/3)), so Δp_A grows with the fit range, towards the exact value as the
    range shrinks."""
    net = KnotNetwork("[12]", Device.paper(), Fluid(), Reduced())
    dp = np.linspace(0.0, 40e3, 4001)
    Q = net.Q(dp)
    flow = reduced_flow()
    exact = actuation_pressure(dp, Q, slope=flow.initial_slope("[12]"))
    assert flow.initial_slope("[12]") == pytest.approx(1.0 / net.R_linear(), rel=1e-12)
    assert exact == pytest.approx(net.actuation_pressure(40e3), rel=1e-12)
    fitted = [actuation_pressure(dp, Q, linear_fraction=f) for f in (0.0025, 0.025, 0.05, 0.1, 0.2)]
    assert exact < fitted[0] and np.all(np.diff(fitted) > 0)
    assert fitted[0] == pytest.approx(exact, rel=0.05)  # 0.1 kPa: the fit tends to the definition


def test_fit_range_rows_are_the_fits_of_each_range(ex):
    """`fit_range_rows`: per fraction, the actuation pressure of each knot equals
    `actuation_pressure` with that fit range, the factor is the quoted measured Δp_A over it, and
    ``fit`` names the range; the predictions themselves use the initial slope."""
    flow = reduced_flow()
    dp = np.linspace(0.0, 40e3, 401)
    rows = fit_range_rows(flow, ex, knots=["[12]", "[1234]"], fractions=(0.05, 0.2))
    for f in (0.05, 0.2):
        fit = f"fit 0 < Δp <= {f * 40:g} kPa"
        got = {r.knots: r for r in rows if r.fit == fit and r.quantity == "actuation_pressure"}
        for k in ("[12]", "[1234]"):
            want = actuation_pressure(dp, flow(k, dp), 40e3, linear_fraction=f)
            assert got[(k,)].predicted == pytest.approx(want / 1e3, rel=1e-12)
        fac = [r for r in rows if r.fit == fit and r.quantity == "actuation_factor" and r.knots == ("[12]",)][0]
        want = 10e3 / actuation_pressure(dp, flow("[12]", dp), 40e3, linear_fraction=f)
        assert fac.predicted == pytest.approx(want, rel=1e-12)
    main = [r for r in predictions(flow, ex, knots=["[12]"], rectifier=None) if r.quantity == "actuation_pressure"]
    net = KnotNetwork("[12]", Device.paper(), Fluid(), Reduced())
    assert main[0].fit == "initial slope"
    assert main[0].predicted == pytest.approx(net.actuation_pressure(40e3) / 1e3, rel=1e-9)


def test_inferred_value_is_labelled_and_never_a_calibration_target(ex):
    """The [12] flow at 40 kPa is inferred through the paper's reduced model, not printed: its entry
    says so, every row that shows it carries kind "inferred", and it is not a calibration target
    (the target list holds the printed measurements, e.g. the rectifier's Q-)."""
    e = ex["flow_12_at_40kpa"]
    assert e.kind == "inferred" and e.source == "measured" and "not printed" in e.uncertainty
    rows = [r for r in reduced_predictions(experiments=ex) if "flow_12_at_40kpa" in r.entries]
    assert len(rows) == 1 and rows[0].inferred and "inferred" in rows[0].note
    targets = {t.id for t in calibration_targets(ex)}
    assert "flow_12_at_40kpa" not in targets
    assert {"rectifier_limit_minus", "rectifier_limit_plus", "mean_flow_12", "efficacy_1342"} <= targets
    assert all(ex[t].kind != "inferred" for t in targets)


@pytest.mark.parametrize(
    "entry, precision",
    [
        ("rectifier_limit_minus", 0.05),
        ("rectifier_limit_plus", 0.05),
        ("rectifier_yield_40kpa", 0.5),
        ("mean_flow_1342", 0.005),
        ("efficacy_12", 0.005),
    ],
)
def test_printed_precision_is_half_the_last_printed_digit(ex, entry, precision):
    """-6.8 -> 0.05, 11.0 -> 0.05 (the trailing zero is printed), 63 -> 0.5, 1.17 -> 0.005, 0.60 -> 0.005."""
    assert printed_precision(ex[entry]) == pytest.approx(precision)


def test_rig_response_is_the_reduced_rigs_equations():
    """`rig_response` with the reduced knot's curve and R_D in series (`series_outflow`) gives the
    reduced model's `peristaltic_smoothing` (the same equations, a sampled outflow law): mean flow
    and efficacy within the sampling's error."""
    from fsi_knot.reduced.applications import PeristalticSetup, peristaltic_smoothing

    s = PeristalticSetup()
    ref = {r.configuration: r for r in peristaltic_smoothing(("[12]", "[1342]"))}
    grid = np.linspace(0.0, 100e3, 4001)
    flow = reduced_flow()
    for k in ("[12]", "[1342]"):
        law, cover = series_outflow(grid, flow(k, grid), s.R_D)
        res, p_top = rig_response(law, s, k)
        assert cover > p_top
        assert res.mean_flow == pytest.approx(ref[k].mean_flow, rel=2e-3)
        assert res.efficacy == pytest.approx(ref[k].efficacy, abs=2e-3)


def test_series_outflow_of_a_linear_knot():
    """A linear knot of resistance R with R_D in series: Q = p / (R + R_D); beyond the last sample
    the flow is held."""
    R, R_D = 1e12, 5.9e10
    dp = np.linspace(0.0, 40e3, 11)
    law, cover = series_outflow(dp, dp / R, R_D)
    assert cover == pytest.approx(40e3 * (1 + R_D / R))
    p = np.array([1e3, 2e4, 4e4])
    assert law(p) == pytest.approx(p / (R + R_D), rel=1e-12)
    assert law(1e6) == pytest.approx(40e3 / R)
    with pytest.raises(InputError, match="not monotone"):
        series_outflow(dp, -dp / (0.5 * R_D), R_D)


def test_flow_at_interpolates():
    dp = np.array([0.0, 10.0, 20.0])
    assert flow_at(dp, [0.0, 1.0, 3.0], 15.0) == pytest.approx(2.0)
    assert flow_at(dp[::-1], [3.0, 1.0, 0.0], 5.0) == pytest.approx(0.5)
    with pytest.raises(InputError, match="repeated"):
        flow_at([0.0, 1.0, 1.0], [0.0, 1.0, 2.0], 0.5)


def test_net_flow_yield():
    assert net_flow_yield(3.0, -2.0) == pytest.approx(0.5)
    assert net_flow_yield(2.0, -2.0) == 0.0
    with pytest.raises(InputError):
        net_flow_yield(1.0, 0.0)


def test_non_monotonic_detection_on_synthetic_curves():
    dp = np.linspace(0.0, 40e3, 201)
    rising = 2.0 * (1 - np.exp(-dp / 5e3))
    peak = dp * np.exp(-dp / 20e3)  # maximum at 20 kPa, falls by 26 % by 40 kPa
    assert not is_non_monotonic(dp, rising)
    assert is_non_monotonic(dp, peak)
    assert is_non_monotonic(dp[::-1], peak[::-1])  # order of the samples does not matter
    noise = 0.005 * np.sin(dp / 300.0)  # wiggles of 0.25 % of max|Q|
    assert not is_non_monotonic(dp, rising + noise, rtol=0.01)
    assert is_non_monotonic(dp, rising + noise, rtol=0.001)
    assert not is_non_monotonic(dp, peak, rtol=0.5)
    # a negative branch (an odd curve) keeps its character
    assert not is_non_monotonic(-dp, -rising) and is_non_monotonic(-dp, -peak)
    with pytest.raises(InputError):
        is_non_monotonic(dp, peak, rtol=-1)


def test_reduced_model_is_monotonic_for_every_knot(ex):
    """§4: "Our model predicts a monotonic flow-pressure relationship for all configurations"."""
    assert ex["model_monotonic"].claim == "monotonic"
    flow = reduced_flow()
    dp = np.linspace(0.0, 40e3, 401)
    for k in list(TABLE1) + ["[AB]"]:
        assert not is_non_monotonic(dp, flow(k, dp), rtol=0.0), k
        assert not is_non_monotonic(dp, -flow(k, -dp), rtol=0.0), k


# ---------------------------------------------------------------------------------------- predictions
def test_reduced_predictions_rows(ex):
    rows = reduced_predictions()
    assert all(isinstance(r, Row) for r in rows)
    by = {(r.quantity, r.knots, r.note): r for r in rows}
    flow = {r.knots[0]: r for r in rows if r.quantity == "flow_rate" and r.knots[0] in TABLE1}
    assert set(flow) == set(TABLE1)
    assert flow["[12]"].measured == 2.0 and flow["[12]"].predicted == pytest.approx(1.984, abs=1e-3)
    assert flow["[12]"].kind == "inferred" and not flow["[1234]"].inferred
    dpa = {r.knots[0]: r for r in rows if r.quantity == "actuation_pressure"}
    assert dpa["[12]"].measured == 10 and dpa["[1234]"].measured == 20
    fac = {r.knots: r for r in rows if r.quantity == "actuation_factor"}
    assert fac[("[12]",)].predicted == pytest.approx(10.0 / dpa["[12]"].predicted, rel=1e-12)
    assert fac[("[12]",)].measured == 2 and len([r for r in fac.values() if r.measured == 4]) == 1
    mono = {r.knots[0]: r for r in rows if r.quantity == "non_monotonic"}
    assert mono["[1234]"].measured is True and mono["[1342]"].measured is False
    assert not any(r.predicted for r in mono.values())
    rect = [r for r in rows if r.knots == ("[AB]",)]
    assert sorted(r.measured for r in rect if r.quantity == "yield") == [3, 6, 21, 63]
    net = KnotNetwork("[AB]", Device.paper_rectifier(), Fluid(), Reduced())
    plus = [r for r in rect if r.quantity == "flow_rate" and r.measured == 11.0][0]
    assert plus.predicted == pytest.approx(net.Q(40e3) / ML_MIN, rel=1e-12)
    limits = [r for r in rows if r.quantity == "limiting_flow_ratio" and "Q_limit" in r.note][0]
    assert limits.paper_model == 0.24 and limits.predicted == pytest.approx(0.3008, abs=5e-4)
    assert any(k[0] == "trend" for k in by)
    assert format_rows(rows).count("\n") == len(rows) - 1


def test_reduced_predictions_from_a_scene_equal_the_defaults():
    a = reduced_predictions(scene=Scene.paper())
    b = reduced_predictions(Device.paper(), Fluid(), Reduced())
    assert [r.as_dict() for r in a] == [r.as_dict() for r in b]


def test_predictions_take_any_flow_function(ex):
    """The hook for another model: flow(knot, dp) -> Q. A synthetic model with a known actuation
    pressure per knot (N kPa x 5, slope 1e-10 / N) comes back exactly."""

    def flow(knot, dp):
        n = (len(knot) - 2) // 2
        dp = np.asarray(dp, dtype=float)
        return np.sign(dp) * (1e-10 / n) * np.minimum(np.abs(dp), 5e3 * n)

    rows = predictions(flow, ex, linear_fraction=0.05)
    dpa = {r.knots[0]: r.predicted for r in rows if r.quantity == "actuation_pressure"}
    for k, v in dpa.items():
        assert v == pytest.approx(5.0 * ((len(k) - 2) // 2), rel=1e-12)
    ratio = [r for r in rows if r.quantity == "actuation_pressure_ratio"][0]
    assert ratio.predicted == pytest.approx(2.0, rel=1e-12)
    yields = [r.predicted for r in rows if r.quantity == "yield"]
    assert yields == pytest.approx([0.0] * 4, abs=1e-12)
    assert all(math.isfinite(r.predicted) for r in rows if isinstance(r.predicted, float))
    with pytest.raises(InputError, match="initial_slope"):  # the definition needs the model's slope at the origin
        predictions(flow, ex, rectifier=None)
    flow.initial_slope = lambda knot: 1e-10 / ((len(knot) - 2) // 2)
    rows = predictions(flow, ex, rectifier=None)
    assert not [r for r in rows if r.knots == ("[AB]",)]
    for r in rows:
        if r.quantity == "actuation_pressure":
            assert r.fit == "initial slope" and r.predicted == pytest.approx(5.0 * ((len(r.knots[0]) - 2) // 2))


def test_the_docs_reduced_model_numbers_are_the_codes():
    """docs/experiments.md quotes the reduced model with the paper's constants (the Δp_A table over
    the fit ranges, the measured-over-predicted factors, the limits' ratio, the rectifier's flows
    and yields) and the data file's size: each is what the code gives, to the printed digits (the
    page's numbers are typed: this keeps them the code's)."""
    from pathlib import Path

    from fsi_knot.analysis.experiments import actuation_pressure, load_experiments, reduced_flow, reduced_predictions

    text = " ".join((Path(__file__).resolve().parents[2] / "docs" / "experiments.md").read_text().split())
    g3 = lambda v: f"{v:#.3g}"  # noqa: E731
    assert f"{len(load_experiments().entries)} entries, in three groups" in text
    flow, dp = reduced_flow(), np.linspace(0.0, 40e3, 401)
    fractions = (0.025, 0.05, 0.1, 0.2)
    dpa = {}
    for knot in ("[12]", "[1234]", "[1342]", "[13578642]"):
        Q = flow(knot, dp)
        dpa[knot] = [actuation_pressure(dp, Q, slope=flow.initial_slope(knot)) / 1e3] + [
            actuation_pressure(dp, Q, linear_fraction=f) / 1e3 for f in fractions
        ]
        cells = " | ".join([f"**{g3(dpa[knot][0])}**", *(g3(v) for v in dpa[knot][1:])])
        assert f"| `{knot}` | {cells} |" in text, knot
    one, two = dpa["[12]"], dpa["[1234]"]
    f12, f1234, ratio = [10 / v for v in one], [20 / v for v in two], [b / a for a, b in zip(one, two)]
    assert f"the measured `[12]` ≈ 10 kPa {f12[3]:.3g}× the model's {g3(one[3])} kPa" in text
    assert (
        f"factors are {g3(f12[0])} (`[12]`) and {g3(f1234[0])} (`[1234]`), and the `[1234]`/`[12]` ratio {g3(ratio[0])}"
        in text
    )
    for name, v in (
        ("`[12]` factor (measured/predicted)", f12),
        ("`[1234]`", f1234),
        ("the `[1234]`/`[12]` ratio", ratio),
    ):
        assert f"{name} {g3(v[0])} → {' / '.join(g3(x) for x in v[2:])}" in text, name
    rows = reduced_predictions()
    limits = {
        r.note.split(":")[1].split("(")[0].strip()[:10]: r.predicted
        for r in rows
        if r.quantity == "limiting_flow_ratio"
    }
    assert (
        f"gives {g3(limits['the reduce'])} for the limits and {g3(limits['the flows '])} for the flows at 40 kPa"
        in text
    )
    rect = [r for r in rows if r.knots == ("[AB]",)]
    plus, minus = (
        next(r.predicted for r in rect if r.quantity == "flow_rate" and r.measured == m) for m in (11.0, -6.8)
    )
    yields = [r.predicted for r in sorted((r for r in rect if r.quantity == "yield"), key=lambda r: r.measured)]
    q12 = next(r.predicted for r in rows if r.quantity == "flow_rate" and r.knots == ("[12]",))
    assert f"`[12]` {q12:.4g} ml/min at 40 kPa" in text
    assert f"`Δp_A` {g3(one[0])} kPa for `[12]` (measured ≈ 10), {g3(two[0])} for `[1234]`" in text
    assert f"with the old 4 kPa fit: {g3(one[3])}, {g3(two[3])}, {g3(ratio[3])})" in text
    assert f"the rectifier {plus:.3g} / {minus:.3g} ml/min at ±40 kPa".replace("-", "−") in text
    assert f"yields of {', '.join(f'{y:.0f}' for y in yields)} %" in text
