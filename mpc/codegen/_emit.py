"""C text of the controller's constants: doubles that round-trip exactly, ``±INFINITY``
for absent limits, and ``#define`` lines (no logic of the controller)."""

from __future__ import annotations

import math
from typing import Iterable, Sequence

import numpy as np

__all__ = ["c_double", "c_array", "c_int_array", "c_defines"]


def c_double(v: float) -> str:
    """A C literal of ``v`` that reads back as the same double (``repr`` is shortest exact)."""
    v = float(v)
    if math.isnan(v):
        raise ValueError("NaN has no place in the controller's constants")
    if math.isinf(v):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    return repr(v)


def c_array(name: str, values: Iterable[float], size: str) -> str:
    """``const double name[size] = {...};``, eight numbers a line."""
    vals = [c_double(v) for v in np.asarray(list(values), dtype=float).ravel()] or ["0.0"]
    lines = [", ".join(vals[i:i + 8]) for i in range(0, len(vals), 8)]
    return f"const double {name}[{size}] = {{\n    " + ",\n    ".join(lines) + "\n};\n"


def c_int_array(name: str, values: Sequence[int], size: str) -> str:
    """``const int name[size] = {...};`` (``{0}`` when empty: C has no empty arrays)."""
    vals = [str(int(v)) for v in values] or ["0"]
    return f"const int {name}[{size}] = {{{', '.join(vals)}}};\n"


def c_defines(defines: dict[str, object]) -> str:
    """``#define`` lines; floats as exact literals, bools as 0/1."""
    out = []
    for k, v in defines.items():
        if isinstance(v, bool):
            text = str(int(v))
        elif isinstance(v, float):
            text = c_double(v)
        else:
            text = str(v)
        out.append(f"#define {k} {text}")
    return "\n".join(out) + "\n"
