"""The unsteady coupled point (fsi_knot/coupled/unsteady.py) and its hook in CoupledJunction.solve
(named apart from tests/fluid/test_unsteady.py: the test directories share one namespace).

* The statistics of Q(t) and the stopping rule on signals with known answers: a sine's time
  mean, rms and frequency; a stationary noisy oscillation stops as "stationary", a decaying
  transient as "settled", a drifting one not at all.
* The hook: a Navier-Stokes point whose steady solve fails goes to the unsteady rung with the
  failed attempt's result; other rungs and converged points do not.
* At low pressure the unsteady coupled point settles on the steady one (slow): from the
  converged 1.5 kPa point, the conforming junction at level 0 integrated at 2 kPa settles, and
  its Q is the steady 2 kPa point's to 1e-5 (measured 4.7e-10).
"""

import dataclasses
import math
import types

import numpy as np
import pytest
from conftest import paper_scene
from mpi4py import MPI

from fsi_knot.core.errors import InputError
from fsi_knot.coupled import unsteady as us
from fsi_knot.coupled.junction import CoupledJunction, PointResult
from fsi_knot.coupled.network import JunctionNetwork
from fsi_knot.fluid import forms


def test_time_mean_rms_and_frequency_of_a_sine():
    """Q = 1 + 0.1 sin(2π 200 t) sampled at 1e-4 s over 20 ms (4 periods): the step-weighted
    mean is 1 to 1e-12, the rms 0.1/√2 to 1e-3, the dominant frequency 200 Hz to the
    spectrum's resolution (50 Hz over 20 ms)."""
    t = np.arange(1, 401) * 1e-4
    Q = 1 + 0.1 * np.sin(2 * np.pi * 200 * t)
    m, rms = us.time_mean(t, Q, 0.0, 0.02)
    assert m == pytest.approx(1.0, abs=1e-12)
    assert rms == pytest.approx(0.1 / math.sqrt(2), rel=1e-3)
    assert us.dominant_frequency(t, Q, 0.0, 0.02) == pytest.approx(200.0, abs=25.0)
    assert us.dominant_frequency(t, np.ones_like(t), 0.0, 0.02) == 0.0


def run_of(t, Q) -> us.UnsteadyRun:
    return us.UnsteadyRun(t=list(t), Q=list(Q))


def stop_time(t, Q, opt) -> tuple[str, float]:
    """The first step after which `_stop` says stop, and what it says."""
    for k in range(1, len(t) + 1):
        s = us._stop(run_of(t[:k], Q[:k]), opt)
        if s:
            return s, t[k - 1]
    return "", math.nan


def test_stopping_rule_tells_stationary_settled_relaxed_and_drifting_signals_apart():
    """Windows of 8 and 15 ms, mean tolerance 2e-3, four batches: a 250 Hz oscillation of 1 % with
    0.3 % noise stops as stationary over the 15 ms window (its 2 ms batches of the 8 ms one are
    half periods, whose means differ by the amplitude) once the mean's 95 % interval has been
    within 2e-3 for a batch (3.75 ms), with Q within a third of mean_tol of 1; a constant as settled (its last 10 steps
    within 1e-8); an exponential approach 1 - 0.2 exp(-t/τ) as relaxed once the remaining change
    0.2 exp(-t/τ) is relax_tol (at τ ln(0.2/relax_tol), within a window), with Q extrapolated to its limit within
    a tenth of that (the geometric decay of window means is exact for an exponential, up to the
    window means' lag); a linear drift of 1 %/10 ms with the same oscillation never stops."""
    opt = us.UnsteadyOptions()
    t = np.arange(1, 601) * 1e-4
    rng = np.random.default_rng(3)
    osc = 0.01 * np.sin(2 * np.pi * 250 * t) + 0.003 * rng.standard_normal(t.size)
    status, when = stop_time(t, 1.0 + osc, opt)
    assert status == "stationary" and opt.ramp + opt.window + opt.window / 4 <= when + 1e-9 < 0.03
    k = int(round(when / 1e-4))
    assert us.stationary_window(t[:k], 1.0 + osc[:k], when - opt.ramp, opt) == opt.window
    assert us.time_mean(t[:k], 1.0 + osc[:k], when - opt.window, when)[0] == pytest.approx(1.0, abs=opt.mean_tol / 3)
    assert stop_time(t, np.full(t.size, 1.5), opt)[0] == "settled"
    for tau in (2e-3, 4e-3):
        relax = 1.0 - 0.2 * np.exp(-t / tau)
        status, when = stop_time(t, relax, opt)
        expected = tau * math.log(0.2 / opt.relax_tol)
        assert status == "relaxed" and expected - 0.2e-3 <= when <= expected + 1.2e-3
        k = int(round(when / 1e-4))
        assert us.relaxed_limit(t[:k], relax[:k], opt) == pytest.approx(1.0, abs=2e-5)
    status, _ = stop_time(t, 1.0 + t + osc, opt)
    assert status == ""
    # with the relaxation tests off, a relaxation is not "stationary" either, though its window
    # means agree to mean_tol long before it settles (the slow settle test below stopped so),
    # nor one that overshoots once (its batch means then drift in one sense)
    off = us.UnsteadyOptions(relax_tol=1e-15, probe_tol=1e-15)
    for relax in (1.0 - 0.2 * np.exp(-t / 4e-3), 1.0 - 0.2 * np.exp(-t / 4e-3) * np.cos(2 * np.pi * t / 40e-3)):
        assert stop_time(t, relax, off)[0] in ("", "settled")


