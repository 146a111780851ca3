"""mpc.report.Table: one table, three renderings (Markdown, CSV, terminal text)."""

import csv
import io
import math

import numpy as np
import pytest

from mpc import Constraints
from mpc.errors import MPCTypeError, MPCValueError
from mpc.experiments.comparison import ComparisonResult, ComparisonRow
from mpc.report import Column, Table, number


def _table():
    cols = (Column("controller"), Column("IAE mm·s", ".1f", csv_header="iae"),
            Column("settling s", number(".2f"), csv_header="settling_time"), Column("viol.", "d"))
    return Table(cols, [("PD", 163.7149, math.inf, 3), ("paper DMC", np.float64(106.44), math.nan, 0)])


def test_markdown_has_a_header_a_rule_and_one_formatted_line_per_row():
    assert _table().to_markdown().splitlines() == [
        "| controller | IAE mm·s | settling s | viol. |",
        "|---|---|---|---|",
        "| PD | 163.7 | ∞ | 3 |",
        "| paper DMC | 106.4 | n/a | 0 |",
    ]


def test_csv_uses_machine_names_and_full_precision_values():
    rows = list(csv.reader(io.StringIO(_table().to_csv_text())))
    assert rows[0] == ["controller", "iae", "settling_time", "viol."]
    assert rows[1] == ["PD", "163.7149", "inf", "3"]
    assert rows[2] == ["paper DMC", "106.44", "nan", "0"]      # numpy scalar written as a number
    assert float(rows[1][1]) == 163.7149


def test_csv_file_round_trips(tmp_path):
    path = _table().to_csv(tmp_path / "t.csv")
    assert path.read_bytes().decode("utf-8") == _table().to_csv_text()


def test_text_aligns_the_first_column_left_and_the_others_right():
    lines = _table().to_text().splitlines()
    assert lines[0].startswith("controller") and lines[1].startswith("----------")
    widths = [len(line) for line in lines]
    assert len(set(widths)) == 1                               # every line equally wide
    assert lines[2].startswith("PD ") and lines[2].endswith("3")
    assert lines[3].split() == ["paper", "DMC", "106.4", "n/a", "0"]


def test_number_formatter_words_for_nan_and_infinities():
    f = number(".1f")
    assert (f(1.25), f(math.nan), f(math.inf), f(-math.inf), f(3)) == ("1.2", "n/a", "∞", "-∞", "3.0")


def test_bad_tables_are_refused():
    with pytest.raises(MPCTypeError, match="columns"):
        Table([], [])
    with pytest.raises(MPCTypeError, match="columns"):
        Table(["name"], [])
    with pytest.raises(MPCValueError, match=r"rows\[1\] has 1 values for 2 columns"):
        Table([Column("a"), Column("b")], [(1, 2), (3,)])


def test_the_comparison_renders_markdown_csv_and_text_from_the_same_rows():
    rows = (ComparisonRow("PD", 163.71, 13884.4, 6.7312, 0.0, math.inf, 49.33, 0, 25, 0, 0.00213, 0.0031, 0),)
    res = ComparisonResult(rows, (), Constraints(), 93.1, 0, 15.0)
    md = res.to_markdown().splitlines()
    assert md[2] == "| PD | 163.7 | 13884 | 6.73 | n/a | 0 | 0.0 | inf | 49.3 | 0 | 25 | 0 | 0.002 | 0.003 | 0 |"
    head, line = list(csv.reader(io.StringIO(res.table().to_csv_text())))
    assert head[0] == "controller" and sorted(head[1:]) == sorted(f for f in ComparisonRow.__dataclass_fields__ if f != "name")
    assert line[:2] == ["PD", "163.71"]
    assert "0/25/0" in res.to_text() and "∞" in res.to_text()


# --------------------------------------------------------------------------- report folders (issue 31)

from mpc.report import MANIFEST, ReportFolder, writable_folder  # noqa: E402


def _publish(out, files, summary="summary.md"):
    with ReportFolder(out, summary) as stage:
        for name, text in files.items():
            (stage / name).write_text(text)


def test_a_report_is_published_whole_and_clears_the_files_only_the_previous_one_wrote(tmp_path):
    out = tmp_path / "report"
    _publish(out, {"summary.md": "one", "a.png": "a", "bench.png": "b"})
    (out / "notes.txt").write_text("the user's")
    _publish(out, {"summary.md": "two", "a.png": "a2"})
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "a.png", "notes.txt", "summary.md"]
    assert (out / "summary.md").read_text() == "two" and (out / "a.png").read_text() == "a2"
    assert (out / MANIFEST).read_text().split() == ["a.png", "summary.md"]


def test_a_report_that_fails_half_way_leaves_the_previous_one_untouched(tmp_path):
    out = tmp_path / "report"
    _publish(out, {"summary.md": "one", "a.png": "a"})
    with pytest.raises(RuntimeError, match="boom"):
        with ReportFolder(out, "summary.md") as stage:
            (stage / "a.png").write_text("half")
            raise RuntimeError("boom")
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "a.png", "summary.md"]   # no staging left
    assert (out / "a.png").read_text() == "a" and (out / "summary.md").read_text() == "one"
    with pytest.raises(MPCValueError, match="wrote no summary.md"):
        _publish(out, {"b.png": "b"})
    assert (out / "summary.md").read_text() == "one"


def test_an_unwritable_folder_is_refused_by_name(tmp_path, monkeypatch):
    import tempfile

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(OSError, match=r"^cannot write to output folder .*ro: Permission denied"):
        writable_folder(tmp_path / "ro")


def test_a_markdown_page_is_its_blocks_one_blank_line_apart(tmp_path):
    from mpc.report import heading, image, markdown, write_markdown

    table = Table([Column("n")], [(1,)]).to_markdown()
    # the hand-written form the command line used before (issue 27)
    expected = "# Title\n\n## Part\n\n" + table + "\n\n\n\n![runs](runs.png)\n"
    assert markdown(heading("Title"), heading("Part", 2), table, "", image("runs", "runs.png")) == expected
    assert write_markdown(tmp_path / "p.md", heading("Title"), "x").read_text(encoding="utf-8") == "# Title\n\nx\n"
    with pytest.raises(MPCValueError, match="level"):
        heading("x", 0)
    with pytest.raises(MPCTypeError, match=r"blocks\[1\]"):
        markdown("a", 3)


def test_the_position_command_figure_stacks_two_labelled_axes_sharing_time():
    from matplotlib.figure import Figure

    from mpc.report import position_command_axes

    fig = Figure(figsize=(8, 5))
    ax_y, ax_u = position_command_axes(fig, command_label="command u [V]")
    assert fig.axes == [ax_y, ax_u]
    assert (ax_y.get_ylabel(), ax_u.get_ylabel(), ax_u.get_xlabel()) == ("position [mm]", "command u [V]", "time [s]")
    assert ax_y.get_shared_x_axes().joined(ax_y, ax_u)
    assert ax_y.get_position().height == pytest.approx(2 * ax_u.get_position().height, rel=1e-6)


def test_a_given_figure_is_drawn_on_and_none_makes_a_new_one_of_the_asked_size():
    from matplotlib.figure import Figure

    from mpc.report import figure_or_new

    fig = Figure()
    assert figure_or_new(fig, (3, 2)) is fig
    new = figure_or_new(None, (3, 2))
    try:
        assert tuple(new.get_size_inches()) == (3.0, 2.0)
    finally:
        import matplotlib.pyplot as plt

        plt.close(new)
