"""Fixed-point accelerators on model problems with known fixed points."""

import numpy as np
import pytest

from fsi_knot.core.errors import FluidSolverError, InputError
from fsi_knot.coupled.accelerators import Bounds, CouplingOptions, make_accelerator, solve_fixed_point


def linear_problem(n=12, rho=1.6, seed=0):
    """G(x) = A x + b with eigenvalues in [-rho, 0.5]: plain iteration diverges for rho > 1."""
    rng = np.random.default_rng(seed)
    Qm, _ = np.linalg.qr(rng.standard_normal((n, n)))
    A = Qm @ np.diag(np.linspace(-rho, 0.5, n)) @ Qm.T
    b = rng.standard_normal(n)
    xstar = np.linalg.solve(np.eye(n) - A, b)
    return (lambda x: (A @ x + b, float(np.sum(A @ x + b)), None)), xstar


def run(method, G, n, **kw):
    opt = CouplingOptions(method=method, tol=1e-10, max_iterations=200, **kw)
    return solve_fixed_point(G, np.zeros(n), make_accelerator(opt), opt)


def test_iqn_ils_solves_linear_problem_in_n_plus_few_iterations():
    G, xstar = linear_problem()
    res = run("iqn-ils", G, 12)
    assert res.converged and res.iterations <= 12 + 3
    assert np.allclose(res.x, xstar, rtol=1e-8)


def test_constant_relaxation_needs_small_omega():
    G, xstar = linear_problem(rho=1.6)
    assert not run("constant", G, 12, omega=1.0).converged  # spectral radius 1.6: diverges
    res = run("constant", G, 12, omega=0.7)  # |1 - 0.7 (1 + lambda)| < 1 for all lambda
    assert res.converged and np.allclose(res.x, xstar, rtol=1e-7)


def test_aitken_converges_on_scalar_like_problem():
    # one dominant unstable mode: Aitken's single factor finds it
    n = 6
    A = np.diag([-1.8, 0.1, 0.05, 0.0, -0.05, 0.1])
    b = np.ones(n)
    G = lambda x: (A @ x + b, float(x.sum()), None)
    res = run("aitken", G, n)
    assert res.converged and res.iterations < 30
    assert np.allclose(res.x, np.linalg.solve(np.eye(n) - A, b))


def test_history_reuse_across_points_reduces_iterations():
    """A sequence of nearby problems (as in a pressure sweep): reuse lowers the iteration count."""
    rng = np.random.default_rng(3)
    n = 20
    Qm, _ = np.linalg.qr(rng.standard_normal((n, n)))
    A = Qm @ np.diag(np.linspace(-1.5, 0.6, n)) @ Qm.T

    def sweep(reuse):
        opt = CouplingOptions(method="iqn-ils", tol=1e-8, max_iterations=100, reuse=reuse)
        acc = make_accelerator(opt)
        its, x = [], np.zeros(n)
        for s in np.linspace(1, 2, 8):
            G = lambda x, s=s: (A @ x + s * np.ones(n), 0.0, None)
            r = solve_fixed_point(G, x, acc, opt)
            assert r.converged
            its.append(r.iterations)
            x = r.x
        return its

    no_reuse, reuse = sweep(0), sweep(8)
    assert sum(reuse[1:]) < 0.6 * sum(no_reuse[1:])


def _stiff_steps(filter_eps, filter_kind, steps=25, n=60):
    """Coupling iterations per step of a sequence of linear problems ``x = -M x + b_k`` (an
    added-mass-like map: M SPD with eigenvalues from 1e-3 to 50, so plain iteration diverges),
    each step's right-hand side moving a little, with the columns of 10 steps reused."""
    rng = np.random.default_rng(1)
    Qm, _ = np.linalg.qr(rng.standard_normal((n, n)))
    lam = np.geomspace(1e-3, 50, n)
    M = (Qm * lam) @ Qm.T
    opt = CouplingOptions(
        method="iqn-ils", tol=1e-6, max_iterations=60, reuse=10, filter_eps=filter_eps, filter_kind=filter_kind
    )
    acc, x, its = make_accelerator(opt), np.zeros(n), []
    for k in range(steps):
        b = np.sin(0.05 * k + 0.1 * np.arange(n)) * (1 + lam) + 1.0
        r = solve_fixed_point(lambda z, b=b: (-M @ z + b, 0.0, None), x, acc, opt)
        its.append(r.iterations if r.converged else 10**3)
        x = r.x
    return its