def test_a_flow_that_stays_inside_a_band_of_mean_tol_stops_as_quiet_with_its_window_mean():
    """quiet_window 8 ms, ramp 2 ms, mean tolerance 2e-3: a 300 Hz wobble of ±0.6e-3 with noise
    of 1e-4 (band about 1.6e-3) stops as quiet as soon as 8 ms after the ramp lie in the band
    (at 10 ms), with Q its window mean (1 to 1e-4); the same wobble at ±1.5e-3 (band 3e-3) is
    not quiet, and stops as stationary later; a drift of 0.6e-3 per 4 ms inside the band
    (halves' means 0.6e-3 apart, above mean_tol/4) never stops as quiet, nor does a slow
    monotone relaxation inside it, nor a wobble below quiet_floor (the coupling's noise: the 2 kPa
    point of the slow test below stopped as quiet without these, instead of settling)."""
    opt = us.UnsteadyOptions()
    t = np.arange(1, 601) * 1e-4
    rng = np.random.default_rng(5)
    noise = 1e-4 * rng.standard_normal(t.size)
    wobble = np.sin(2 * np.pi * 300 * t)
    Q = 1.0 + 0.6e-3 * wobble + noise
    status, when = stop_time(t, Q, opt)
    assert status == "quiet" and when == pytest.approx(opt.ramp + opt.quiet_window, abs=2e-4)
    k = int(round(when / 1e-4))
    band = us.quiet_band(t[:k], Q[:k], when - opt.ramp, opt)
    assert band is not None and 1.2e-3 < band <= opt.mean_tol
    assert us.time_mean(t[:k], Q[:k], when - opt.quiet_window, when)[0] == pytest.approx(1.0, abs=1e-4)
    status, when = stop_time(t, 1.0 + 1.5e-3 * wobble + noise, opt)
    assert status == "stationary" and when > opt.ramp + opt.quiet_window
    Qd = 1.0 + 0.15 * t + 0.2e-3 * wobble  # 0.6e-3 per 4 ms: band 1.6e-3 over 8 ms
    assert all(us._stop(run_of(t[:k], Qd[:k]), opt) != "quiet" for k in range(1, t.size + 1))
    slow = 1.0 + 0.025 * t  # a slow monotone approach, 1e-4 per 4 ms, inside the band: no fluctuation
    assert all(us._stop(run_of(t[:k], slow[:k]), opt) != "quiet" for k in range(1, t.size + 1))
    faint = 1.0 + 2e-5 * wobble  # a flow steady to the coupling's noise (band 4e-5 < quiet_floor)
    assert all(us._stop(run_of(t[:k], faint[:k]), opt) != "quiet" for k in range(1, t.size + 1))


def test_an_irregular_flow_stops_once_its_mean_is_known_to_mean_tol_and_not_before():
    """Q = 1 + 1e-3 (sin(2πt/4.1 ms) + 0.7 sin(2πt/6.7 ms + 1) + 0.5 sin(2πt/3.1 ms + 2)): an
    irregular flow of the periods the conforming junction shows, its band 4e-3 (twice mean_tol,
    never quiet) and rms 9e-4. Its 8 ms means are not known to half of mean_tol (the shorter
    window's test); over 15 ms it is known to mean_tol: it stops as stationary 15 ms after the
    ramp plus a batch (3.75 ms), with Q within mean_tol/4 of 1 (the rule this replaced, two 15 ms
    windows whose means agree, waited 30 ms). Red noise of 3 ms correlation and an rms of 2e-3
    is the rule's known weakness: its 8 ms mean is uncertain by about mean_tol and batches shorter
    than its correlation make their interval too narrow; at most one in five of its stopped means
    is off by more than mean_tol, by at most 2.5 mean_tol (measured: 3 in 30, 1.3). Over random oscillations
    (100-400 Hz, 0.1-2 %, a second tone, noise up to half the amplitude, the flow's 3-7 ms periods
    inside) every stopped mean is within mean_tol/2 of the true one; the same signals at ten times
    their amplitude (a band of 2-40 %) are known to mean_tol only later, or never by 80 ms, and
    never stop wrong by more than mean_tol."""
    opt = us.UnsteadyOptions()
    t = np.arange(1, 801) * 1e-4
    Q = 1 + 1e-3 * (
        np.sin(2 * np.pi * t / 4.1e-3)
        + 0.7 * np.sin(2 * np.pi * t / 6.7e-3 + 1)
        + 0.5 * np.sin(2 * np.pi * t / 3.1e-3 + 2)
    )
    assert 3.5e-3 < Q.max() - Q.min() < 4.5e-3
    status, when = stop_time(t, Q, opt)
    assert status == "stationary"
    assert when == pytest.approx(opt.ramp + opt.window + opt.window / opt.batches, abs=2e-4)
    k = int(round(when / 1e-4))
    assert us.stationary_window(t[:k], Q[:k], when - opt.ramp, opt) == opt.window
    assert us.time_mean(t[:k], Q[:k], when - opt.window, when)[0] == pytest.approx(1.0, abs=opt.mean_tol / 4)
    rng = np.random.default_rng(4)
    a = math.exp(-1e-4 / 3e-3)
    errors = []
    for _ in range(20):
        x = np.zeros(t.size)
        x[0] = 2e-3 * rng.standard_normal()
        for i in range(1, t.size):
            x[i] = a * x[i - 1] + 2e-3 * math.sqrt(1 - a * a) * rng.standard_normal()
        for k in range(1, t.size + 1):
            w = us.stationary_window(t[:k], 1 + x[:k], t[k - 1] - opt.ramp, opt)
            if w is not None:
                errors.append(abs(us.time_mean(t[:k], 1 + x[:k], t[k - 1] - w, t[k - 1])[0] - 1))
                break
    errors = np.array(errors)
    assert len(errors) >= 15 and np.mean(errors > opt.mean_tol) <= 0.2 and errors.max() <= 2.5 * opt.mean_tol
    rng = np.random.default_rng(1)
    worst, stopped = {1.0: 0.0, 10.0: 0.0}, {1.0: 0, 10.0: 0}
    for _ in range(20):
        A, f, ph = 10 ** rng.uniform(-3, -1.7), rng.uniform(100, 400), rng.uniform(0, 2 * np.pi)
        shape = np.sin(2 * np.pi * f * t + ph) + 0.3 * np.sin(2 * np.pi * 1.37 * f * t)
        noise = rng.uniform(0, 0.5) * rng.standard_normal(t.size)
        for scale in (1.0, 10.0):
            Qs = 1 + scale * A * (shape + noise)
            for k in range(1, t.size + 1):
                w = us.stationary_window(t[:k], Qs[:k], t[k - 1] - opt.ramp, opt)
                if w is not None:
                    err = abs(us.time_mean(t[:k], Qs[:k], t[k - 1] - w, t[k - 1])[0] - 1)
                    worst[scale], stopped[scale] = max(worst[scale], err), stopped[scale] + 1
                    break
    assert stopped[1.0] >= 12 and worst[1.0] <= opt.mean_tol / 2
    assert stopped[10.0] < stopped[1.0] and worst[10.0] <= opt.mean_tol


