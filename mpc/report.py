"""The one report layer: a table of rows rendered as GitHub Markdown, CSV or terminal text.

Every table the project writes (the comparison, the paper's trials, the limits demo, the
solver benchmark, the command line's metrics and step-response files) is a :class:`Table`:
columns say how a value is shown, rows hold the values, and the three renderings share
them, so a column added once appears in all of them.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence, Union

from .errors import MPCTypeError, MPCValueError

__all__ = ["Column", "Table", "number"]

Format = Union[str, Callable[[Any], str]]


def number(spec: str, nan: str = "n/a", inf: str = "∞") -> Callable[[Any], str]:
    """A formatter that writes ``spec`` for finite numbers and words for NaN and ±inf.

    Parameters
    ----------
    spec : str
        :func:`format` specification for finite values, e.g. ``".2f"``.
    nan : str, optional
        Text for NaN. Default ``"n/a"``.
    inf : str, optional
        Text for ``+inf`` (``-inf`` gets a leading minus). Default ``"∞"``.
    """
    def fmt(value: Any) -> str:
        if isinstance(value, float) and math.isnan(value):
            return nan
        if isinstance(value, float) and math.isinf(value):
            return inf if value > 0 else "-" + inf
        return format(value, spec)
    return fmt


def _apply(fmt: Format | None, value: Any) -> str:
    if fmt is None:
        return str(value)
    if callable(fmt):
        return fmt(value)
    return format(value, fmt)


def _plain(value: Any) -> Any:
    """numpy scalars as Python scalars, so that CSV shows ``0.5``, not ``np.float64(0.5)``."""
    item = getattr(value, "item", None)
    return item() if callable(item) and getattr(value, "ndim", None) == 0 else value


@dataclass(frozen=True)
class Column:
    """How one column of a :class:`Table` is headed and shown.

    Parameters
    ----------
    header : str
        Column title (Markdown and terminal text).
    fmt : str or callable, optional
        Format of a value for Markdown and terminal text: a :func:`format` spec or a function
        of the value returning a string. Default ``str``.
    csv_header : str or None, optional
        Title in CSV files (machine-readable names such as ``iae``); default ``header``.
    csv_fmt : str or callable or None, optional
        Format in CSV files; ``None`` (default) writes the value at full precision.
    """

    header: str
    fmt: Format | None = None
    csv_header: str | None = None
    csv_fmt: Format | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.header, str):
            raise MPCTypeError(f"header must be a str, got {type(self.header).__name__}")


@dataclass(frozen=True)
class Table:
    """Rows of values under :class:`Column` headings, with three renderings.

    Parameters
    ----------
    columns : sequence of Column
        The columns, in order; at least one.
    rows : iterable of sequences
        One sequence of values per row, as many values as columns.

    Examples
    --------
    >>> t = Table([Column("name"), Column("IAE mm·s", ".1f", csv_header="iae")], [("PD", 163.72)])
    >>> print(t.to_markdown())
    | name | IAE mm·s |
    |---|---|
    | PD | 163.7 |
    """

    columns: tuple[Column, ...]
    rows: tuple[tuple[Any, ...], ...]

    def __init__(self, columns: Sequence[Column], rows: Iterable[Sequence[Any]]) -> None:
        cols = tuple(columns)
        if not cols or not all(isinstance(c, Column) for c in cols):
            raise MPCTypeError("columns must be a non-empty sequence of Column")
        body = tuple(tuple(r) for r in rows)
        for i, r in enumerate(body):
            if len(r) != len(cols):
                raise MPCValueError(f"rows[{i}] has {len(r)} values for {len(cols)} columns")
        object.__setattr__(self, "columns", cols)
        object.__setattr__(self, "rows", body)

    def cells(self) -> list[list[str]]:
        """The formatted values (Markdown and terminal text), one list per row."""
        return [[_apply(c.fmt, v) for c, v in zip(self.columns, r)] for r in self.rows]

    def to_markdown(self) -> str:
        """The table as GitHub Markdown (header, ``|---|`` rule, one line per row)."""
        lines = ["| " + " | ".join(c.header for c in self.columns) + " |",
                 "|" + "---|" * len(self.columns)]
        lines += ["| " + " | ".join(row) + " |" for row in self.cells()]
        return "\n".join(lines)

    def to_text(self, gap: int = 2) -> str:
        """The table aligned for a terminal: first column left, the others right, a dashed rule.

        Parameters
        ----------
        gap : int, optional
            Spaces between columns. Default 2.
        """
        grid = [[c.header for c in self.columns]] + self.cells()
        widths = [max(len(row[i]) for row in grid) for i in range(len(self.columns))]
        sep = " " * gap

        def line(row: Sequence[str]) -> str:
            return sep.join(c.ljust(widths[i]) if i == 0 else c.rjust(widths[i]) for i, c in enumerate(row))

        out = [line(grid[0]), sep.join("-" * w for w in widths)]
        out += [line(r) for r in grid[1:]]
        return "\n".join(out)

    def to_csv_text(self) -> str:
        """The table as CSV text (``csv_header`` names, values at full precision unless
        ``csv_fmt`` says otherwise)."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\r\n")
        w.writerow([c.csv_header or c.header for c in self.columns])
        for r in self.rows:
            w.writerow([_plain(v) if c.csv_fmt is None else _apply(c.csv_fmt, v)
                        for c, v in zip(self.columns, r)])
        return buf.getvalue()

    def to_csv(self, path: str | Path) -> Path:
        """Write :meth:`to_csv_text` to ``path`` (overwritten) and return it as a Path.

        Parameters
        ----------
        path : str or pathlib.Path
            Destination file.
        """
        path = Path(path)
        with path.open("w", newline="", encoding="utf-8") as fh:
            fh.write(self.to_csv_text())
        return path
