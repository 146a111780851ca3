"""Command line of the project: ``pneumatic-mpc`` (also ``python -m mpc``).

One module per subcommand group, each a thin wrapper over library functions (the library
never prints; these modules do), each adding its parser with ``add_parser(sub)``:

``demo`` (:mod:`.demo`)
    The main job: identify the default bench (paper §4), run PD, the paper's DMC
    (p = m = 20, λ = 80, eq 21), constrained DMC and NMPC on :func:`mpc.paper_reference`,
    print a metrics table and write a report folder (PNG figures, CSV data, ``summary.md``).
``identify`` (:mod:`.identify`)
    The identification alone (Figs 3-5): fit, order, figures and the step response as CSV.
``trials`` (:mod:`.trials`)
    The paper's twelve DMC trials ranked by IAE, with the best/worst plot (Figs 7-8).
``bench`` (:mod:`.bench`)
    The QP solver timing benchmark.
``codegen`` (:mod:`.codegen`)
    C code of a DMC / constrained DMC for a target (:mod:`mpc.codegen`).
``adapt`` (:mod:`.adapt`)
    Self-tuning DMC when payload and supply change.
``hil`` (:mod:`.hil`), ``opcua`` (:mod:`.opcua`)
    The bench and a controller over the UDP link and over OPC UA; what both share is in
    :mod:`.link_run`.
``sweep`` (:mod:`.sweep`)
    The twelve trials over a scatter of benches, on Dask.

Below them: :mod:`.options` (argument types on the library's checks, the shared report
options), :mod:`.progress` (the progress bars, the one place that draws them) and
:mod:`.common` (the default bench, the reference, the output folder); every report file is
written through :mod:`mpc.report`. :mod:`.app` assembles the parser and dispatches.

Exit codes: 0 on success, 2 for bad options or arguments rejected by the library
(``ValueError``/``TypeError``), 1 for any other failure.
"""

from __future__ import annotations

from .app import build_parser, main
from .common import PROG  # noqa: F401 (the module mpc/cli.py's names, kept)
from .options import MAX_DURATION, TS_RANGE  # noqa: F401

__all__ = ["main", "build_parser"]