def first_probe(t, Q, opt, t_since0=0.0) -> float:
    """The first step's time at which `approaching` says the steady rung may be tried (nan: never)."""
    for k in range(1, len(t) + 1):
        if us.approaching(t[:k], Q[:k], t[k - 1] - t_since0, opt):
            return t[k - 1]
    return math.nan


def test_the_steady_probe_fires_on_a_relaxation_and_never_on_an_oscillation_or_a_drift():
    """Four means over 1 ms windows, probe tolerance 5e-3. Q = 1 - 0.2 exp(-t/4 ms) (what the conforming
    30 kPa point's transient looks like): the remaining change 0.2 exp(-t/τ) reaches 5e-3 of Q at
    τ ln(40) = 14.8 ms, and the geometric-decay estimate of it is exact for an exponential, so the
    probe fires within a window of that time and not before. Oscillations of 1 % at 250 and 143 Hz
    (the 4 and 7 ms periods the flow shows), the same oscillation on a slow relaxation, a linear
    drift (no decay), a relaxation that has not reached the tolerance: never."""
    opt = us.UnsteadyOptions()
    t = np.arange(1, 601) * 1e-4
    tau = 4e-3
    relax = 1 - 0.2 * np.exp(-t / tau)
    when = first_probe(t, relax, opt)
    assert tau * math.log(40) - 0.2e-3 <= when <= tau * math.log(40) + 1.2e-3
    for f in (250.0, 143.0):
        assert math.isnan(first_probe(t, 1 + 0.01 * np.sin(2 * np.pi * f * t), opt))
    assert math.isnan(first_probe(t, 1 - 0.1 * np.exp(-t / 0.2) + 0.01 * np.sin(2 * np.pi * 250 * t), opt))
    assert math.isnan(first_probe(t, 1 + 0.1 * t / 1e-2, opt))
    assert math.isnan(first_probe(t[:100], relax[:100], opt))
    # the windows must lie after the pressure stopped changing (t_since >= 3 windows)
    assert math.isnan(first_probe(t[:160], relax[:160], opt, t_since0=t[158] - 3e-3))


def test_step_error_is_bdf2s_local_error_on_a_cubic():
    """Q = 1 + c t^3 on equal steps: the quadratic predictor misses by exactly 6 c h^3 (the
    third derivative times h^3), so the estimate is (2/11) 6 c h^3 / Q."""
    c, h = 50.0, 1e-3
    t = np.arange(1, 6) * h
    Q = 1 + c * t**3
    assert us.step_error(t, Q) == pytest.approx(2 / 11 * 6 * c * h**3 / Q[-1], rel=1e-9)
    assert math.isnan(us.step_error(t[:3], Q[:3]))


def steps_on(signal, opt, t_end=0.06, t_steady=0.0, h_max=None):
    """The step sizes `next_step` picks along ``signal(t)`` (sampled at its own steps)."""
    t, Q, h, since, sizes = [], [], opt.dt, 0, []
    while not t or t[-1] < t_end:
        t.append((t[-1] if t else 0.0) + h)
        Q.append(signal(t[-1]))
        sizes.append(h)
        h, since = us.next_step(t, Q, h, since, t_steady, opt, h_max)
    return np.array(t), np.array(sizes)


def relaxation(t):
    return 1 - 0.08 * math.exp(-t / 5e-3)  # the conforming 30 kPa point's shape


def test_the_step_grows_on_a_relaxation_and_stays_on_an_oscillation():
    """Defaults (1e-4 s doubling to 4e-4 s, local error 2e-5, hold 10 steps): on a relaxation
    1 - 0.08 exp(-t/5 ms) the step doubles up to dt_max, the first time after `hold` steps; a
    1 % oscillation at 250 Hz (a 4 ms period: local error about 3e-6 at 1e-4 s, 2e-5 at 2e-4 s)
    keeps 1e-4 s; one that starts at 30 ms on the relaxed flow shrinks the grown step back to
    1e-4 s within a period; before the ramp's end (``t_steady``) and with dt_max = dt the step
    stays."""
    opt = us.UnsteadyOptions()
    t, sizes = steps_on(relaxation, opt)
    assert sizes.max() == pytest.approx(opt.dt_max) and sizes[: opt.hold].max() == opt.dt
    assert len(t) < 0.06 / opt.dt / 2.5
    _, sizes = steps_on(lambda t: 1 + 0.01 * math.sin(2 * math.pi * 250 * t), opt)
    assert np.all(sizes == opt.dt)

    def late(t):
        return relaxation(t) + (0.01 * math.sin(2 * math.pi * 250 * (t - 0.03)) if t > 0.03 else 0.0)

    t, sizes = steps_on(late, opt, t_end=0.05)
    assert sizes[t < 0.03].max() == pytest.approx(opt.dt_max)
    assert np.all(sizes[t > 0.034] == opt.dt)
    assert np.all(steps_on(relaxation, opt, t_steady=0.07)[1] == opt.dt)
    assert np.all(steps_on(relaxation, us.UnsteadyOptions(dt_max=1e-4))[1] == 1e-4)
    assert steps_on(relaxation, opt, h_max=2e-4)[1].max() == pytest.approx(2e-4)  # a failed step's cap


