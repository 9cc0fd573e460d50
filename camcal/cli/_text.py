"""The command line's tables and messages, as plain text where the output is no terminal.

On a terminal rich draws them (colour, bold headers, progress bars). Into a pipe or a file
rich would write plain text anyway - no colour, no bars - but importing and running it costs a
command about 30 ms, a tenth of a calibration from a dozen images. So :func:`console` gives a
:class:`PlainConsole` there, which writes what rich writes for camcal's output: its markup
tags removed (``[bold]...[/]``, rich's own syntax and escapes), tables in rich's layout (the
heavy header rule, ``show_edge=False``), lines never wrapped (camcal's consoles ask rich for
``soft_wrap``; a table is not narrowed to 80 columns either, which only helps a reader of a
file). :class:`Table` is the one table type the commands build; on a rich console it becomes a
``rich.table.Table`` (the ``__rich__`` protocol).

``FORCE_COLOR`` (or ``TTY_COMPATIBLE=1``) asks for rich everywhere, as rich itself honours it.
"""

from __future__ import annotations

import os
import re
from typing import IO

__all__ = ["Table", "PlainConsole", "console", "strip_markup"]

# rich.markup's tag syntax: optional backslashes, then [tag] where tag starts with a lowercase
# letter, '#', '/' or '@'
_TAG = re.compile(r"(\\*)\[([a-z#/@][^[]*?)]")


def strip_markup(text: str) -> str:
    """The text rich shows for console markup ``text``: tags removed, ``\\[`` kept as ``[``
    (and each pair of backslashes before a tag as one backslash), as ``rich.markup`` parses."""

    def one(m: re.Match) -> str:
        pairs, escaped = divmod(len(m.group(1)), 2)
        return "\\" * pairs + (m.group(0)[len(m.group(1)):] if escaped else "")

    return _TAG.sub(one, text)


class Table:
    """A table of text cells: ``add_column(header, justify=)``, ``add_row(*cells)``.

    Parameters
    ----------
    title : str, optional
        A line above the table.
    show_edge, header_style
        As ``rich.table.Table`` (the plain layout is always without the outer edge).
    """

    def __init__(self, title: str | None = None, show_edge: bool = False,
                 header_style: str = "bold"):
        self.title = title
        self.show_edge = show_edge
        self.header_style = header_style
        self.columns: list[tuple[str, str]] = []
        self.rows: list[list[str]] = []

    def add_column(self, header: str, justify: str = "left") -> None:
        if justify not in ("left", "right", "center"):
            raise ValueError(f"justify must be left, right or center, got {justify!r}")
        self.columns.append((header, justify))

    def add_row(self, *cells) -> None:
        row = ["" if c is None else str(c) for c in cells]
        self.rows.append(row + [""] * (len(self.columns) - len(row)))

    def __rich__(self):
        from rich.table import Table as RichTable

        t = RichTable(title=self.title, show_edge=self.show_edge,
                      header_style=self.header_style)
        for header, justify in self.columns:
            t.add_column(header, justify=justify)
        for row in self.rows:
            t.add_row(*row)
        return t

    def lines(self) -> list[str]:
        """The table as rich lays it out with ``show_edge=False`` (heavy header rule)."""
        heads = [strip_markup(h) for h, _ in self.columns]
        rows = [[strip_markup(c) for c in r] for r in self.rows]
        widths = [max([len(h)] + [len(r[k]) for r in rows]) for k, h in enumerate(heads)]

        def cell(text: str, k: int) -> str:
            w, how = widths[k], self.columns[k][1]
            if how == "right":
                text = text.rjust(w)
            elif how == "center":
                left = (w - len(text)) // 2
                text = " " * left + text + " " * (w - len(text) - left)
            else:
                text = text.ljust(w)
            return f" {text} "

        out = [self.title] if self.title else []
        if not self.columns:
            return out
        out.append("┃".join(cell(h, k) for k, h in enumerate(heads)))
        out.append("╇".join("━" * (w + 2) for w in widths))
        out += ["│".join(cell(c, k) for k, c in enumerate(r)) for r in rows]
        return out


class PlainConsole:
    """What camcal's commands use of ``rich.console.Console``, writing plain text to a stream
    that is no terminal: ``print(*objects, sep=" ", end="\\n")`` of markup strings and
    :class:`Table` objects (anything else goes through rich), ``is_terminal``, ``file``."""

    is_terminal = False

    def __init__(self, file: IO[str], rich_console=None):
        self.file = file
        self._rich_console = rich_console  # made on first need, for other objects

    def print(self, *objects, sep: str = " ", end: str = "\n", **_rich_options) -> None:
        if any(not isinstance(o, str | Table) for o in objects):
            self._rich().print(*objects, sep=sep, end=end, **_rich_options)
            return
        parts = ["\n".join(o.lines()) if isinstance(o, Table) else strip_markup(o)
                 for o in objects]
        self.file.write(sep.join(parts) + end)
        self.file.flush()

    def _rich(self):
        if callable(self._rich_console):
            self._rich_console = self._rich_console()
        if self._rich_console is None:
            from rich.console import Console

            self._rich_console = Console(file=self.file, highlight=False, soft_wrap=True)
        return self._rich_console


def _wants_rich(stream) -> bool:
    if os.environ.get("FORCE_COLOR") or os.environ.get("TTY_COMPATIBLE") == "1":
        return True
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # a closed or unusual stream
        return False


def console(stream, rich_console):
    """A :class:`PlainConsole` on ``stream`` when it is no terminal, else ``rich_console()``
    (which the plain console also calls, once, for anything that is no text or table)."""
    return rich_console() if _wants_rich(stream) else PlainConsole(stream, rich_console)