def test_the_column_filter_keeps_the_small_columns_a_step_needs_to_converge():
    """A filter relative to the largest |R_ii| (QR1) at 1e-3 drops the small columns of a step's
    last iterations: the steps of a stiff sequence take 30-46 iterations each; relative to each
    column's own norm (QR2) at 1e-3 they take 2-13 once the history holds the map, as without a
    filter."""
    none = _stiff_steps(1e-10, "max")
    qr1 = _stiff_steps(1e-3, "max")
    qr2 = _stiff_steps(1e-3, "column")
    assert max(none) < 60 and max(qr2) < 60 and sum(qr2[5:]) <= 1.5 * sum(none[5:])
    assert sum(qr1[5:]) >= 5 * sum(qr2[5:])
    with pytest.raises(InputError, match="filter_kind"):
        CouplingOptions(filter_kind="qr3")


def _unrelated_points(restart_growth, points=4, n=40, trial=0):
    """Convergence and iterations of consecutive points whose linear maps share their spectrum
    (three unstable modes, -3, 2 and -1.5) but not their eigenvectors: the columns reused from
    one point describe a map the next one does not have (an unsteady step after the flow moved)."""
    rng = np.random.default_rng(0)
    lam = np.concatenate([[-3.0, 2.0, -1.5], rng.uniform(-0.5, 0.5, n - 3)])
    opt = CouplingOptions(
        method="iqn-ils",
        tol=1e-8,
        max_iterations=40,
        reuse=5,
        filter_eps=1e-3,
        filter_kind="column",
        stall_window=0,
        restart_growth=restart_growth,
    )
    acc, out = make_accelerator(opt), []
    for k in range(points):
        r = np.random.default_rng(10 + k + 100 * trial)
        Qm, _ = np.linalg.qr(r.standard_normal((n, n)))
        A, b = (Qm * lam) @ Qm.T, r.standard_normal(n)
        res = solve_fixed_point(lambda x, A=A, b=b: (A @ x + b, float(np.sum(A @ x + b)), None), np.zeros(n), acc, opt)
        assert not res.converged or np.allclose(res.x, np.linalg.solve(np.eye(n) - A, b), rtol=1e-6)
        out.append((res.converged, res.iterations))
    return out


def test_columns_of_another_map_are_dropped_when_the_residual_grows():
    """With the reused columns the third point's first update more than doubles the residual
    and the point does not converge in 40 iterations (in 5 of 6 draws); dropping them there
    converges every point, within 30 iterations, where a fresh point takes about 20."""
    kept = [_unrelated_points(0.0, trial=t) for t in range(6)]
    dropped = [_unrelated_points(2.0, trial=t) for t in range(6)]
    assert sum(not ok for pts in kept for ok, _ in pts) >= 4
    assert all(ok and its <= 30 for pts in dropped for ok, its in pts)
    assert [pts[0] for pts in kept] == [pts[0] for pts in dropped]  # nothing to drop at the first point
    with pytest.raises(InputError, match="restart_growth"):
        CouplingOptions(restart_growth=0.5)


def test_nonlinear_membrane_like_problem_with_bounds():
    """zeta = c q^(1/3) with q falling as the gap closes; bounded by the wall (1 - eps) h."""
    h, eps = 1.0, 1e-2

    def G(z):
        gap = np.maximum(h - z, 1e-12)
        q = 50.0 * (1 - 1 / (1 + gap**3 / 1e-3))  # throttled load
        zt = np.minimum(0.9 * np.cbrt(q) * np.ones_like(z), (1 - eps) * h)
        return zt, float(q.mean()), None

    for method in ("aitken", "iqn-ils"):
        opt = CouplingOptions(method=method, tol=1e-9, max_iterations=100)
        res = solve_fixed_point(G, np.zeros(3), make_accelerator(opt), opt, Bounds(upper=np.full(3, (1 - eps) * h)))
        assert res.converged, method
        zt, _, _ = G(res.x)
        assert np.allclose(zt, res.x, rtol=1e-8) and np.all(res.x <= (1 - eps) * h)


def test_non_finite_output_is_reported_not_raised():
    G = lambda x: (x * np.nan, 0.0, None)
    opt = CouplingOptions()
    res = solve_fixed_point(G, np.ones(2), make_accelerator(opt), opt)
    assert not res.converged and "non-finite" in res.message and res.iterations == 1