def test_inertial_network_is_the_rl_circuit_of_the_lumped_path():
    """The paper's rigid network with two constant meshed resistances: from rest, a pressure step
    drives ``Q(t) = (Δp/R)(1 - exp(-t R/I))`` (R, I the path's resistance and inertance); BDF2
    steps of the network (`InertialNetwork.set_rate`) reach it at t = I/R with second order
    (measured errors 4.2e-3, 9.9e-4, 2.4e-4 of Q for 8, 16, 32 steps; I/R = 9.1 ms on this path),
    and the port pressures close the
    path: the lower outlet port carries the last straight length's and tube's R Q + I dQ/dt.
    Without a rate it is the quasi-static `JunctionNetwork.solve`."""
    sc = paper_scene("conforming")
    m = sc.device.lower.width
    net = JunctionNetwork.build(sc.device, sc.fluid, m, m)
    inet = us.InertialNetwork.build(net, sc.device, sc.fluid, m, m)
    Ru, Rl, dp = 2e10, 3e10, 1e4
    R, I = net.R_lumped + Ru + Rl, inet.inertance
    assert inet.solve(dp, Ru, Rl) == net.solve(dp, Ru, Rl)
    T = I / R
    errors = []
    for n in (8, 16, 32):
        Q, prev = [0.0, 0.0], None
        for _ in range(n):
            a0, a1, a2 = forms.bdf_coefficients(T / n, prev)
            inet.set_rate(a0, a1 * Q[0] + a2 * Q[1])
            p = inet.solve(dp, Ru, Rl)
            rate = a0 * p.Q + a1 * Q[0] + a2 * Q[1]
            assert p.lower_out == pytest.approx(
                p.Q * (net.R_straight_lower + net.R_tube) + (inet.I_lower + inet.I_tube) * rate
            )
            assert p.dp_upper == pytest.approx(Ru * p.Q) and p.dp_lower == pytest.approx(Rl * p.Q)
            Q, prev = [p.Q, Q[0]], T / n
        errors.append(abs(Q[0] / (dp / R * (1 - math.exp(-1))) - 1))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - 2) < 0.2), (errors, orders)


def test_unsteady_options_are_checked():
    with pytest.raises(Exception, match="dt"):
        us.UnsteadyOptions(dt=0.0)
    with pytest.raises(Exception, match="dt_max"):
        us.UnsteadyOptions(dt=1e-4, dt_max=5e-5)
    with pytest.raises(Exception, match="hold"):
        us.UnsteadyOptions(hold=1)
    with pytest.raises(Exception, match="t_max"):
        us.UnsteadyOptions(t_max=1e-5, dt=1e-4)
    with pytest.raises(Exception, match="filter_eps"):
        us.UnsteadyOptions(filter_eps=1.0)
    with pytest.raises(Exception, match="quiet_window"):
        us.UnsteadyOptions(quiet_window=0.0)
    with pytest.raises(Exception, match="quiet_floor"):
        us.UnsteadyOptions(quiet_floor=0.0)
    with pytest.raises(Exception, match="wall_budget"):
        us.UnsteadyOptions(wall_budget=-1.0)
    with pytest.raises(InputError, match=r"numerics.unsteady_budget = -1 s: must be in \[0, 1e\+06\] s"):
        paper_scene("conforming", unsteady_budget=-1.0)


def test_the_unsteady_point_takes_its_wall_time_budget_from_the_scene(monkeypatch):
    """`solve_unsteady` without options integrates with the scene's ``numerics.unsteady_budget``
    (what a study file or a scene sets); given options are used as they are."""
    seen = []
    monkeypatch.setattr(us, "integrate_unsteady", lambda j, dp, steady, opt, *a, **k: (seen.append(opt), None))
    j = types.SimpleNamespace(scene=paper_scene("conforming", fidelity="navier-stokes", unsteady_budget=1200.0))
    us.solve_unsteady(j, 3e4)
    us.solve_unsteady(j, 3e4, options=us.UnsteadyOptions(wall_budget=5.0))
    assert [o.wall_budget for o in seen] == [1200.0, 5.0]
    assert us.UnsteadyOptions().wall_budget == 0.0  # no limit unless asked


def fake_junction(fluid: str, converged: bool):
    calls = []

    def solve_steady(dp, callback=None, checkpoint=None, first_failed=False, sequence=(), then_unsteady=False):
        calls.append(("steady", dp, then_unsteady))
        return PointResult(dp=dp, converged=converged, message="steady attempt", wall_time=100.0)

    scene = types.SimpleNamespace(numerics=types.SimpleNamespace(ns_retry="unsteady"))
    return types.SimpleNamespace(fluid=types.SimpleNamespace(name=fluid), solve_steady=solve_steady, scene=scene), calls


@pytest.mark.parametrize(
    "fluid, converged, unsteady",
    [("navier-stokes", False, True), ("navier-stokes", True, False), ("stokes", False, False)],
)
def test_a_failed_navier_stokes_point_goes_to_the_unsteady_rung(monkeypatch, fluid, converged, unsteady):
    """`CoupledJunction.solve`: the steady solve first; only a Navier-Stokes point that failed
    is handed to `solve_unsteady`, with the failed result (its message goes into the point's),
    and the point's wall time counts both (the conforming 32 kPa point at level 1 stored its
    882 s of integration, not the 19 min of the steady attempt before it); the caller's
    checkpoints of the integration (``transient``: its save and the state to resume) are passed on."""
    seen = []

    def spy(junction, dp, steady=None, options=None, progress=None, save=None, resume=None):
        seen.append((dp, steady.message, save, resume))
        return PointResult(dp=dp, converged=True, unsteady=True, message="unsteady", wall_time=20.0)

    monkeypatch.setattr(us, "solve_unsteady", spy)
    fake, calls = fake_junction(fluid, converged)
    save, state = print, {"dp": 3000.0}
    r = CoupledJunction.solve(fake, 3000.0, transient=(save, state))
    # a Navier-Stokes point continues in time (no pressure sub-steps), other rungs sub-step
    assert calls == [("steady", 3000.0, fluid == "navier-stokes")]
    assert (seen == [(3000.0, "steady attempt", save, state)]) == unsteady
    assert r.unsteady == unsteady
    assert r.wall_time == (120.0 if unsteady else 100.0)


