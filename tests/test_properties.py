"""Property-based tests (hypothesis) of the two parsers that read what users type and save.

- the units parser: every valid quantity, written any way the tables allow, reads back as its
  number times the unit's factor, exactly; anything else is a ``UnitError``, never another
  exception and never a number;
- the data loader: a malformed sidecar or CSV, however malformed, raises a
  ``DataFormatError`` that names the file; never a ``UnicodeDecodeError``, ``TypeError`` or
  ``AttributeError`` from deep inside.
"""

import json
import math
import re

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from segjax._units import (  # noqa: E402
    UNITS,
    UnitError,
    parse_integer,
    parse_number,
    parse_quantity,
)
from segjax.fitting import DataFormatError, load_observation_set  # noqa: E402

PROFILE = settings(max_examples=150, deadline=None,
                   suppress_health_check=[HealthCheck.function_scoped_fixture])
finite = st.floats(allow_nan=False, allow_infinity=False, min_value=-1e300, max_value=1e300)
units = st.sampled_from([(dimension, unit) for dimension, table in UNITS.items()
                         for unit in table])


@PROFILE
@given(value=finite, unit=units, space=st.sampled_from(["", " ", "  "]),
       pad=st.sampled_from(["", " ", "\t"]))
def test_valid_quantities_round_trip(value, unit, space, pad):
    dimension, symbol = unit
    if symbol[:1].isdigit():  # "0.0" + "1" would be "0.01": a digit unit needs its space
        space = space or " "
    text = f"{pad}{value!r}{space if symbol else ''}{symbol}{pad}"
    assert parse_quantity(text, dimension) == value * UNITS[dimension][symbol]


@PROFILE
@given(value=finite, unit=units)
def test_bare_numbers_take_the_default_unit(value, unit):
    dimension, symbol = unit
    factor = UNITS[dimension][symbol]
    assert parse_quantity(repr(value), dimension, symbol or "") == value * factor
    assert parse_quantity(value, dimension, symbol or "") == value * factor


@PROFILE
@given(text=st.text(max_size=12), dimension=st.sampled_from(sorted(UNITS)))
def test_any_text_is_a_quantity_or_a_unit_error(text, dimension):
    try:
        value = parse_quantity(text, dimension, "")
    except UnitError:
        return
    assert math.isfinite(value)


@PROFILE
@given(text=st.text(alphabet="0123456789.eE+-_ naif", max_size=10))
def test_numbers_are_read_strictly(text):
    """What parses is a plain decimal number and means what Python's float says; an
    underscore, NaN or ∞ never parses."""
    try:
        value = parse_number(text)
    except UnitError:
        return
    assert "_" not in text and math.isfinite(value) and value == float(text)


@PROFILE
@given(value=st.one_of(st.integers(-10**6, 10**6), finite, st.booleans(),
                       st.text(max_size=6)))
def test_integers_are_whole_numbers_only(value):
    try:
        number = parse_integer(value)
    except UnitError:
        assert type(value) is not int and not (isinstance(value, str)
                                                 and re.fullmatch(r"[-+]?[0-9]+", value.strip()))
        return
    assert isinstance(number, int) and not isinstance(value, (bool, float))
    if isinstance(value, str):
        assert number == int(value.strip())


@pytest.mark.parametrize("text", ["0\x1f", " 3\x1e", "\x1c-12\t"])
def test_whitespace_that_int_refuses_is_stripped(text):
    """Python's ``re`` takes '\x1c'–'\x1f' for whitespace, ``int`` and ``float`` do not:
    the parsers strip it, rather than fail deep inside with a bare ValueError."""
    assert parse_integer(text) == int(text.strip())
    assert parse_number(text) == float(text.strip())
    assert parse_number(text + "\x1f") == float(text.strip())


# -- the data loader -------------------------------------------------------------------------
SIDECAR = {
    "kind": "deposit",
    "conditions": {"d_s": "1 mm", "d_l": "2 mm", "L": "0.5 m", "q": "8.2e-4 m^2/s"},
    "uncertainty": 0.02,
}
json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-5, 5), finite, st.text(max_size=8)),
    lambda children: st.one_of(st.lists(children, max_size=3),
                               st.dictionaries(st.text(max_size=5), children, max_size=3)),
    max_leaves=6)


