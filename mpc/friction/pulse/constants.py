"""The pulse stage's fixed constants, each named once (docs/pulse.md says where each comes
from and ``benchmarks/precision.py`` measures the figures behind them)."""

from __future__ import annotations

#: Prior jump at the threshold under a tight slew limit (mm): the smallest jump the bench's
#: slew limit lets a pulse make (``benchmarks/precision.py --jump-map``).
SLEW_JUMP0 = 0.15

#: Prior slope of the jump map under a tight slew limit (mm/V), above the threshold.
SLEW_SLOPE0 = 6.5

#: Highest preload (fraction of the band's estimated half-width) the stage raises to when the
#: slew limit caps its pulses below the breakaway level: held, it must not move the piston
#: (``tests/mpc/test_pulse.py`` checks it on the bench).
PRELOAD_MAX = 0.95

#: Observations of a jump map that count as local: within this distance of the position (mm,
#: about the width of the bench's friction bumps).
LOCAL_MM = 20.0

#: Observations a jump map keeps (the most recent).
MEMORY = 12

#: Misses ``|jump − expected|`` the landing precision is the median of (the most recent
#: breakaways planned from a local map).
PRECISION_MEMORY = 3

#: Excesses closer than this count as the same (V): a bracket of the threshold this narrow is
#: resolved, and two breakaways this close give no slope.
RESOLVED = 0.01

#: A plan stays at least this far above the largest failed excess (V): half the resolution.
ABOVE_FAILURE = 0.5 * RESOLVED

#: The threshold search doubles its step per failure in a row at most this many times.
MAX_DOUBLINGS = 5

#: The stage hands back to the controller when the error exceeds this multiple of ``capture``.
RELEASE = 1.5

#: A crossing on purpose lands with the other side's jump only up to this fraction of ``capture``.
CROSSING_REACH = 0.25

#: Drop of a side's preload (fraction of the band) when the preload itself broke away.
PRELOAD_STEP = 0.05

#: A pulse fires towards a stroke limit only when this multiple of its expected jump fits.
STROKE_SAFETY = 2.0

#: The slew limit is tight when the brake (from the band's edge to ``−brake·w``) takes more
#: samples than this.
BRAKE_SAMPLES = 2.0

#: A displacement above this (mm) counts as a breakaway when the caller gives no ``rest_mm``
#: (the compensation's default sample-to-sample rest threshold).
REST_MM = 0.002