@pytest.mark.parametrize(
    "kw, field",
    [
        (dict(method="newton"), "numerics.coupling"),
        (dict(tol=0), "numerics.tol"),
        (dict(max_iterations=0), "numerics.max_iterations"),
        (dict(omega=2), "numerics.omega"),
    ],
)
def test_bad_options(kw, field):
    with pytest.raises(InputError, match=field):
        CouplingOptions(**kw)


def test_a_residual_floor_stops_early_as_stagnated():
    """A map whose output keeps switching (like a chattering contact set) cannot meet the
    tolerance: the iteration gives up once a window brings no gain, with a message."""
    calls = [0]

    def G(x):
        calls[0] += 1
        out = 0.5 * x + 1.0 + 1e-3 * (-1) ** calls[0]
        return out, float(out.sum()), None

    opt = CouplingOptions(method="constant", omega=1.0, tol=1e-10, max_iterations=500)
    res = solve_fixed_point(G, np.zeros(4), make_accelerator(opt), opt)
    assert not res.converged and "stagnated" in res.message and res.iterations < 60
    off = dict(method="constant", omega=1.0, tol=1e-10, max_iterations=100, stall_window=0)
    opt0 = CouplingOptions(**off)
    assert solve_fixed_point(G, np.zeros(4), make_accelerator(opt0), opt0).iterations == 100


def test_slow_but_steady_convergence_is_not_called_stagnation():
    """Contraction 0.95 per iteration: slow, but each 15-iteration window gains 54 %."""
    G = lambda x: (0.95 * x + 0.05, float(x.sum()), None)
    opt = CouplingOptions(method="constant", omega=1.0, tol=1e-8, max_iterations=1000)
    res = solve_fixed_point(G, np.zeros(3), make_accelerator(opt), opt)
    assert res.converged and np.allclose(res.x, 1.0, atol=1e-6) and res.iterations > 300


def test_a_floor_with_a_settled_flow_is_converged_in_q():
    """A deflection that keeps switching by 1e-5 (a contact line moving by a dof) while the scalar
    output has settled to within `floor_q`: accepted as converged in Q, with the floor and the
    spread in the message; the same floor with a flow that moves by more than `floor_q`, or a
    floor above `floor`, stays failed."""
    calls = [0]

    def G(x, q_noise=0.0, amp=1e-5):
        calls[0] += 1
        sign = (-1) ** calls[0]
        out = 0.5 * x + 1.0
        out[0] += amp * sign
        return out, 3.0 + q_noise * sign, None

    opt = CouplingOptions(method="constant", omega=1.0, tol=1e-8, max_iterations=500)
    res = solve_fixed_point(G, np.zeros(4), make_accelerator(opt), opt)
    assert res.converged and "converged in Q" in res.message and "floor" in res.message
    assert np.allclose(res.x, 2.0, atol=1e-4)
    settled = solve_fixed_point(lambda x: G(x, q_noise=1e-4), np.zeros(4), make_accelerator(opt), opt)
    assert settled.converged and "spread 6.7e-05" in settled.message  # 2e-4 / 3 < floor_q = 1e-4
    moving = solve_fixed_point(lambda x: G(x, q_noise=2e-4), np.zeros(4), make_accelerator(opt), opt)
    assert not moving.converged and "stagnated" in moving.message  # 4e-4 / 3 > floor_q
    strict = CouplingOptions(method="constant", omega=1.0, tol=1e-8, max_iterations=500, floor_q=0.0)
    assert not solve_fixed_point(lambda x: G(x, q_noise=1e-6), np.zeros(4), make_accelerator(strict), strict).converged
    high = solve_fixed_point(lambda x: G(x, amp=1e-2), np.zeros(4), make_accelerator(opt), opt)
    assert not high.converged and "stagnated" in high.message


