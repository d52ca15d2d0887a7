"""The compliant walls round the window in the coupled point (docs/models/walls.md,
"The window's walls").

With ``[walls] model = "compliant"`` (and ``window = true``, the default) the PDMS block round the
window and the meshed margins (`fsi_knot.walls.block.JunctionBlock`) deforms under both channels'
pressure, beside the straight segments of the lumped network. Its state in the coupled fixed
point is each channel's pressure profile along its axis (`fsi_knot.walls.block.AxialProfile`: the
values at the nodes of a grid over the meshed part), scaled by a compliance ``w/E`` to metres, so
that it sits in the same vector as the deflection (the accelerator and the tolerance see both):

    x = [ζ at the membrane's dofs,  (w/E) p_upper(grid_upper),  (w/E) p_lower(grid_lower)]

One evaluation of the map: the block under the profiles of x -> its displacement moves the
fluid's walls (`Fluid.set_walls`) and the membrane's far walls (`MembraneSolver.wall_motion`,
which moves the contact's gap line) -> fluid, network, membrane as usual -> the new profiles,
binned from the fluid's pressure on each channel's walls (`Fluid.wall_pressure`).

The membrane's clamped edges sit on the block and move with it: the membrane's plane moves as
the transfinite interpolation of its edges' motion into the window (`fsi_knot.walls.block.coons`),
the membrane deflects from that moved plane, and the gap a far wall leaves is measured from it
(at a conforming section's side walls, where the floor meets the membrane plane, the two move
together and the gap stays closed).

The block is linear: its displacement at the points the fluid and the membrane need is a
matrix times the profiles' values. The matrix (the response to each unit value) takes one LU
factorisation of the block and one solve per value; it depends on the geometry, the level and ν
only (it scales with 1/E), and is kept on disk (`fsi_knot.core.resources.cache_dir`), so a
junction built again with the same meshes reads it in milliseconds.
"""

from __future__ import annotations

import hashlib
import logging
import math
import time

import numpy as np

from ..core.params import SIDES
from ..core.resources import cache_dir
from ..walls.block import RATIO, WALL_CELLS, AxialProfile, JunctionBlock, coons

log = logging.getLogger(__name__)

#: the length at each port over which a profile's gradient is fitted, as a fraction of the margin
PORT_FIT = 0.3


