"""Write the docs' page of measured results from the archived study files (`make docs` runs it).

    python scripts/measured_page.py [ARCHIVE] [-o docs/generated/measured.md]

Thin over `fsi_knot.report.measured.write_measured_page` (docs/architecture.md, "report"): a file
of ARCHIVE that is not there gives a line saying so on the page; one that cannot be read is a
one-line error on stderr, exit 2, and nothing is written.
"""

import argparse
import sys

from fsi_knot.core.errors import InputError
from fsi_knot.report.measured import write_measured_page

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("archive", nargs="?", default="archive", help="folder of the archived study files (default archive)")
ap.add_argument(
    "-o", "--output", default="docs/generated/measured.md", help="the page (default docs/generated/measured.md)"
)
a = ap.parse_args()
try:
    out = write_measured_page(a.archive, a.output)
except InputError as exc:
    print(f"measured_page: error: {exc}", file=sys.stderr)
    sys.exit(2)
print(f"wrote {out}")
