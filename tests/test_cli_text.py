"""camcal.cli._text: the plain output a pipe gets is what rich writes there, without rich."""

from __future__ import annotations

import io
import subprocess
import sys

import pytest

from camcal.cli._text import PlainConsole, Table, console, strip_markup

rich_console = pytest.importorskip("rich.console")
rich_markup = pytest.importorskip("rich.markup")

MARKUP = [
    "[bold]model opencv5[/], 13 of 13 views",
    "[yellow]warning:[/] left01.jpg: corner 3 dropped",
    "a \\[b] [k1] c",
    "two \\\\[bold]x[/bold] backslashes",
    "brackets kept: [0.5, 2], (x) [Z] [] [ not a tag",
    "chessboard:9x6:0.03 and C:\\path",
]


@pytest.mark.parametrize("text", MARKUP)
def test_markup_is_stripped_as_rich_renders_it(text):
    assert strip_markup(text) == rich_markup.render(text).plain


def _rich_lines(table: Table) -> str:
    buf = io.StringIO()
    rich_console.Console(file=buf, highlight=False, soft_wrap=True, width=200).print(table)
    return buf.getvalue()


def test_tables_are_laid_out_as_rich_lays_them_out():
    t = Table(title="worst corners", show_edge=False, header_style="bold")
    t.add_column("image")
    t.add_column("corner id", justify="right")
    t.add_column("residual px", justify="center")
    t.add_row("left01.jpg", "3", "0.4312")
    t.add_row("left12_long_name.jpg", "53", "1.2")
    t.add_row("x.png", "7")  # a missing cell
    assert "\n".join(t.lines()) + "\n" == _rich_lines(t)
    empty = Table(show_edge=False)
    empty.add_column("a")
    empty.add_column("bb", justify="right")
    assert "\n".join(empty.lines()) + "\n" == _rich_lines(empty)
    with pytest.raises(ValueError, match="justify"):
        t.add_column("bad", justify="middle")


def test_plain_console_writes_text_and_tables_and_hands_the_rest_to_rich():
    buf = io.StringIO()
    con = PlainConsole(buf)
    t = Table()
    t.add_column("k")
    t.add_row("v")
    con.print("[bold]a[/]", "b")
    con.print(t)
    con.print()
    con.print(rich_markup.render("[bold]rich text[/]"))  # not ours: rich renders it
    assert buf.getvalue() == "a b\n" + "\n".join(t.lines()) + "\n\nrich text\n"
    assert not con.is_terminal


def test_console_is_plain_off_a_terminal_and_rich_when_forced(monkeypatch):
    monkeypatch.delenv("FORCE_COLOR", raising=False)
    monkeypatch.delenv("TTY_COMPATIBLE", raising=False)
    made = []
    buf = io.StringIO()

    def factory():
        made.append(1)
        return rich_console.Console(file=buf, highlight=False, soft_wrap=True)

    con = console(buf, factory)
    assert isinstance(con, PlainConsole)
    con.print("[bold]text[/]")
    assert not made  # text and tables need no rich
    con.print(rich_markup.render("[bold]a[/]"))
    con.print(rich_markup.render("[bold]b[/]"))
    assert made == [1]  # anything else: the command's own rich console, made once
    assert buf.getvalue() == "text\na\nb\n"
    monkeypatch.setenv("FORCE_COLOR", "1")
    assert console(io.StringIO(), lambda: "rich") == "rich"


def test_a_calibration_into_a_pipe_never_imports_rich(tmp_path):
    code = (
        "import sys\n"
        "import numpy as np\n"
        "import camcal\n"
        "from camcal.cli import main\n"
        "from camcal.synth import board_points, observe, random_poses\n"
        "from camcal.detection import Detection, save_corners\n"
        "cam = camcal.Camera('opencv5', K=[[800, 0, 320], [0, 800, 240], [0, 0, 1]],\n"
        "                    dist=[-0.1, 0.01, 0, 0, 0], image_size=(640, 480))\n"
        "obj = board_points(9, 6, 0.03)\n"
        "poses = random_poses(cam, obj, 8, seed=1)\n"
        "uv = observe(cam, obj, poses, 0.2, seed=2)\n"
        "dets = [Detection(source=f'v{i}.png', image_size=(640, 480), ids=np.arange(54),\n"
        "                  pixels=u, object_points=obj, ok=True, target='chessboard:9x6:0.03')\n"
        "        for i, u in enumerate(uv)]\n"
        f"save_corners(dets, {str(tmp_path / 'c.json')!r})\n"
        f"code = main(['calibrate', '--corners', {str(tmp_path / 'c.json')!r}, '-o',\n"
        f"             {str(tmp_path / 'cam.yaml')!r}])\n"
        "print('EXIT', code, 'RICH', any(m == 'rich' or m.startswith('rich.')\n"
        "                               for m in sys.modules))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert "worst views" in r.stdout and "+- sigma classical" in r.stdout
    assert r.stdout.strip().endswith("EXIT 0 RICH False")
