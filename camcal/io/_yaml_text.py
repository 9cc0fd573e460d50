"""YAML text of a camera file's mapping without importing PyYAML, for the mappings camcal
writes, or None where the value needs more of YAML than this covers.

Importing PyYAML costs about 10 ms (its reader compiles a large Unicode pattern when imported,
whether or not anything is read), a twentieth of a whole ``camcal calibrate`` on 13 images. Its
emitter is only needed for what camcal's files rarely hold, so :func:`camcal.io._common.
dump_yaml` writes here first and hands anything else to PyYAML.

The text is the one PyYAML writes with camcal's representers (LibYAML's emitter where PyYAML
has it: block mappings indented by 2, lists of scalars in flow style, lists holding lists as
indentless block sequences, floats by :func:`~camcal.io._common.yaml_float`, no wrapping) for
every mapping this accepts; ``tests/test_io_fuzz.py`` checks that on random mappings. A string
is written plain where YAML's grammar allows it and it cannot be read as another type (it
starts with none of the characters that begin YAML's numbers, dates, null, merge and value
keys, and is no boolean or null word), and single-quoted where the grammar forbids plain text
or it is such a word; two digit-led patterns camcal writes are known (a version ``0.1.0``,
plain; its UTC date stamp, quoted). Anything else returns None: other digit-led strings, line
breaks, tabs, control and non-BMP characters, empty or long keys, a mapping inside a list,
lists three deep, types other than None, bool, int, the given floats, str, dict and the given
lists.
"""

from __future__ import annotations

import functools
import re

# YAML 1.1 words that a plain scalar would read as a boolean or null (PyYAML's resolver)
_WORDS = frozenset(
    w for base in ("yes", "no", "true", "false", "on", "off", "null")
    for w in (base, base.capitalize(), base.upper())
)
# Single-line text that PyYAML writes plain or in single quotes: printable ASCII, or the
# printable Unicode of the BMP it writes as is (allow_unicode; LibYAML escapes the rest); no
# line breaks (NEL, LS, PS), tabs or BOM. Compiled on first non-ASCII text: a class this wide
# takes 2 ms to compile, as long as the rest of this module's import.
_BMP_PRINTABLE = "[\x20-\x7e\xa0-\u2027\u202a-\ud7ff\ue000-\ufefe\uff00-\ufffd]+"


@functools.cache
def _bmp_printable() -> re.Pattern:
    return re.compile(_BMP_PRINTABLE)


def _printable(v: str) -> bool:
    if v.isascii():
        return v.isprintable()  # for ASCII exactly 0x20-0x7e
    return _bmp_printable().fullmatch(v) is not None


# Where a plain scalar may not be written (so PyYAML quotes it): a leading indicator, ": " or
# " #", a trailing ":", leading or trailing space; in a flow list also any of ",?[]{}:".
_NOT_PLAIN_BLOCK = re.compile(r"""[#,\[\]{}&*!|>'"%@` ]|[?:-](?: |$)|.*(?:: | #|:$| $)""")
_NOT_PLAIN_FLOW = re.compile(r""".*[,?\[\]{}:]""")
# Plain text that YAML reads as a string for certain: none of its implicit types (numbers,
# dates, null, merge and value keys) starts with anything but one of "-+.0123456789~<=".
_STRING_START = re.compile(r"[^-+.0-9~<=]")
# Two patterns that start with a digit and whose type is known: a version (two dots or more,
# so no number: a string, written plain) and camcal's UTC date stamp (a YAML timestamp, so
# PyYAML quotes it to keep it a string).
_VERSION = re.compile(r"[0-9]+(?:\.[0-9]+){2,}")
_STAMP = re.compile(r"[0-9]{4}-[0-9]{2}-[0-9]{2}T[0-9]{2}:[0-9]{2}:[0-9]{2}Z")


class _Unsupported(Exception):
    pass


class _Kinds:
    def __init__(self, float_text, floats: tuple, lists: tuple):
        self.float_text, self.floats, self.lists = float_text, floats, lists


def dump(mapping: dict, float_text, floats: tuple[type, ...], lists: tuple[type, ...]
         ) -> str | None:
    """The YAML text of ``mapping``, or None when it holds what this module does not write.

    ``float_text(x)`` gives the text of a value of a type in ``floats`` (and raises on one
    that cannot be written); ``lists`` are the list types (``list`` and its subclasses that
    the caller's representers write as lists).
    """
    if type(mapping) is not dict:
        return None
    if not mapping:
        return "{}\n"
    out: list[str] = []
    try:
        _mapping(mapping, "", out, _Kinds(float_text, floats, lists))
    except _Unsupported:
        return None
    return "".join(out)


def _key(k) -> str:
    if type(k) is not str or not k or len(k) > 128:  # PyYAML writes those as "? key"
        raise _Unsupported
    return _string(k, False)


def _string(v: str, flow: bool) -> str:
    """``v`` as PyYAML writes it, plain or single-quoted; _Unsupported where that is not
    certain without its resolver, or needs double quotes."""
    if not v:
        return "''"
    if not _printable(v):
        raise _Unsupported
    quoted = "'" + v.replace("'", "''") + "'"
    if v in _WORDS or _NOT_PLAIN_BLOCK.match(v) or (flow and _NOT_PLAIN_FLOW.match(v)):
        return quoted
    if _STRING_START.match(v) or _VERSION.fullmatch(v):
        return v
    if _STAMP.fullmatch(v):
        return quoted
    raise _Unsupported


def _scalar(v, flow: bool, kinds: _Kinds) -> str:
    t = type(v)
    if v is None:
        return "null"
    if t is bool:
        return "true" if v else "false"
    if t is int:
        return str(v)
    if t in kinds.floats:
        return kinds.float_text(v)
    if t is str:
        return _string(v, flow)
    raise _Unsupported


def _is_scalar(v) -> bool:
    return not isinstance(v, dict | list)


def _flow(seq: list, kinds: _Kinds) -> str:
    if type(seq) not in kinds.lists:
        raise _Unsupported
    return "[" + ", ".join(_scalar(v, True, kinds) for v in seq) + "]"


def _mapping(d: dict, indent: str, out: list, kinds: _Kinds) -> None:
    for k, v in d.items():
        key = _key(k)
        if isinstance(v, dict):
            if type(v) is not dict:
                raise _Unsupported
            if not v:
                out.append(f"{indent}{key}: {{}}\n")
            else:
                out.append(f"{indent}{key}:\n")
                _mapping(v, indent + "  ", out, kinds)
        elif isinstance(v, list):
            if type(v) not in kinds.lists:
                raise _Unsupported
            if all(_is_scalar(x) for x in v):  # also the empty list: []
                out.append(f"{indent}{key}: {_flow(v, kinds)}\n")
            else:
                out.append(f"{indent}{key}:\n")
                for item in v:  # an indentless block sequence
                    if isinstance(item, list) and all(_is_scalar(x) for x in item):
                        out.append(f"{indent}- {_flow(item, kinds)}\n")
                    elif _is_scalar(item):
                        out.append(f"{indent}- {_scalar(item, False, kinds)}\n")
                    else:
                        raise _Unsupported
        else:
            out.append(f"{indent}{key}: {_scalar(v, False, kinds)}\n")
