"""Fit the finite-strain law of the validity checks from `make membrane-law`
(`fsi_knot.analysis.validity.FINITE_STRAIN_LAW`; docs/models.md, "Validity").

For each section shape and fluid rung of the study: the FvK and the neo-Hookean run at the same
pressures; the difference ``|Q_NH / Q_FvK - 1|`` against the FvK point's largest membrane slope
``s``. Least squares in log-log, ``|ΔQ/Q| = c s^p``, over the converged pairs with
``1e-4 < |ΔQ/Q| < 0.2`` of every rung together (lubrication and Stokes), per shape.

Usage: python scripts/membrane_law_fit.py [results/membrane_law.h5]
"""

import sys

import h5py
import numpy as np

path = sys.argv[1] if len(sys.argv) > 1 else "results/membrane_law.h5"
with h5py.File(path, "r") as f:
    runs = f["runs"]
    for shape in ("conforming", "rectangular"):
        s_all, d_all = [], []
        print(f"{shape}:")
        for rung in ("lubrication_L0", "stokes_L0"):
            try:
                a = runs[f"paper_{shape}__membrane.model=fvk/k12/{rung}"]
                b = runs[f"paper_{shape}__membrane.model=neo-hookean/k12/{rung}"]
            except KeyError:
                continue
            # pairs at the same pressure (a run may be incomplete), both converged, dp != 0
            dp, ia, ib = np.intersect1d(a["dp"][()], b["dp"][()], return_indices=True)
            ok = a["converged"][()][ia].astype(bool) & b["converged"][()][ib].astype(bool) & (dp != 0)
            dp, qa, qb, s = dp[ok], a["Q"][()][ia][ok], b["Q"][()][ib][ok], a["max_slope"][()][ia][ok]
            d = np.abs(qb / qa - 1)
            for p, si, di in zip(dp, s, d):
                print(f"  {rung:15s} {p / 1e3:5.1f} kPa  slope {si:.3f}  |dQ/Q| {di:.2e}")
            keep = (d > 1e-4) & (d < 0.2)
            s_all += list(s[keep])
            d_all += list(d[keep])
        if len(s_all) < 2:
            print("  too few points")
            continue
        p, logc = np.polyfit(np.log(s_all), np.log(d_all), 1)
        rms = np.sqrt(np.mean((np.log(d_all) - (logc + p * np.log(s_all))) ** 2))
        print(
            f"  fit |dQ/Q| = {np.exp(logc):.4g} s^{p:.3g} over {len(s_all)} points "
            f"(slopes {min(s_all):.2f}-{max(s_all):.2f}, rms {100 * rms:.0f} % in the log); "
            f"2 % at slope {(0.02 / np.exp(logc)) ** (1 / p):.3g}"
        )