@pytest.mark.slow
@pytest.mark.fem
def test_unsteady_point_settles_on_the_steady_point_at_low_pressure():
    """The conforming junction, Navier-Stokes at level 0: from the converged 1.5 kPa point the
    coupled BDF2 integration at 2 kPa (steps of 0.5 ms: L-stable, the end state does not depend
    on them) settles (Q of 10 steps within 1e-8) after 26.5 ms; its Q is that of the steady 2 kPa
    point to 1e-5 (measured 4.7e-10), flagged steady (``unsteady`` False, no fluctuation).
    Measured 213 s for the unsteady point (53 steps, 1-6 coupling iterations each), with the
    quasi-static network (the inertial one rings, and the flow then needs about twice as long).
    The probe and the relaxation test are off here: the integrator itself must get there."""
    j = CoupledJunction(paper_scene("conforming", fidelity="navier-stokes", level=0))
    try:
        assert j.solve_steady(1500.0).converged
        opt = us.UnsteadyOptions(
            dt=5e-4, dt_max=5e-4, t_max=60e-3, probe_tol=1e-15, relax_tol=1e-15, network_inertia=False
        )
        r, run = us.integrate_unsteady(j, 2000.0, options=opt)
        assert r.converged and not r.unsteady and run.status == "settled", r.message
        assert r.Q_rms == 0.0 and r.frequency == 0.0 and 0 < r.time_integrated < opt.t_max
        assert r.coupling_iterations == sum(run.coupling_iterations)
        ref = j.solve_steady(2000.0)
        assert ref.converged
        assert r.Q == pytest.approx(ref.Q, rel=1e-5)
        assert r.zeta_max == pytest.approx(ref.zeta_max, rel=1e-4)
    finally:
        j.close()


@pytest.mark.slow
@pytest.mark.fem
def test_the_probe_hands_a_relaxation_to_the_steady_rung():
    """The same start (the converged 1.5 kPa point, 2 kPa applied) with the default options: Q
    relaxes (the inertial network rings first), the probe tries the steady rung from the
    transient's state, it converges, and the point is that steady point (Q to 1e-6 of a steady
    solve by continuation; measured: the probe at 52 ms)."""
    j = CoupledJunction(paper_scene("conforming", fidelity="navier-stokes", level=0))
    try:
        assert j.solve_steady(1500.0).converged
        r, run = us.integrate_unsteady(j, 2000.0, options=us.UnsteadyOptions(dt=5e-4, dt_max=5e-4, t_max=60e-3))
        assert run.status == "steady" and r.converged and not r.unsteady, r.message
        assert 0 < r.time_integrated < 60e-3
    finally:
        j.close()
    j = CoupledJunction(paper_scene("conforming", fidelity="navier-stokes", level=0))
    try:
        assert j.solve_steady(1500.0).converged
        ref = j.solve_steady(2000.0)
        assert ref.converged and r.Q == pytest.approx(ref.Q, rel=1e-6)
    finally:
        j.close()


@pytest.mark.fem
def test_the_unsteady_fluid_is_built_on_channels_the_walls_have_moved():
    """The walls round the window move the channels' nodes in the plane too (up to 32 µm on the
    rectangular junction at 40 kPa). The time integrators take the steady rung's map from the
    window's pressure dofs to the load space, made on the reference mesh: built after an in-plane
    shift of every node (1 µm), the unsteady fluid reads the window load at the same dofs
    (matching by the moved coordinates raised here, and crashed the rectangular 40 kPa point)."""
    from fsi_knot.core.params import SIDES

    j = CoupledJunction(paper_scene("conforming", fidelity="navier-stokes", level=0))
    uf, saved = None, {}
    try:
        for side in SIDES:
            x = j.fluid.jm.channel(side).mesh.geometry.x
            saved[side] = x.copy()
            x[:, 0] += 1e-6
            x[:, 2] -= 1e-6
        uf = us.UnsteadyFluid(j.fluid)
        for side in SIDES:
            wdofs, idx = uf._p_idx[side]
            ref_dofs, ref_idx = j.fluid._p_idx[side]
            assert len(wdofs) > 0 and np.array_equal(wdofs, ref_dofs) and np.array_equal(idx, ref_idx)
    finally:
        for side, x in saved.items():
            j.fluid.jm.channel(side).mesh.geometry.x[:] = x
        if uf is not None:
            uf.close()
        j.close()


@pytest.mark.fem
def test_the_compliant_walls_take_the_time_integrators_pressure():
    """In the unsteady rung the block round the window is loaded by the step's pressure, that of
    the time integrators, not by the steady rung's fields (which stay at the start point's flow:
    the walls then lagged the pressure by the whole ramp). A uniform 1 kPa in both integrators
    and none in the steady channels: the walls' part of the coupled state is the block's scale
    times 1 kPa on every profile bin (it was 0)."""
    from fsi_knot.core.params import SIDES
    from fsi_knot.coupled.network import PortPressures

    sc = paper_scene("conforming", fidelity="navier-stokes", level=0)
    sc = sc.replace(
        device=dataclasses.replace(sc.device, walls=dataclasses.replace(sc.device.walls, model="compliant"))
    )
    j = CoupledJunction(sc)
    uf = us.UnsteadyFluid(j.fluid)
    steady = j.fluid
    try:
        for side in SIDES:
            steady.solvers[side].w.x.array[:] = 0.0
            uc = uf.channels[side]
            _, pdofs = uc.W.sub(1).collapse()
            uc.w.x.array[:] = 0.0
            uc.w.x.array[pdofs] = 1e3
        net = PortPressures(0.0, 0.0, 0.0, 0.0, 0.0)
        j.fluid = uf
        walls = j._walls_state(net, 1.0)
        assert walls.size > 0 and np.allclose(walls, j.walls.scale * 1e3, rtol=1e-12), walls
        j.fluid = steady
        assert np.allclose(j._walls_state(net, 1.0), 0.0)
    finally:
        j.fluid = steady
        uf.close()
        j.close()


class _StubChannel:
    """A channel whose staged laws are given in turn: (Q0, S) per stage_step call."""

    def __init__(self, *laws):
        self.laws, self.calls = list(laws), []

    def stage_step(self, drop0):
        self.calls.append(("stage", drop0))
        return self.laws.pop(0)

    def restore(self, saved):
        self.calls.append(("restore", saved))

    def renew_jacobian(self):
        self.calls.append(("renew",))


