"""Reading the two files of an observation set, line by line, with errors that say where.

``_parse_csv`` reads the two-column CSV that WebPlotDigitizer exports (no header; comma,
semicolon, tab or spaces; blank lines skipped) and keeps each row's line number;
``_read_sidecar`` reads the JSON sidecar and finds the line of a key. Every problem is a
:class:`DataFormatError` whose message reads ``file, line N: problem``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ._units import UnitError

SIDECAR_KEYS = {"kind", "conditions", "sweep", "x_unit", "value_unit", "value", "uncertainty",
                "species", "c0", "synthetic", "source", "note", "generator"}


class DataFormatError(ValueError):
    """A problem in an observation file; the message reads ``file, line N: problem``."""

    def __init__(self, path, line, problem):
        self.path, self.line, self.problem = str(path), line, problem
        super().__init__(f"{path}, line {line}: {problem}")


def line_of(text: str, token: str) -> int:
    """First line of ``text`` that holds ``"token"`` (1 if none: the problem is the file)."""
    needle = f'"{token}"'
    for number, line in enumerate(text.splitlines(), start=1):
        if needle in line:
            return number
    return 1


def read_sidecar(path: Path):
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise DataFormatError(path, 1, f"cannot read the sidecar ({error.strerror})") from error
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as error:
        raise DataFormatError(path, error.lineno, f"not valid JSON: {error.msg}") from error
    if not isinstance(meta, dict):
        raise DataFormatError(path, 1, "the sidecar must hold a JSON object {...}")
    for key in meta:
        if key not in SIDECAR_KEYS:
            known = ", ".join(sorted(SIDECAR_KEYS))
            raise DataFormatError(path, line_of(text, key),
                                  f"unknown key {key!r} (known: {known})")
    return text, meta


def parse_csv(csv_path: Path):
    """Two columns of numbers per line (comma, semicolon, tab or spaces); blank lines skipped."""
    try:
        lines = csv_path.read_text(encoding="utf-8-sig").splitlines()
    except OSError as error:
        raise DataFormatError(csv_path, 1, f"cannot read the data ({error.strerror})") from error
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
                value = float(field)
            except ValueError:
                raise DataFormatError(csv_path, number,
                                      f"column {column}: {field!r} is not a number") from None
            if not math.isfinite(value):
                raise DataFormatError(csv_path, number, f"column {column}: {field!r} is not finite")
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
    """Each value in [0, 1] (``unit_interval``) or > 0, else an error at its line."""
    for line, value in zip(lines, values, strict=True):
        if unit_interval and not 0.0 <= value <= 1.0:
            raise DataFormatError(path, line, f"column {column}: {what} = {value:g} is outside "
                                  "[0, 1]")
        if not unit_interval and not value > 0.0:
            raise DataFormatError(path, line, f"column {column}: {what} = {value:g} must be > 0")
