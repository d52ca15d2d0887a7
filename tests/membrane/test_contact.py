"""Contact on the deformed surface: the membrane alone pressed onto the flat and the parabolic
floor, FvK and neo-Hookean. The gap holds at the surface's actual position to 1e-3 h0, and the
fluid (whose mesh follows the surface above fixed window points and clips it at the gap line)
sees the membrane's own gap (docs/models/membrane.md, "Contact")."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from fsi_knot.core.params import Channel, Membrane

S = pytest.importorskip("fsi_knot.membrane.solver")
from fsi_knot.fluid.motion import column_displacement  # noqa: E402

A = 0.96e-3  # the paper's window side (m)
EPS = 0.02


@functools.lru_cache(maxsize=None)
def pressed(shape: str, model: str, q: float, level: int = 0):
    channel = Channel(shape=shape)
    solver = S.MembraneSolver(
        S.window_mesh(A, A, level),
        Membrane(model=model),
        eps_gap=EPS,
        lower_depth=S.channel_depth(channel, "lower"),
        upper_depth=S.channel_depth(channel, "upper"),
    )
    res = solver.solve(q)
    assert res.converged
    return channel, solver, res


CASES = [
    ("rectangular", "fvk", 3e4),
    ("conforming", "fvk", 1e5),
    ("rectangular", "neo-hookean", 3e4),
    ("conforming", "neo-hookean", 3e4),
]


@pytest.mark.parametrize("shape, model, q", CASES)
def test_the_gap_holds_at_the_surface_s_actual_position(shape, model, q):
    channel, solver, res = pressed(shape, model, q)
    X = np.random.default_rng(7).uniform(-A / 2, A / 2, (6000, 2))
    # where each sampled membrane point actually is: X + u(X) (neo-Hookean), X (FvK kinematics)
    x = X + solver.displacement_at(X) if model == "neo-hookean" else X
    zeta = solver.deflection_at(X)
    gap = (1 - EPS) * channel.depth(x[:, 0]) - zeta
    assert gap.min() >= -1e-3 * channel.height, gap.min() / channel.height
    assert gap.min() < 1e-4 * channel.height  # it touches
    assert res.contact_fraction > 0.01
    assert res.max_penetration <= 1e-3 * channel.height


@pytest.mark.parametrize("shape, model, q", CASES)
def test_the_fluid_sees_the_membrane_s_gap(shape, model, q):
    """The lower channel's nodes on the membrane move with the surface above them: the gap the
    fluid keeps (depth minus its clipped displacement) equals the membrane's own gap there."""
    channel, solver, _ = pressed(shape, model, q)
    x = np.random.default_rng(8).uniform(-A / 2, A / 2, (4000, 2))  # window points (x, z)
    surface = solver.spatial_deflection_at(x) if model == "neo-hookean" else solver.deflection_at(x)
    nodes = np.column_stack([x[:, 0], np.zeros(len(x)), x[:, 1]])  # on the membrane plane y = 0
    fluid_gap = channel.depth(x[:, 0]) + column_displacement(nodes, surface, "lower", channel, EPS)
    membrane_gap = channel.depth(x[:, 0]) - surface
    assert np.max(np.abs(fluid_gap - membrane_gap)) <= 1e-3 * channel.height


def conforming_neo_hookean():
    """A fresh neo-Hookean membrane over the conforming floor (the tests below change its state)."""
    channel = Channel(shape="conforming")
    solver = S.MembraneSolver(
        S.window_mesh(A, A, 0),
        Membrane(model="neo-hookean"),
        eps_gap=EPS,
        lower_depth=S.channel_depth(channel, "lower"),
    )
    return channel, solver


def test_a_solve_that_fails_at_its_start_says_whether_the_start_was_in_equilibrium():
    """A solve that does not get past 1e-3 of its load increment reports the residual of the
    state it started from (`MembraneResult.start_residual`): at the Newton tolerance when the
    state converged. Here no continuation step is allowed, so the solve fails at its start."""
    channel, solver = conforming_neo_hookean()
    assert solver.solve(3e4).converged and np.isnan(solver.solve(3e4).start_residual)
    solver.max_steps = 0
    still = solver.solve(3e4)
    assert not still.converged and still.start_residual < 1e-6