@pytest.mark.parametrize("second", [(2.0, 3e-12), (2.0, -1e-12)])
def test_a_staged_law_whose_flow_falls_with_the_drop_is_staged_again_with_a_fresh_jacobian(second):
    """S = dQ/d(drop) <= 0 (no time step of a viscous channel has it; a chord Jacobian of another
    geometry can give it, and the network then picked drops of megapascals): the channel is put
    back and staged again with a fresh Jacobian; a second non-positive S fails the evaluation.
    A positive S is taken as it is. (The open channel's conductance here is 1e-11: these |S| are
    not a closed channel's, next test.)"""
    from fsi_knot.core.errors import FluidSolverError

    ok = _StubChannel((1.0, 2e-12))
    fake = types.SimpleNamespace(channels={"lower": ok}, steady=types.SimpleNamespace(_R0={"lower": 1e11}), CLOSED=1e-3)
    assert us.UnsteadyFluid._stage(fake, "lower", 5e3, "saved") == (1.0, 2e-12)
    assert ok.calls == [("stage", 5e3)]
    ch = _StubChannel((1.0, -4e-12), second)
    fake = types.SimpleNamespace(channels={"lower": ch}, steady=types.SimpleNamespace(_R0={"lower": 1e11}), CLOSED=1e-3)
    if second[1] > 0:
        assert us.UnsteadyFluid._stage(fake, "lower", 5e3, "saved") == second
    else:
        with pytest.raises(FluidSolverError, match="does not grow"):
            us.UnsteadyFluid._stage(fake, "lower", 5e3, "saved")
    assert ch.calls == [("stage", 5e3), ("restore", "saved"), ("renew",), ("stage", 5e3)]


@pytest.mark.parametrize("S", [-5e-16, 0.0, 3e-16])
def test_a_closed_channel_is_staged_with_the_size_of_its_response(S):
    """A channel whose flux does not respond to its drop even with a fresh Jacobian, by at most
    `CLOSED` of its open conductance (the membrane at the contact gap across the window: measured
    |S| ~ 5e-16 of either sign against an open 1e-11 on the conforming 36 kPa point), is closed:
    it is staged with |S| (a positive floor for 0), not failed. A response of that sign but the
    size of an open channel's still fails (the test above)."""
    ch = _StubChannel((1.0, -1e-15), (2.0, S))
    fake = types.SimpleNamespace(channels={"lower": ch}, steady=types.SimpleNamespace(_R0={"lower": 1e11}), CLOSED=1e-3)
    Q0, S_used = us.UnsteadyFluid._stage(fake, "lower", 5e3, "saved")
    assert Q0 == 2.0 and S_used > 0
    assert S_used == (abs(S) if S else pytest.approx(1e-23))
    ch = _StubChannel((1.0, -1e-15), (2.0, -1e-13))
    fake.channels = {"lower": ch}
    with pytest.raises(us.FluidSolverError, match="does not grow"):
        us.UnsteadyFluid._stage(fake, "lower", 5e3, "saved")


def test_the_step_after_a_retry():
    """`after_retry`: a grown step (4e-4 s) that converged only at 1e-4 s goes back to that size
    and caps growth below the failed size; one of dt that converged only at dt/4 goes back to dt
    by default and keeps dt/4 with `keep_short`, from which `next_step` grows it again on a
    relaxation (doubling after `hold` steps, up to dt_max). Without it the count of steps at dt
    goes on, as before the retry."""
    opt = us.UnsteadyOptions()
    assert us.after_retry(4e-4, 1e-4, 4e-4, 3, opt.dt_max, opt) == (pytest.approx(1e-4), 0, pytest.approx(2e-4))
    assert us.after_retry(4e-4, 2.5e-5, 4e-4, 3, opt.dt_max, opt)[0] == opt.dt  # not below dt
    assert us.after_retry(opt.dt, opt.dt / 4, opt.dt, 5, opt.dt_max, opt) == (opt.dt, 5, opt.dt_max)
    keep = us.UnsteadyOptions(keep_short=True)
    h, since, cap = us.after_retry(keep.dt, keep.dt / 4, keep.dt, 5, keep.dt_max, keep)
    assert (h, since, cap) == (keep.dt / 4, 0, keep.dt_max)
    t, Q, sizes = [], [], []
    for _ in range(80):
        t.append((t[-1] if t else 0.0) + h)
        Q.append(relaxation(t[-1]))
        sizes.append(h)
        h, since = us.next_step(t, Q, h, since, 0.0, keep, cap)
    sizes = np.array(sizes)
    assert sizes[: keep.hold].max() == keep.dt / 4 and sizes.max() == pytest.approx(keep.dt_max)


def test_an_iterate_whose_load_exceeds_the_limit_fails_before_the_membrane():
    """`CoupledJunction.max_load` (the unsteady rung's `UnsteadyOptions.load_limit` times |dp|):
    an evaluation whose window load exceeds it raises `MembraneSolverError` naming the load and
    the limit, and the membrane is not asked (whose continuation took 19-46 s to fail at such
    loads on the rectifier's -40 kPa point); at or below it, and with no limit, the membrane
    solves as before."""
    from fsi_knot.core.errors import MembraneSolverError

    asked = []
    q = types.SimpleNamespace(x=types.SimpleNamespace(array=np.array([3e4, -2.5e5, 1e3])))
    fluid = types.SimpleNamespace(
        set_deflection=lambda z, m: None, respond=lambda net, dp: ("net", {}), load=lambda net: q
    )
    membrane = types.SimpleNamespace(
        solve=lambda load: (
            asked.append(load),
            types.SimpleNamespace(converged=False, start_residual=math.nan, load_fraction=0.5),
        )[1],
        law=types.SimpleNamespace(finite_kinematics=False),
    )
    j = types.SimpleNamespace(
        walls=None,
        zeta=types.SimpleNamespace(x=types.SimpleNamespace(array=np.zeros(3))),
        fluid=fluid,
        network=None,
        fluid_solves=0,
        membrane=membrane,
        comm=MPI.COMM_WORLD,
        _nz=3,
        _material_load=lambda q: q,
    )
    for limit, reaches in ((2e5, False), (2.5e5, True), (None, True)):
        asked.clear()
        j.max_load = limit
        with pytest.raises(MembraneSolverError) as exc:
            CoupledJunction._evaluate(j, 4e4, np.zeros(3))
        assert (asked == [q]) == reaches
        if not reaches:
            assert "reaches 2.5e+05 Pa, beyond the 2e+05 Pa allowed" in str(exc.value)
        else:
            assert "membrane Newton did not converge" in str(exc.value)
    with pytest.raises(InputError, match="load_limit"):
        us.UnsteadyOptions(load_limit=-1.0)


