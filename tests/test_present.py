"""gesture_bridge_cli.present: the one way tools print tables, show progress and plot."""

from __future__ import annotations

import io
import sys

import pytest

from gesture_bridge_cli import present


def test_a_table_lines_up_its_columns_in_plain_ascii():
    lines = present.table(["gesture", "n", "rate"], [["UP", 10, "99.0%"], ["LEFT_LONG", 100, None]],
                          title="per gesture")
    assert lines[0] == "per gesture"
    head, rule, *rows = lines[1:]
    assert head.split() == ["gesture", "n", "rate"] and set(rule) <= {"-", " "}
    assert rows[1].split() == ["LEFT_LONG", "100", "-"]  # None prints as '-'
    assert all(line.isascii() for line in lines)
    # the figures are right-aligned: they end in the same column as their header
    assert len({len(r.rstrip()) for r in (head, *rows)}) == 1


def test_a_row_of_the_wrong_length_is_refused():
    with pytest.raises(ValueError, match="2 cells under 3 headers"):
        present.table(["a", "b", "c"], [[1, 2]])


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_is_silent_off_a_terminal_and_in_ci(monkeypatch):
    off = io.StringIO()
    assert list(present.progress(range(5), what="x", stream=off)) == [0, 1, 2, 3, 4]
    assert off.getvalue() == ""
    tty = _Tty()
    monkeypatch.setenv("CI", "1")
    assert list(present.progress(range(3), stream=tty)) == [0, 1, 2]
    assert tty.getvalue() == ""
    monkeypatch.delenv("CI")
    assert present.interactive(tty)
    assert list(present.progress(range(3), stream=tty, what="frames")) == [0, 1, 2]


def test_plots_are_pngs(tmp_path):
    pytest.importorskip("matplotlib", reason="the plots extra (matplotlib) is not installed")
    paths = [
        present.histogram(tmp_path / "h.png", [1.0, 2.0, 2.5, float("nan")], title="rtt",
                          xlabel="ms", goal=2.0),
        present.confusion(tmp_path / "c.png", ["UP", "idle"], ["UP", "none"],
                          {("UP", "UP"): 9, ("UP", "none"): 1, ("idle", "none"): 3},
                          title="body"),
        present.bars(tmp_path / "sub" / "b.png", ["m1", "m2"], [10.0, float("nan")],
                     title="error", ylabel="mm", goal=20.0),
    ]
    for path in paths:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", path


def test_without_matplotlib_a_plot_says_which_extra_to_install(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib fails
    with pytest.raises(present.PlotError, match=r"gesture-bridge\[plots\]"):
        present.bars(tmp_path / "b.png", ["a"], [1.0], title="t", ylabel="y")


def test_an_unwritable_plot_names_its_file(tmp_path):
    pytest.importorskip("matplotlib", reason="the plots extra (matplotlib) is not installed")
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(present.PlotError, match="cannot write the plot .*file/x.png"):
        present.bars(blocker / "x.png", ["a"], [1.0], title="t", ylabel="y")