def test_the_walls_and_the_penalty_move_with_the_load():
    """A solve starts from its state's equilibrium whatever changed since: the walls' motion and
    the contact penalty go from the state's to the targets' along the continuation, with the
    load. Before, a floor that a coupled iterate moved 10 % of its depth into the pressed membrane
    put the start at a residual of order one (1e3 with the penalty that the solve's penetration
    then raised), and a retried unsteady step whose membrane was restored without its walls failed
    at its start at every halving (the rectangular [12] at 36 kPa, level 1)."""
    channel, solver = conforming_neo_hookean()
    solver.contact_load_scale = 3e4
    assert solver.solve(3e4).converged
    state = solver.state()
    solver.max_steps = 0  # no step: the start's residual is what the solve sees first
    solver.wall_motion["lower"].x.array[:] = -0.1 * channel.height  # the floor rises into the membrane
    assert solver.solve(3.1e4).start_residual < 1e-6
    solver.wall_motion["lower"].x.array[:] = 0.0
    solver.contact_load_scale = 3e6  # a hundred-fold penalty
    assert solver.solve(3.1e4).start_residual < 1e-6
    # the floor rising by a fifth of its depth (where it has one) into the pressed membrane: the
    # continuation reaches it, and the gap holds at the moved floor
    solver.restore(state)
    solver.max_steps, solver.contact_load_scale = 200, 3e4
    x = solver.Vz.tabulate_dof_coordinates()[:, 0]
    rise = 0.2 * S.channel_depth(channel, "lower").depth(x)
    solver.wall_motion["lower"].x.array[:] = -rise
    res = solver.solve(3.1e4)
    assert res.converged and res.max_penetration <= 1e-3 * channel.height
    z = solver.zeta.x.array
    assert np.max(z - (1 - EPS) * (S.channel_depth(channel, "lower").depth(x) - rise)) <= 1e-3 * channel.height
    assert np.max(z) > 0.5 * channel.height  # (pressed: it does reach the floor's line)


def test_a_restored_state_keeps_the_penalty_it_was_in_equilibrium_with():
    """A state taken at one contact penalty and restored after a solve that stiffened it (an
    unsteady step retried after a failed attempt: the attempt raised the penalty) is in
    equilibrium again: `restore` puts back the penalty and the walls' motion with the state.
    With the stiffer penalty the restored state's residual was of order one (a retried step's
    membrane took no load step, its start at 70 times the load's residual)."""
    channel, solver = conforming_neo_hookean()
    solver.contact_load_scale = 4e4
    first = solver.solve(4e4)
    assert first.converged and first.max_penetration > 0  # in contact: the penalty acts
    k, state = solver.contact_stiffness, solver.state()
    solver.contact_load_scale = 4e6  # a hundred-fold penalty, kept while the scale stays
    solver.wall_motion["lower"].x.array[:] = 0.05 * channel.height  # and the floor moved away
    assert solver.solve(4e4).converged and solver.contact_stiffness >= 99 * k
    solver.restore(state)
    assert solver.contact_stiffness == k
    solver.wall_motion["lower"].x.array[:] = 0.0  # the next target: the state's own walls
    solver.max_steps = 0  # the solve fails at its start and reports that start's residual
    again = solver.solve(4e4)
    assert not again.converged and again.start_residual < 1e-6


class _FailingOnce:
    """A stand-in for a membrane's SNES whose first solve reports a failed linear solve at its
    first iteration (as a MUMPS factorisation out of workspace does); the rest is the real SNES."""

    def __init__(self, snes):
        self._snes, self.state = snes, "fresh"

    def __getattr__(self, name):
        return getattr(self._snes, name)

    def solve(self, b, x):
        if self.state == "fresh":
            self.state = "failed"  # nothing solved
            return
        self.state = "solved"
        self._snes.solve(b, x)

    def getConvergedReason(self):
        return -3 if self.state == "failed" else self._snes.getConvergedReason()  # DIVERGED_LINEAR_SOLVE

    def getIterationNumber(self):
        return 0 if self.state == "failed" else self._snes.getIterationNumber()


def test_a_factorisation_out_of_workspace_is_analysed_afresh_not_cut():
    """MUMPS keeps the analysis of the first Jacobian (pivot order, workspace estimate); a
    stiffer penalty's delayed pivots can exceed it (INFOG(1) = -9: measured on the conforming
    32 kPa unsteady point, where every later Newton run failed at its first factorisation and the
    continuation cut its increment to 3e-8 of the load, while a fresh solver took the same load
    in one increment). The solver drops the factorisation, so that the next is analysed afresh,
    and takes the same increment again: the solve converges with no rejected step (cutting the
    increment rejects one) on a new factor matrix."""
    _, solver = conforming_neo_hookean()
    assert solver.solve(1e4).converged  # the factor matrix exists
    pc = solver.snes.getKSP().getPC()
    old = pc.getFactorMatrix()  # held: the new factor matrix cannot take its address
    fake = solver.snes = _FailingOnce(solver.snes)
    solver._mumps_error = lambda: -9 if fake.state == "failed" else 0
    res = solver.solve(2e4)
    assert fake.state == "solved"
    assert res.converged and res.rejected_steps == 0, res
    assert solver.factorisations_renewed == 1
    assert pc.getFactorMatrix().handle != old.handle and pc.getFactorSolverType() == "mumps"