@pytest.mark.fem
def test_an_unsteady_point_keeps_one_contact_penalty_for_all_its_iterations():
    """The unsteady rung sets the membrane's contact load scale to |dp|, as a steady point does (and
    the junction's load limit to `load_limit` |dp| while it integrates): a
    resumed point comes to it without a steady attempt, and with no scale the penalty followed
    each iterate's largest load (here the ramped one, 1e11 to 2e11 Pa/m over two steps; up to 20
    times |dp| at the conforming 32 kPa point's event), so the membrane's map changed between
    coupling iterations. Two steps of the conforming junction at 2 kPa from rest, level 0."""
    j = CoupledJunction(paper_scene("conforming", fidelity="navier-stokes", level=0))
    try:
        j.membrane.contact_load_scale = None  # a fresh junction's (no steady point solved)
        ks, limits = [], []

        def seen(r):
            ks.append(j.membrane.contact_stiffness)
            limits.append(j.max_load)

        opt = us.UnsteadyOptions(t_max=2e-4, ramp=2e-4)
        _, run = us.integrate_unsteady(j, 2e3, None, opt, callback=seen)
        assert len(run.t) == 2 and len(ks) > 2
        assert j.membrane.contact_load_scale == 2e3 and max(ks) == min(ks) > 0
        # the load limit holds for the integration's iterates, and only for them
        assert set(limits) == {opt.load_limit * 2e3} and j.max_load is None
    finally:
        j.close()


@pytest.mark.fem
def test_an_unsteady_point_resumed_from_its_checkpoint_takes_the_steps_the_uninterrupted_one_takes(tmp_path):
    """The top rung's scene (neo-Hookean membrane, compliant walls round the window and on the
    straight segments), level 0, 2 kPa from rest: the integration hands its state over after every
    step (`UnsteadyOptions.checkpoint_every` 0); the state after step 3, through the results
    file (`RunWriter.checkpoint_transient`, `transient`), continues the point on a new junction
    (another process's). The continued series has the uninterrupted one's times exactly and its
    Q, deflection and coupling iterations (the state restored: channels' histories and clocks,
    membrane, walls, secant columns, step controller), Q to 1e-6 (the channels' Jacobians are
    renewed, so the iterates differ within the solves' tolerances); its first three entries are
    the stored ones. A resume at another pressure is refused."""
    from fsi_knot.core.params import Membrane, Walls
    from fsi_knot.results.writer import RunWriter, create_store

    sc = paper_scene("conforming", Membrane(model="neo-hookean"), fidelity="navier-stokes", level=0)
    sc = sc.replace(device=dataclasses.replace(sc.device, walls=Walls(model="compliant")))
    opt = us.UnsteadyOptions(t_max=6e-4, ramp=3e-4, checkpoint_every=0.0)
    path = tmp_path / "r.h5"
    create_store(path, {"study": "", "study_name": "t"})
    w = RunWriter(path, "runs/s/k12/navier-stokes_L0")
    w.start({"scene": "", "fidelity": "navier-stokes", "level": 0, "knot": "[12]", "n_points": 1})
    w.checkpoint([(1e3, np.zeros(3))], point=0)
    saved = []

    def save(state):
        saved.append(len(saved) + 1)
        if len(saved) == 3:
            w.checkpoint_transient(state, point=0, elapsed=1.0)

    j = CoupledJunction(sc)
    try:
        r1, run1 = us.integrate_unsteady(j, 2e3, options=opt, save=save)
    finally:
        j.close()
    assert len(run1.t) == 6 and saved == list(range(1, 7)), (run1.t, saved)
    state = w.transient(0)
    j = CoupledJunction(sc)
    try:
        # the state comes back whole: packed again after unpacking, it is what was stored
        uf = us.UnsteadyFluid(j.fluid)
        uf.start()
        uf.unpack(us._part(state, "fluid/"))
        again = uf.packed()
        uf.close()
        assert set(again) == set(us._part(state, "fluid/"))
        assert all(np.array_equal(v, state["fluid/" + k]) for k, v in again.items())
        j.membrane.restore(us._unpack_membrane(us._part(state, "membrane/")))
        again = us._pack_membrane(j.membrane.state())
        assert set(again) == set(us._part(state, "membrane/")) and len(again) > 4  # the walls' motion too
        assert all(np.array_equal(v, state["membrane/" + k]) for k, v in again.items())
        with pytest.raises(InputError, match="dp = 2000 Pa, not 3000 Pa"):
            us.integrate_unsteady(j, 3e3, options=opt, resume=state)
        r2, run2 = us.integrate_unsteady(j, 2e3, options=opt, resume=state)
    finally:
        j.close()
    assert run2.t == run1.t and run2.start_dp == run1.start_dp == 0.0
    assert run2.Q[:3] == run1.Q[:3] and run2.coupling_iterations[:3] == run1.coupling_iterations[:3]
    np.testing.assert_allclose(run2.Q, run1.Q, rtol=1e-6)
    np.testing.assert_allclose(run2.zeta_center, run1.zeta_center, rtol=1e-5)
    assert r2.Q == pytest.approx(r1.Q, rel=1e-6) and r2.coupling_iterations > sum(run1.coupling_iterations[:3])


def test_a_failed_points_message_keeps_the_time_mean_it_had_integrated():
    """A point whose step fails after the ramp says what it had: the time mean and rms of Q over
    the last window after the ramp (as much of it as there is: here 3 ms of a sine about 2e-7),
    the numbers a long integration should not lose; before the ramp's end nothing is claimed."""
    opt = us.UnsteadyOptions(ramp=2e-3, window=15e-3)
    t = np.arange(1, 51) * 1e-4
    run = us.UnsteadyRun(t=list(t), Q=list(2e-7 * (1 + 0.01 * np.sin(2 * np.pi * 1e3 * t))))
    text = us._partial_mean(run, opt)
    m, rms = us.time_mean(run.t, run.Q, 2e-3, 5e-3)
    assert f"from 2 to 5 ms, Q averaged {m:.6g} m^3/s" in text and f"rms {rms / m:.1e}" in text
    assert abs(m / 2e-7 - 1) < 1e-3
    assert us._partial_mean(us.UnsteadyRun(t=list(t[:15]), Q=run.Q[:15]), opt) == ""


