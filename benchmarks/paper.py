"""The paper's experiment (Tables I-II, Figs. 1-2): `antfleet bench paper`, whose code is
installed with the package (antfleet/paperbench/) so it runs without a source checkout.

    .venv/bin/python -m benchmarks.paper [--runs 50] [--out bench-paper]
"""

from __future__ import annotations

import sys

from antfleet.paperbench.run import main

if __name__ == "__main__":
    sys.exit(main())
