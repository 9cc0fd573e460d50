"""The old name of :mod:`camcal.io.atomic` (the one atomic writer), kept importable."""

from camcal.io.atomic import STDOUT, atomic_write_bytes, atomic_write_text, is_stdout

__all__ = ["STDOUT", "atomic_write_bytes", "atomic_write_text", "is_stdout"]
