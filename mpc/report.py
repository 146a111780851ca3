"""The one report layer: a table of rows rendered as GitHub Markdown, CSV or terminal text,
and the report folder that holds them.

Every table the project writes (the comparison, the paper's trials, the limits demo, the
solver benchmark, the command line's metrics and step-response files) is a :class:`Table`:
columns say how a value is shown, rows hold the values, and the three renderings share
them, so a column added once appears in all of them.

Every report folder is written through :class:`ReportFolder`: the files go to a staging
folder inside it and are published together at the end, the summary last, so that a report
that failed half-way never looks complete; files the previous report listed (its manifest,
:data:`MANIFEST`) that the new one does not write are removed, so no stale figure is left
beside a new report. Files the reports did not write are never touched.
"""

from __future__ import annotations

import csv
import io
import math
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Callable, Iterable, Sequence, Union

from .errors import MPCTypeError, MPCValueError

__all__ = ["Column", "Table", "number", "ReportFolder", "MANIFEST", "writable_folder", "heading", "image", "markdown",
           "write_markdown", "position_command_axes", "figure_or_new"]

#: Name of the file, in a report folder, that lists the files of the report published there.
MANIFEST = ".report-files"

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


def heading(text: str, level: int = 1) -> str:
    """A Markdown heading: ``level`` hashes, then ``text``.

    Parameters
    ----------
    text : str
        The title.
    level : int, optional
        1 for the page's title, 2 for a section, ... Default 1.
    """
    if isinstance(level, bool) or not isinstance(level, int) or not 1 <= level <= 6:
        raise MPCValueError(f"level must be an integer in [1, 6], got {level!r}")
    return "#" * level + " " + text


def image(caption: str, file: str) -> str:
    """A Markdown image: ``![caption](file)``, ``file`` relative to the page.

    Parameters
    ----------
    caption : str
        The alternative text.
    file : str
        The image's path, relative to the page.
    """
    return f"![{caption}]({file})"


def markdown(*blocks: str) -> str:
    """A Markdown page: ``blocks`` (headings, tables, paragraphs, images) separated by one
    blank line, ending with a newline.

    Parameters
    ----------
    *blocks : str
        The page's blocks, in order; an empty block leaves an empty paragraph.

    Examples
    --------
    >>> print(markdown(heading("Runs"), Table([Column("n")], [(1,)]).to_markdown(), image("runs", "runs.png")))
    # Runs
    <BLANKLINE>
    | n |
    |---|
    | 1 |
    <BLANKLINE>
    ![runs](runs.png)
    <BLANKLINE>
    """
    for i, block in enumerate(blocks):
        if not isinstance(block, str):
            raise MPCTypeError(f"blocks[{i}] must be a str, got {type(block).__name__}")
    return "\n\n".join(blocks) + "\n"


def write_markdown(path: str | Path, *blocks: str) -> Path:
    """Write :func:`markdown` of ``blocks`` to ``path`` (UTF-8, overwritten) and return it.

    Parameters
    ----------
    path : str or pathlib.Path
        Destination file (in a report folder's staging folder).
    *blocks : str
        The page's blocks.
    """
    path = Path(path)
    path.write_text(markdown(*blocks), encoding="utf-8")
    return path


def figure_or_new(fig: Any, figsize: tuple[float, float]) -> Any:
    """``fig``, or a new pyplot figure of ``figsize`` when it is None (a notebook shows it).

    The one place the results' ``plot`` methods reach pyplot: it is imported on the first
    new figure only, so that importing the library does not load matplotlib.

    Parameters
    ----------
    fig : matplotlib.figure.Figure or None
        The figure to draw on, or None.
    figsize : (float, float)
        Width and height in inches of a new figure.
    """
    if fig is not None:
        return fig
    import matplotlib.pyplot as plt  # on the first new figure only (docstring)

    return plt.figure(figsize=figsize)