def _load(tmp_path, sidecar_bytes, csv_bytes):
    json_path, csv_path = tmp_path / "obs.json", tmp_path / "obs.csv"
    json_path.write_bytes(sidecar_bytes)
    csv_path.write_bytes(csv_bytes)
    try:
        load_observation_set(csv_path)
    except DataFormatError as error:
        assert error.path in (str(json_path), str(csv_path)), error
        assert str(error).startswith(f"{error.path}, line {error.line}: "), error
        assert error.line >= 1


@PROFILE
@given(key=st.sampled_from(["kind", "conditions", "uncertainty", "sweep", "x_unit",
                            "value_unit", "species", "c0", "synthetic", "source", "value"]),
       value=json_values)
def test_a_sidecar_entry_of_any_type_is_a_format_error(tmp_path, key, value):
    meta = {**SIDECAR, key: value}
    _load(tmp_path, json.dumps(meta).encode(), b"0.1, 0.6\n0.5, 0.8\n")


@PROFILE
@given(condition=st.sampled_from(["d_s", "d_l", "L", "q", "v_r", "rho", "f", "alpha_deg"]),
       value=json_values)
def test_a_condition_of_any_type_is_a_format_error(tmp_path, condition, value):
    meta = {**SIDECAR, "conditions": {**SIDECAR["conditions"], condition: value}}
    _load(tmp_path, json.dumps(meta).encode(), b"0.1, 0.6\n0.5, 0.8\n")


@PROFILE
@given(sidecar=st.binary(max_size=64))
def test_random_sidecar_bytes_are_a_format_error(tmp_path, sidecar):
    _load(tmp_path, sidecar, b"0.1, 0.6\n")


@PROFILE
@given(csv=st.one_of(st.binary(max_size=64),
                     st.text(alphabet="0123456789.,;\t -eEn_a\n\xe9", max_size=40)
                     .map(lambda t: t.encode("latin-1"))))
def test_random_csv_bytes_are_a_format_error(tmp_path, csv):
    _load(tmp_path, json.dumps(SIDECAR).encode(), csv)


@pytest.mark.parametrize("odd", ["\x1e", "\x85", "\u2028"])
def test_data_rows_are_lines_as_an_editor_counts_them(tmp_path, odd):
    """A character that ``str.splitlines`` breaks at but an editor does not ('\\x1e', '\\x85',
    '\\u2028', all whitespace to the number parser) stays inside its row: the rows load as
    written, and a bad row is reported at its own line."""
    json_path, csv_path = tmp_path / "obs.json", tmp_path / "obs.csv"
    json_path.write_text(json.dumps(SIDECAR))
    csv_path.write_text(f"0.1,{odd}0.6\r\n0.5, 0.8\n", encoding="utf-8")
    observation = load_observation_set(csv_path)
    np.testing.assert_array_equal(observation.x, [0.1, 0.5])
    np.testing.assert_array_equal(observation.values, [0.6, 0.8])
    csv_path.write_text(f"0.1,{odd}0.6\n0.5, 0.8\n0.9, x\n", encoding="utf-8")
    with pytest.raises(DataFormatError) as caught:
        load_observation_set(csv_path)
    assert caught.value.line == 3


@pytest.mark.parametrize("newline", ["\n", "\r\n", "\r"])
def test_every_error_counts_lines_the_same_way(tmp_path, newline):
    """Invalid JSON and a byte that is not UTF-8 are reported at the line that
    :func:`text_lines` numbers, whatever the line endings (json and a byte count of b'\\n'
    alone put both on line 1 of a file with '\\r' endings)."""
    json_path, csv_path = tmp_path / "obs.json", tmp_path / "obs.csv"
    sidecar = json.dumps(SIDECAR, indent=1).splitlines()
    rows = ["0.1, 0.6", "0.5, 0.8", "0.9, 0.7"]
    csv_path.write_bytes(newline.join(rows).encode())
    json_path.write_bytes(newline.join(sidecar[:2] + ["  oops,"] + sidecar[2:]).encode())
    with pytest.raises(DataFormatError) as caught:
        load_observation_set(csv_path)
    assert (caught.value.path, caught.value.line) == (str(json_path), 3)
    json_path.write_bytes(newline.join(sidecar).encode())
    csv_path.write_bytes(newline.join(rows[:2]).encode() + newline.encode() + b"0.9, \xff")
    with pytest.raises(DataFormatError) as caught:
        load_observation_set(csv_path)
    assert (caught.value.path, caught.value.line) == (str(csv_path), 3)