@pytest.mark.fem
def test_an_unsteady_point_stops_at_its_wall_time_budget_with_its_mean_so_far(monkeypatch):
    """``UnsteadyOptions.wall_budget``: the integration stops after the step that spends it, not
    converged and unsteady, its Q the time mean after the ramp so far (the steps past the ramp's
    end), its message naming the budget and that mean. The clock is the module's: here it runs
    1000 s a step (the progress callback advances it), so a budget of 1500 s stops the conforming
    junction's 2 kPa point (level 0, from rest, ramp 1e-4 s) after its second step, where
    without it the point would go on to t_max (50 steps)."""
    clock = {"extra": 0.0}
    real = us.time.perf_counter
    monkeypatch.setattr(us, "time", types.SimpleNamespace(perf_counter=lambda: real() + clock["extra"]))
    opt = us.UnsteadyOptions(ramp=1e-4, t_max=5e-3, wall_budget=1500.0)
    j = CoupledJunction(paper_scene("conforming", fidelity="navier-stokes", level=0))
    try:
        r, run = us.integrate_unsteady(j, 2e3, None, opt, progress=lambda n, t, Q: clock.update(extra=1000.0 * n))
    finally:
        j.close()
    assert run.status == "budget" and len(run.t) == 2 and run.t[-1] == pytest.approx(2e-4)
    assert not r.converged and r.unsteady
    m, rms = us.time_mean(run.t, run.Q, 1e-4, 2e-4)
    assert r.Q == m and r.Q_rms == rms and math.isfinite(m) and m > 0
    assert "wall-time budget of 1500 s (numerics.unsteady_budget) was spent after 0.2 ms" in r.message
    assert r.message.count(f"Q averaged {m:.6g} m^3/s") == 1


@pytest.mark.fem
def test_a_point_whose_first_step_fails_is_stored_as_failed_with_the_reason(monkeypatch):
    """Every coupling attempt of the first step (and of its two halvings) raises a `SolverError`:
    the point says ``failed`` with the step's time and the error's text, is neither converged nor
    unsteady, carries no Q, and the membrane is reset (its state of the failed iterates is not the
    next point's start). The conforming junction at 2 kPa, level 0, from rest."""
    from fsi_knot.core.errors import SolverError

    def fail(*a, **k):
        raise SolverError("no iterate")

    monkeypatch.setattr(us, "solve_fixed_point", fail)
    reset = []
    j = CoupledJunction(paper_scene("conforming", fidelity="navier-stokes", level=0))
    monkeypatch.setattr(j, "_reset_membrane", lambda: reset.append(1))
    try:
        r, run = us.integrate_unsteady(j, 2e3, None, us.UnsteadyOptions(ramp=1e-4, t_max=5e-3))
    finally:
        j.close()
    assert run.status == "failed" and run.t == []
    assert r.message.startswith("failed: unsteady step at t = 0 ms did not converge (no iterate), from rest")
    assert not r.converged and not r.unsteady and math.isnan(r.Q) and reset == [1]


@pytest.mark.fem
def test_a_step_that_no_halving_gets_through_rewinds_to_a_mark_and_goes_on(monkeypatch):
    """``UnsteadyOptions.rewinds``: the third step (from 0.2 ms) fails at 1e-4 s and at both
    halvings; the integration goes back to the older of its two marks (kept every 0.1 ms: at 0.1
    and 0.2 ms, so 0.1 ms), takes steps of 5e-5 s to 0.1 ms past the failure (0.3 ms), then
    1e-4 s again, and ends at t_max with one trajectory: times increasing, the first step's Q as
    before, and the message counting the rewind. With ``rewinds=0`` the same failure fails the
    point. The conforming junction at 2 kPa, level 0, from rest."""
    from fsi_knot.core.errors import SolverError

    real = us.solve_fixed_point
    state = {"steps": 0, "failed": 0}

    def flaky(*a, **k):
        if state["steps"] == 2 and state["failed"] < 3:
            state["failed"] += 1
            raise SolverError("no iterate")
        return real(*a, **k)

    def progress(n, t, Q):
        state["steps"] = n

    monkeypatch.setattr(us, "solve_fixed_point", flaky)
    opt = us.UnsteadyOptions(ramp=1e-4, t_max=5e-4, rewind_every=1e-4, settle_steps=50)
    j = CoupledJunction(paper_scene("conforming", fidelity="navier-stokes", level=0))
    try:
        r0, run0 = us.integrate_unsteady(j, 2e3, None, dataclasses.replace(opt, rewinds=0), progress=progress)
        state.update(steps=0, failed=0)
        r, run = us.integrate_unsteady(j, 2e3, None, opt, progress=progress)
    finally:
        j.close()
    assert state["failed"] == 3 and run0.status == "failed" and not r0.converged
    assert r0.message.startswith("failed: unsteady step at t = 0.2 ms did not converge (no iterate)")
    assert "rewind" not in r0.message
    t = np.asarray(run.t)
    steps = np.diff(np.r_[0.0, t])
    assert run.status == "t_max" and t[-1] == pytest.approx(5e-4) and np.all(steps > 0)
    assert run.Q[0] == pytest.approx(run0.Q[0], rel=1e-9)
    np.testing.assert_allclose(t, [1e-4, 1.5e-4, 2e-4, 2.5e-4, 3e-4, 4e-4, 5e-4])
    assert "1 rewind(s) past a step no halving got through" in r.message and math.isfinite(r.Q)


def test_rewind_options_are_checked():
    """A negative or fractional count of rewinds and a non-positive spacing of marks are refused,
    naming the field; 0 rewinds is allowed (the point fails at its first step that no halving gets
    through)."""
    for bad in (-1, 1.5):
        with pytest.raises(InputError, match=r"unsteady rewinds = .*: an integer >= 0"):
            us.UnsteadyOptions(rewinds=bad)
    with pytest.raises(InputError, match="unsteady rewind_every = 0"):
        us.UnsteadyOptions(rewind_every=0.0)
    assert us.UnsteadyOptions(rewinds=0).rewinds == 0