def position_command_axes(fig: Any, command_label: str = "command [V]") -> tuple[Any, Any]:
    """The project's two-row figure of a closed loop: position above command, time shared.

    Two stacked axes on ``fig``, the position [mm] two thirds of the height above the
    command, sharing the time axis [s], labelled; the caller draws the lines, the legend and
    the title.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        An empty figure to draw on.
    command_label : str, optional
        Label of the command axis. Default ``"command [V]"``.

    Returns
    -------
    (matplotlib.axes.Axes, matplotlib.axes.Axes)
        The position axes and the command axes.
    """
    ax_y, ax_u = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    ax_y.set_ylabel("position [mm]")
    ax_u.set_ylabel(command_label)
    ax_u.set_xlabel("time [s]")
    return ax_y, ax_u


def writable_folder(path: str | Path) -> Path:
    """Create ``path`` (and its parents) if missing and check that files can be written in
    it, before any work.

    Parameters
    ----------
    path : str or pathlib.Path
        The folder.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    OSError
        The folder cannot be created or written to; the message names it.
    """
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OSError(f"cannot create output folder {out}: {exc.strerror or exc}") from exc
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-test-", dir=out)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OSError(f"cannot write to output folder {out}: {exc.strerror or exc}") from exc
    return out


class ReportFolder:
    """Stage the files of one report and publish them together (module docstring).

    Use as a context manager: it yields the staging folder to write the report's files
    into (flat, by name); leaving the block normally publishes them into ``out``, the
    ``summary`` last, and an exception discards them and leaves ``out`` as it was.

    Parameters
    ----------
    out : str or pathlib.Path
        The report folder, created if missing.
    summary : str
        Name of the file that makes the report complete (e.g. ``"summary.md"``); it is
        removed first and published last.

    Attributes
    ----------
    out : pathlib.Path
        The report folder.
    published : tuple of pathlib.Path
        The files published (after the block).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> root = pathlib.Path(tempfile.mkdtemp())
    >>> with ReportFolder(root, "summary.md") as stage:
    ...     _ = (stage / "summary.md").write_text("done")
    >>> sorted(p.name for p in root.iterdir())
    ['.report-files', 'summary.md']
    """

    def __init__(self, out: str | Path, summary: str) -> None:
        if not isinstance(summary, str) or not summary or Path(summary).name != summary:
            raise MPCValueError(f"summary must be a file name, got {summary!r}")
        self.out = Path(out)
        self.summary = summary
        self.published: tuple[Path, ...] = ()
        self._stage: Path | None = None

    def __enter__(self) -> Path:
        writable_folder(self.out)
        self._stage = Path(tempfile.mkdtemp(prefix=".staging-", dir=self.out))
        return self._stage

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        stage, self._stage = self._stage, None
        if stage is None:
            return
        try:
            if exc_type is None:
                self._publish(stage)
        finally:
            shutil.rmtree(stage, ignore_errors=True)

    def final(self, path: str | Path) -> Path:
        """Where a file written into the staging folder is published.

        Parameters
        ----------
        path : str or pathlib.Path
            A file of the staging folder (or its name).

        Returns
        -------
        pathlib.Path
        """
        return self.out / Path(path).name

    def _previous(self) -> set[str]:
        try:
            text = (self.out / MANIFEST).read_text(encoding="utf-8")
        except OSError:
            return set()
        return {name for name in text.splitlines() if name and Path(name).name == name}

    def _publish(self, stage: Path) -> None:
        names = sorted(p.name for p in stage.iterdir() if p.is_file())
        if self.summary not in names:
            raise MPCValueError(f"the report wrote no {self.summary}: nothing published to {self.out}")
        (self.out / self.summary).unlink(missing_ok=True)        # from here on the old report is incomplete
        for stale in sorted(self._previous() - set(names)):
            (self.out / stale).unlink(missing_ok=True)
        for name in names:
            if name != self.summary:
                os.replace(stage / name, self.out / name)
        manifest = stage / MANIFEST
        manifest.write_text("".join(f"{n}\n" for n in names), encoding="utf-8")
        os.replace(manifest, self.out / MANIFEST)
        os.replace(stage / self.summary, self.out / self.summary)
        self.published = tuple(self.out / n for n in names)
