"""``python -m camcal.cli``: the same as the ``camcal`` command."""

from camcal.cli import entry

entry()