def test_a_failing_evaluation_halves_the_step_back_to_the_last_good_iterate():
    """A map that has no value beyond x = 1.3 (a channel without a steady state there) around a
    fixed point at x* = 1: the plain step from x0 = 0 overshoots into the gap, the halved one
    does not, and IQN-ILS converges to x* from there."""
    calls = []

    def G(x):
        calls.append(x.copy())
        if np.any(x > 1.3):
            raise FluidSolverError("no steady state here")
        xt = -1.5 * x + 2.5  # fixed point 1; plain iteration diverges
        return xt, float(xt.sum()), None

    opt = CouplingOptions(method="constant", omega=1.0, tol=1e-10, max_iterations=100, retreats=0)
    res = solve_fixed_point(G, np.zeros(2), make_accelerator(opt), opt)
    assert not res.converged and res.message.startswith("evaluation failed") and res.iterations == 1
    assert np.array_equal(res.x, np.zeros(2))  # the last iterate that was evaluated

    for method in ("constant", "iqn-ils"):
        calls.clear()
        opt = CouplingOptions(method=method, omega=1.0, tol=1e-10, max_iterations=100, retreats=3)
        res = solve_fixed_point(G, np.zeros(2), make_accelerator(opt), opt)
        if method == "constant":  # the halved steps cannot make a divergent iteration converge
            assert not res.converged and res.retreats >= 1
            continue
        assert res.converged and res.retreats >= 1 and "halved" in res.message, res.message
        assert np.allclose(res.x, 1.0, rtol=1e-9)
    # the first step 0 -> 2.5 fails; its halving lands on 1.25 (the segment back to 0)
    assert np.allclose(calls[1], 2.5) and np.allclose(calls[2], 1.25)


def test_a_map_that_fails_at_the_first_iterate_is_not_retried():
    calls = []

    def G(x):
        calls.append(x)
        raise FluidSolverError("no steady state here")

    opt = CouplingOptions(retreats=3)
    res = solve_fixed_point(G, np.ones(2), make_accelerator(opt), opt)
    assert not res.converged and len(calls) == 1 and res.iterations == 0
    assert "no steady state here" in res.message and "halv" not in res.message


@pytest.mark.parametrize("method", ["iqn-ils", "aitken"])
def test_an_accelerator_restored_from_its_state_takes_the_same_iterations(method):
    """What an accelerator learnt at earlier points (IQN-ILS: the secant columns per point; Aitken:
    its factor) comes back from `state` in a new one (an unsteady point's checkpoint, resumed in
    another process): the next point's iterates are the same, to rounding; a fresh accelerator
    takes other ones (the test could not pass with `restore` doing nothing)."""
    rng = np.random.default_rng(5)
    n = 15
    Qm, _ = np.linalg.qr(rng.standard_normal((n, n)))
    A = Qm @ np.diag(np.linspace(-1.4, 0.5, n)) @ Qm.T
    opt = CouplingOptions(method=method, tol=1e-9, max_iterations=200, reuse=3)
    acc = make_accelerator(opt)
    for k in range(3):
        assert solve_fixed_point(lambda x, k=k: (A @ x + k, 0.0, None), np.zeros(n), acc, opt).converged
    copy, fresh = make_accelerator(opt), make_accelerator(opt)
    copy.restore({k: np.array(v) for k, v in acc.state().items()})

    def iterates(a):
        seen = []
        res = solve_fixed_point(lambda x: (seen.append(x.copy()) or A @ x + 3.0, 0.0, None), np.zeros(n), a, opt)
        assert res.converged
        return seen

    want, got, other = iterates(acc), iterates(copy), iterates(fresh)
    assert len(got) == len(want) and all(np.allclose(a, b, rtol=1e-12, atol=1e-12) for a, b in zip(got, want))
    assert len(other) != len(want) or not all(np.allclose(a, b) for a, b in zip(other, want))


def test_iqn_ils_keeps_at_most_as_many_columns_as_unknowns():
    """A map of 3 unknowns that never settles (a fresh perturbation at every evaluation, as an
    inexact inner solve gives) piles up more secant columns than unknowns: the least squares
    keeps the newest 3 (more are dependent; with them R was not square and the update raised
    numpy's LinAlgError instead of iterating on)."""
    rng = np.random.default_rng(7)
    A = np.diag([-0.8, 0.3, 0.5])
    G = lambda x: (A @ x + 1.0 + 1e-3 * rng.standard_normal(3), 0.0, None)
    opt = CouplingOptions(method="iqn-ils", tol=1e-12, max_iterations=25, stall_window=0)
    res = solve_fixed_point(G, np.zeros(3), make_accelerator(opt), opt)
    assert not res.converged and res.iterations == 25
    assert np.allclose(res.x, np.linalg.solve(np.eye(3) - A, np.ones(3)), atol=0.05)
