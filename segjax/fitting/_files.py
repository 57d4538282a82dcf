"""Reading the two files of an observation set, line by line, with errors that say where.

``_parse_csv`` reads the two-column CSV that WebPlotDigitizer exports (no header; comma,
semicolon, tab or spaces; blank lines skipped) and keeps each row's line number;
``_read_sidecar`` reads the JSON sidecar and finds the line of a key. Every problem is a
:class:`DataFormatError` whose message reads ``file, line N: problem``.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from .._units import UnitError, parse_number

SIDECAR_KEYS = {"kind", "conditions", "sweep", "x_unit", "value_unit", "value", "uncertainty",
                "species", "c0", "synthetic", "source", "note", "generator"}


class DataFormatError(ValueError):
    """A problem in an observation file; the message reads ``file, line N: problem``."""

    def __init__(self, path, line, problem):
        self.path, self.line, self.problem = str(path), line, problem
        super().__init__(f"{path}, line {line}: {problem}")


_LINE_BREAK = re.compile(r"\r\n|\r|\n")


def text_lines(text: str) -> list[str]:
    """The lines of ``text`` as an editor numbers them: broken at \\n, \\r\\n and \\r only
    (``str.splitlines`` also breaks at '\\x1c'–'\\x1e', '\\x85', '\\u2028', which would put the
    rest of a data row on a line of its own and every later line number off by one)."""
    lines = _LINE_BREAK.split(text)
    return lines[:-1] if lines and lines[-1] == "" else lines


def line_at(text: str, position: int) -> int:
    """The line of :func:`text_lines` that holds ``text[position]``."""
    return len(_LINE_BREAK.findall(text, 0, position)) + 1


def line_of(text: str, token: str) -> int:
    """First line of ``text`` that holds ``"token"`` (1 if none: the problem is the file)."""
    needle = f'"{token}"'
    for number, line in enumerate(text_lines(text), start=1):
        if needle in line:
            return number
    return 1


STRING_KEYS = ("kind", "sweep", "x_unit", "value_unit", "species", "source", "note")
"""Sidecar keys whose value must be a JSON string."""


def not_regular(path: Path) -> str:
    """The problem of an observation file that is there but not a regular file."""
    kind = "a folder" if path.is_dir() else "a named pipe, a device or a socket"
    return (f"not a regular file ({kind}): observation files are regular files; remove it "
            "or rename it (a pipe would be waited on forever)")


def read_text(path: Path, what: str, encoding="utf-8") -> str:
    """The text of ``path``; unreadable or non-UTF-8 bytes are an error at their line, and
    so is a path that is not a regular file (reading a named pipe waits for a writer)."""
    if path.exists() and not path.is_file():
        raise DataFormatError(path, 1, not_regular(path))
    try:
        data = path.read_bytes()
    except OSError as error:
        raise DataFormatError(path, 1, f"cannot read the {what} "
                              f"({error.strerror or error})") from error
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as error:
        before = data[:error.start].decode(encoding)
        line = line_at(before, len(before))
        raise DataFormatError(path, line, f"byte {data[error.start]:#04x} is not UTF-8 text: "
                              "save the file as UTF-8") from None


def _json_object(path, text):
    """``json.loads`` that refuses duplicate keys and NaN/Infinity, at their line."""

    def pairs(items):
        seen = set()
        for key, _ in items:
            if key in seen:
                raise DataFormatError(path, _line_of_second(text, key),
                                      f"the key {key!r} appears twice")
            seen.add(key)
        return dict(items)

    def constant(name):
        raise DataFormatError(path, line_of_bare(text, name),
                              f"{name} is not a number that JSON allows (give a finite one)")

    try:
        return json.loads(text, object_pairs_hook=pairs, parse_constant=constant)
    except json.JSONDecodeError as error:
        raise DataFormatError(path, line_at(text, error.pos),
                              f"not valid JSON: {error.msg}") from error
    except RecursionError:
        raise DataFormatError(path, 1, "not valid JSON: nested too deeply") from None


def _line_of_second(text, key):
    lines = [n for n, line in enumerate(text_lines(text), 1) if f'"{key}"' in line]
    return lines[1] if len(lines) > 1 else (lines[0] if lines else 1)


def line_of_bare(text, token):
    for number, line in enumerate(text_lines(text), start=1):
        if token in line:
            return number
    return 1


def read_sidecar(path: Path):
    text = read_text(path, "sidecar")
    meta = _json_object(path, text)
    if not isinstance(meta, dict):
        raise DataFormatError(path, 1, "the sidecar must hold a JSON object {...}")
    for key in meta:
        if key not in SIDECAR_KEYS:
            known = ", ".join(sorted(SIDECAR_KEYS))
            raise DataFormatError(path, line_of(text, key),
                                  f"unknown key {key!r} (known: {known})")
    for key in STRING_KEYS:
        if key in meta and not isinstance(meta[key], str) \
                and not (key == "sweep" and meta[key] is None):
            raise DataFormatError(path, line_of(text, key),
                                  f"{key} must be a string; got {meta[key]!r}")
    if "synthetic" in meta and not isinstance(meta["synthetic"], bool):
        raise DataFormatError(path, line_of(text, "synthetic"),
                              f"synthetic must be true or false (no quotes); got "
                              f"{meta['synthetic']!r}")
    return text, meta


def is_fit_report(path: Path) -> bool:
    """Whether ``path`` is a fit or posterior report (``segjax.fitting``'s JSON), not a
    sidecar (a posterior report among the data broke the next load: "unknown key")."""
    if not path.is_file():  # a named pipe: reading it would wait forever
        return False
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return False
    return isinstance(meta, dict) and "constants" in meta and (
        "observation_sets" in meta or "diagnostics" in meta)


def parse_csv(csv_path: Path):
    """Two columns of numbers per line (comma, semicolon, tab or spaces); blank lines skipped."""
    lines = text_lines(read_text(csv_path, "data", encoding="utf-8-sig"))
    rows, numbers = [], []
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        for separator in (",", ";", "\t"):
            if separator in line:
                fields = [f.strip() for f in line.split(separator)]
                break
        else:
            fields = line.split()
        if len(fields) != 2:
            raise DataFormatError(csv_path, number,
                                  f"expected 2 columns (x, value), found {len(fields)}: {line!r}")
        pair = []
        for column, field in enumerate(fields, start=1):
            try:
                value = parse_number(field)
            except UnitError as error:
                raise DataFormatError(csv_path, number, f"column {column}: {error}") from None
            pair.append(value)
        rows.append(pair)
        numbers.append(number)
    if not rows:
        raise DataFormatError(csv_path, 1, "no data rows")
    return np.asarray(rows, float), numbers


def parse_field(path, text, key, parse):
    """Run ``parse()``; a unit or number problem becomes an error at the line of ``key``."""
    try:
        return parse()
    except UnitError as error:
        raise DataFormatError(path, line_of(text, key), f"{key}: {error}") from error


def check_rows(path, lines, column, values, what, *, unit_interval):
    """Each value in [0, 1] (``unit_interval``) or > 0, else an error at its line.
    ``column``: a CSV column's number, or the name of the field that holds the value. The value
    is printed to 10 digits, so that one a hair outside [0, 1] shows as such."""
    where = f"column {column}" if isinstance(column, int) else column
    for line, value in zip(lines, values, strict=True):
        if unit_interval and not 0.0 <= value <= 1.0:
            raise DataFormatError(path, line, f"{where}: {what} = {value:.10g} is outside "
                                  "[0, 1]")
        if not unit_interval and not value > 0.0:
            raise DataFormatError(path, line, f"{where}: {what} = {value:.10g} must be > 0")
