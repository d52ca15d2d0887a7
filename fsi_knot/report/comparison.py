"""The paper's quoted values beside the predictions of stored comparison files, as Markdown: the
table of `make experiments` (``scripts/experiments.py``) and of the docs' measured page.

One line per quoted value (`fsi_knot.results.comparison.joined_table`): the measured value
(labelled *inferred* where the paper does not print it, with its spread where the paper gives
one), each file's prediction with the stated constants and with the fitted one (its rung in the
header, every cell with its estimated numerical error), the paper's reduced model (from the
first file); then, per column, the printed measured values predicted within 30 % and the rungs
the column holds, and each file's fitted constant.
"""

from __future__ import annotations

import math
from pathlib import Path

from ..analysis.compare import CONSTANTS
from ..core.units import convert
from ..results.comparison import joined_table, read_comparison


def joined(paths) -> tuple[dict, list[dict]]:
    """(`joined_table` of the files ``paths``, the first one's reduced model last; the files as
    `read_comparison` reads them). A file whose run is not done says ``[partial]`` in its titles."""
    files = [read_comparison(p) for p in paths]
    columns = []
    for path, comp in zip(paths, files):
        ta = comp["table_attrs"]
        status = comp["attrs"].get("status", "")
        for name in ("stated", "fitted"):
            title = ta.get(name, {}).get("title", f"{Path(path).name}: {name}")
            columns.append((title + (" [partial]" if status != "done" else ""), comp, name))
    columns.append(("reduced model (paper constants)", files[0], "reduced"))
    return joined_table(columns), files


def cell(v, err=None) -> str:
    """A table cell: 3 significant digits, ``± err`` where known and positive; – for none."""
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        if not math.isfinite(v):
            return "nan"
        e = f" ± {err:.2g}" if isinstance(err, (int, float)) and math.isfinite(err) and err > 0 else ""
        return f"{v:.3g}{e}"
    return str(v)


def fitted_text(comp) -> str:
    """One line: the constant a comparison file fitted, in its unit, with its uncertainties."""
    cal = comp["attrs"].get("calibration") or {}
    if not cal:
        return "no calibration stored"
    if not cal.get("converged"):
        return f"calibration failed: {cal.get('message', '')}"
    unit = CONSTANTS[cal.get("constant", "E")][1]
    scale = convert(1.0, unit)
    return (
        f"{cal.get('constant')} fitted to {cal.get('target')} "
        f"(measured {cal.get('measured')} ± {cal.get('precision')}): "
        f"{cal['value'] * scale:.4g} ± {cal['sigma'] * scale:.2g} {unit} from the printed precision "
        f"(± {(cal.get('sigma_numerical') or math.nan) * scale:.2g} {unit} from the numerical error), "
        f"stated {cal['stated'] * scale:.4g} {unit}, on {cal.get('rung')}"
    )


def markdown(table: dict, files, names) -> str:
    """The Markdown table of a `joined` ``table``, its counts and the fitted constants of
    ``files`` (shown by ``names``)."""
    lines = ["| quantity | knots | unit | measured | " + " | ".join(c["title"] for c in table["columns"]) + " |"]
    lines.append("|" + "---|" * (4 + len(table["columns"])))
    for r in table["rows"]:
        meas = cell(r["measured"]) + (" (inferred)" if r["inferred"] else "")
        if isinstance(r.get("spread"), (int, float)):
            meas += f" ± {r['spread']:.2g}"
        cells = []
        for c in r["cells"]:
            if c is None:
                cells.append("–")
                continue
            t = cell(c["predicted"], c["error"])
            role = c["role"]
            t += " (target)" if role == "calibration target" else (" (rig input)" if role == "rig input" else "")
            cells.append(t)
        q = r["quantity"] + (f" [{r['fit']}]" if r["fit"] and r["fit"] != "initial slope" else "")
        lines.append(f"| {q} | {' '.join(r['knots'])} | {r['unit']} | {meas} | " + " | ".join(cells) + " |")
    lines.append("")
    for c in table["columns"]:
        mixed = " (MIXED RUNGS)" if c["mixed_rungs"] else ""
        lines.append(
            f"- {c['title']}: {c['agree']} of {c['compared']} printed measured values within 30 %; "
            f"rungs {', '.join(c['rungs'])}{mixed}"
        )
    for name, comp in zip(names, files):
        lines.append(f"- {name}: {fitted_text(comp)}")
    return "\n".join(lines)