class WindowWalls:
    """The block round a junction's window, as a part of the coupled state (SI units).

    Parameters
    ----------
    scene : the junction's scene (device, numerics.level).
    geom : its `geometry.crossing.JunctionGeometry` (margins).
    fluid : the junction's fluid rung (`fsi_knot.coupled.fluids.Fluid`, with its walls' part).
    membrane : the junction's `fsi_knot.membrane.solver.MembraneSolver` (with walls).
    """

    def __init__(self, scene, geom, fluid, membrane):
        t0 = time.perf_counter()
        dev, level = scene.device, scene.numerics.level
        self.E, self.nu = dev.walls.elastic(dev.membrane)
        self.fluid, self.membrane = fluid, membrane
        self.scale = max(dev.upper.width, dev.lower.width) / self.E  # m/Pa
        spacing = min(dev.upper.width, dev.lower.width) / WALL_CELLS / RATIO**level
        half = {"upper": geom.upper_half_length, "lower": geom.lower_half_length}
        fit = int(round(PORT_FIT * geom.margin / spacing)) + 1
        self.profiles = {}
        for side in SIDES:
            n = int(math.ceil(2 * half[side] / spacing)) + 1
            self.profiles[side] = AxialProfile(np.linspace(-half[side], half[side], n), fit)
        self.sizes = [self.profiles[side].size for side in SIDES]
        # the points whose displacement the fluid (its walls, its window) and the membrane (its far
        # walls, its plane) need
        fluid_points = fluid.wall_points()
        zx = membrane.Vz.tabulate_dof_coordinates()[:, :2]
        plane = np.column_stack([zx[:, 0], np.zeros(len(zx)), zx[:, 1]])
        far = {
            "upper": np.column_stack([zx[:, 0], dev.upper.depth(zx[:, 1]), zx[:, 1]]),
            "lower": np.column_stack([zx[:, 0], -dev.lower.depth(zx[:, 0]), zx[:, 1]]),
        }
        groups = {"fu": fluid_points["upper"], "fl": fluid_points["lower"], "mu": far["upper"]}
        groups.update(ml=far["lower"], mp=plane)
        bounds = np.cumsum([0] + [len(b) for b in groups.values()])
        self._slices = {key: slice(bounds[i], bounds[i + 1]) for i, key in enumerate(groups)}
        points = np.concatenate(list(groups.values()))
        self.half = (dev.lower.width / 2, dev.upper.width / 2)  # the window's half sides (x, z)
        self._R = self._window_responses(dev, geom.margin, level, points) / self.E  # (n_values, n, 3), m/Pa
        self.last_motion = None
        self.setup_time = time.perf_counter() - t0
        log.info(
            "compliant window: %d profile values, %d wall points, set up in %.1f s",
            self.size,
            len(points),
            self.setup_time,
        )

    def _window_responses(self, dev, margin: float, level: int, points: np.ndarray) -> np.ndarray:
        """The responses at ``points`` (times E): sampled from the block on its surfaces, and,
        for points inside the window's plane (no block there), interpolated from the motion of
        the window's edges (`coons`)."""
        a, b = self.half
        tol = 1e-9 * min(a, b)
        inside = (np.abs(points[:, 1]) <= tol) & (np.abs(points[:, 0]) < a - tol) & (np.abs(points[:, 2]) < b - tol)
        n_edge = 4 * max(len(p.grid) for p in self.profiles.values()) + 1
        along = {"x-": np.linspace(-b, b, n_edge), "x+": np.linspace(-b, b, n_edge)}
        along.update({"z-": np.linspace(-a, a, n_edge), "z+": np.linspace(-a, a, n_edge)})
        edge_points = {
            "x-": np.column_stack([np.full(n_edge, -a), np.zeros(n_edge), along["x-"]]),
            "x+": np.column_stack([np.full(n_edge, a), np.zeros(n_edge), along["x+"]]),
            "z-": np.column_stack([along["z-"], np.zeros(n_edge), np.full(n_edge, -b)]),
            "z+": np.column_stack([along["z+"], np.zeros(n_edge), np.full(n_edge, b)]),
        }
        sampled = np.concatenate([points[~inside]] + list(edge_points.values()))
        R_s = self._responses(dev, margin, level, sampled)
        n_out = int(np.sum(~inside))
        R = np.empty((R_s.shape[0], len(points), 3))
        R[:, ~inside] = R_s[:, :n_out]
        if np.any(inside):
            edges = {}
            for i, key in enumerate(edge_points):
                blk = R_s[:, n_out + i * n_edge : n_out + (i + 1) * n_edge]  # (n_values, n_edge, 3)
                edges[key] = np.moveaxis(blk, 1, -1)  # (n_values, 3, n_edge)
            R[:, inside] = np.moveaxis(coons(points[inside], self.half, along, edges), -1, 1)
        return R

    def _responses(self, dev, margin: float, level: int, points: np.ndarray) -> np.ndarray:
        """The block's response to each unit profile value at ``points``, times E (m): read from
        the cache, or computed (one LU, one solve per value) and cached."""
        w, up, lo = dev.walls, dev.upper, dev.lower
        key = (
            repr(
                (
                    "junction-block-v2",
                    (up.shape, up.width, up.height, lo.shape, lo.width, lo.height),
                    (w.upper_thickness, w.lower_thickness, w.slab_width, self.nu, margin, level, WALL_CELLS),
                    [(p.grid.tolist(), p.fit) for p in self.profiles.values()],
                )
            ).encode()
            + np.round(points, 12).tobytes()
        )
        path = cache_dir("blocks") / f"{hashlib.sha256(key).hexdigest()[:24]}.npy"
        if path.is_file():
            try:
                R = np.load(path)
                if R.shape == (self.size, len(points), 3) and np.all(np.isfinite(R)):
                    return R
            except (OSError, ValueError):
                pass
            log.warning("compliant window: cached block response %s unreadable; computing it again", path)
        t0 = time.perf_counter()
        block = JunctionBlock(dev, margin, level)
        try:
            R = block.responses(self.profiles, points) * self.E
        finally:
            block.destroy()
        log.info(
            "compliant window: block of %d dofs, %d responses in %.1f s (cached as %s)",
            block.num_dofs,
            self.size,
            time.perf_counter() - t0,
            path,
        )
        tmp = path.with_suffix(".tmp.npy")
        np.save(tmp, R)
        tmp.replace(path)
        return R

    @property
    def size(self) -> int:
        """Entries of the walls' part of the coupled state."""
        return sum(self.sizes)

    def apply(self, state: np.ndarray) -> dict:
        """Deform the block under the profiles of ``state``; hand its motion to the fluid's walls
        and the membrane's far walls; returns {side: the far wall's motion away from the membrane
        plane at the membrane's deflection dofs (m)}."""
        u = self.last_motion = np.tensordot(state / self.scale, self._R, axes=1)
        sl = self._slices
        self.fluid.set_walls({"upper": u[sl["fu"]], "lower": u[sl["fl"]]})
        plane = u[sl["mp"], 1]  # the membrane plane's own vertical motion (its clamped edges')
        far = {"upper": u[sl["mu"], 1] - plane, "lower": plane - u[sl["ml"], 1]}
        for side, motion in far.items():
            self.membrane.wall_motion[side].x.array[:] = motion
        return far

    def state(self, net, dp: float, fluid) -> np.ndarray:
        """The walls' part of the state from the fluid's last response (its pressure on each
        channel's walls, binned onto the profiles' grids; ``net`` the network's port pressures
        under the applied ``dp``, Pa). ``fluid``: the one that responded (the unsteady rung's time
        integrators, not the steady rung the walls were built with: its fields stay at the start
        point's flow). The walls take the gauge pressure: the network's pressures
        keep the knot's outlet at 0, while the lower of its two ports is at atmospheric pressure
        (the outlet for dp > 0, the inlet for dp < 0: the pressurised end is the one the flow
        enters, as for the straight segments, `network._solve_chain`), so for dp < 0 they are
        raised by |dp|."""
        gauge = max(0.0, -float(dp))
        parts = []
        for side in SIDES:
            s, p = fluid.wall_pressure(net, side)
            parts.append(self.scale * binned(self.profiles[side].grid, s, p + gauge))
        return np.concatenate(parts)

    def max_motion(self) -> float:
        """Largest displacement (m) of the fluid's walls at the last `apply` (0 before)."""
        if self.last_motion is None:
            return 0.0
        sl = self._slices
        walls = self.last_motion[sl["fu"].start : sl["fl"].stop]
        return float(np.max(np.linalg.norm(walls, axis=1), initial=0.0))

    def destroy(self) -> None:
        """Nothing to free: the block's factors are released once its responses are known."""


def binned(grid: np.ndarray, s: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Mean of the values ``p`` at axial positions ``s`` in the cell of each node of the uniform
    ``grid`` (half a spacing either side); a node whose cell holds no value takes the linear
    interpolation of its neighbours'."""
    h = grid[1] - grid[0]
    k = np.clip(np.rint((s - grid[0]) / h).astype(int), 0, len(grid) - 1)
    total = np.bincount(k, weights=p, minlength=len(grid))
    count = np.bincount(k, minlength=len(grid))
    have = count > 0
    if not np.any(have):
        raise RuntimeError("walls: no pressure values on the channel's walls")
    out = np.empty(len(grid))
    out[have] = total[have] / count[have]
    out[~have] = np.interp(grid[~have], grid[have], out[have])
    return out
