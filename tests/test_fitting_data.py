"""The observation file format: WebPlotDigitizer CSV + JSON sidecar, units, and every error.

Each bad file must fail with a DataFormatError that names the file, the line and the problem;
good files must load with their units converted to SI exactly as the core would compute.
"""

import json

import numpy as np
import pytest

import segjax
from segjax.fitting import (
    DataFormatError,
    load_observation_set,
    load_observations,
    shipped_data_dir,
    synthetic_set,
    write_observation_set,
)
from segjax.fitting._files import line_of

DEPOSIT_META = {
    "kind": "deposit",
    "conditions": {"d_s": "1 mm", "d_l": "2 mm", "L": "0.5 m", "q": "8.2e-4 m^2/s"},
    "uncertainty": 0.02,
}
# As WebPlotDigitizer exports it: no header, "x, y" with spaces, a trailing blank line.
DEPOSIT_CSV = "0.05, 0.61\n0.25, 0.78\n0.5, 0.83\n0.75, 0.10\n0.95, 0.01\n\n"


def write(tmp_path, name, meta, csv=None, raw_json=None):
    json_path = tmp_path / f"{name}.json"
    json_path.write_text(raw_json if raw_json is not None else json.dumps(meta, indent=2))
    if csv is not None:
        (tmp_path / f"{name}.csv").write_text(csv)
    return tmp_path / f"{name}.csv"


def test_webplotdigitizer_deposit_loads_in_si(tmp_path):
    path = write(tmp_path, "dep", DEPOSIT_META, DEPOSIT_CSV)
    s = load_observation_set(path)
    assert s.kind == "deposit" and s.name == "dep" and not s.synthetic
    np.testing.assert_allclose(s.x, [0.05, 0.25, 0.5, 0.75, 0.95], rtol=0, atol=0)
    np.testing.assert_allclose(s.values, [0.61, 0.78, 0.83, 0.10, 0.01], rtol=0, atol=0)
    np.testing.assert_allclose(s.sigma, 0.02, rtol=0, atol=0)
    d_s, d_l, q, L = s.control_parameters()
    np.testing.assert_allclose([d_s[0], d_l[0], q[0], L[0]], [1e-3, 2e-3, 8.2e-4, 0.5],
                               rtol=1e-15)


def test_units_positions_and_feed_rate_convert_like_the_core(tmp_path):
    # x in cm along a 0.4 m layer, c in %, the flow rate from a mass feed in g/s.
    meta = {"kind": "deposit", "x_unit": "cm", "value_unit": "%", "species": "large",
            "conditions": {"d_s": "1.75 mm", "d_l": 0.003, "L": "40 cm", "m_dot": "18.4 g/s",
                           "rho": "2.5 g/cm^3", "f": "60 %", "T": "9 mm", "W": "0.44 m",
                           "alpha_deg": "24 deg"},
            "uncertainty": 0.03}
    s = load_observation_set(write(tmp_path, "feed", meta, "4,40\n20,55\n36,90\n"))
    np.testing.assert_allclose(s.x, [0.1, 0.5, 0.9], rtol=1e-15)
    np.testing.assert_allclose(s.values, [0.40, 0.55, 0.90], rtol=1e-15)
    assert s.species == "large"
    expected = segjax.flow_rate_from_mass_feed(18.4e-3, 0.4, rho=2500.0, f=0.6, T=9e-3,
                                               W=0.44, alpha_deg=24.0)
    np.testing.assert_allclose(s.control_parameters()[2], expected, rtol=1e-14)


def test_sweep_of_rise_velocity_and_relative_uncertainty(tmp_path):
    meta = {"kind": "I_d", "sweep": "v_r", "x_unit": "mm/s",
            "conditions": {"d_s": "1 mm", "d_l": "3 mm", "L": 0.5}, "uncertainty": "10%"}
    s = load_observation_set(write(tmp_path, "sweep", meta, "1;0.7\n3;0.4\n10;0.2\n"))
    assert s.kind == "intensity" and s.sweep == "v_r"
    np.testing.assert_allclose(s.sigma, 0.1 * np.array([0.7, 0.4, 0.2]), rtol=1e-15)
    q = s.control_parameters()[2]
    np.testing.assert_allclose(q, segjax.flow_rate_from_rise_velocity(
        np.array([1e-3, 3e-3, 1e-2]), 0.5, 24.0), rtol=1e-14)


def test_single_value_without_csv(tmp_path):
    meta = {"kind": "S", "conditions": {"d_s": "1.25 mm", "d_l": "2.25 mm", "q": 4.02e-3},
            "value": "0.178 mm", "uncertainty": "0.01 mm"}
    write(tmp_path, "s", meta)
    s = load_observation_set(tmp_path / "s.json")
    np.testing.assert_allclose(s.values, [1.78e-4], rtol=1e-15)
    np.testing.assert_allclose(s.sigma, [1e-5], rtol=1e-15)
    assert np.isnan(s.control_parameters()[3][0])  # L is not needed for |S|


def test_synthetic_set_round_trips_through_files(tmp_path):
    grid = segjax.Grid(num_x=24, num_z=12, safeguard=False)
    made = synthetic_set("rt", "delta", {"d_s": 1e-3, "d_l": 2e-3}, sweep="q",
                         x=np.geomspace(1e-3, 5e-3, 4), uncertainty="5%",
                         rng=np.random.default_rng(0), grid=grid)
    write_observation_set(made, tmp_path)
    back = load_observation_set(tmp_path / "rt.csv")
    assert back.synthetic
    np.testing.assert_allclose(back.x, made.x, rtol=1e-9)
    np.testing.assert_allclose(back.values, made.values, rtol=1e-9)
    np.testing.assert_allclose(back.sigma, made.sigma, rtol=1e-9)
    with pytest.raises(FileExistsError, match="overwrite=True"):
        write_observation_set(made, tmp_path)
    write_observation_set(made, tmp_path, overwrite=True)


def test_shipped_data_load_and_are_labelled():
    sets = load_observations(shipped_data_dir())
    kinds = {s.kind for s in sets}
    assert kinds == {"deposit", "intensity", "delta", "D", "S"}
    paper = [s for s in sets if not s.synthetic]
    assert [s.name for s in paper] == ["fig4_percolation_length"]
    np.testing.assert_allclose(paper[0].values, [(0.1787e-3 + 0.1768e-3) / 2], rtol=1e-12)
    assert all("synthetic" in s.source for s in sets if s.synthetic)


BAD_CASES = {
    # name: (meta change or raw JSON, CSV text, file that is named, line, words in the problem)
    "missing column": ({}, "0.1,0.5\n0.2\n", "csv", 2, "expected 2 columns"),
    "text in number": ({}, "0.1,0.5\n0.2,O.6\n", "csv", 2, "'O.6' is not a number"),
    "header line": ({}, "x,c\n0.1,0.5\n", "csv", 1, "'x' is not a number"),
    "x/L above 1": ({}, "0.1,0.5\n0.5,0.5\n\n1.07,0.2\n", "csv", 4, "x/L = 1.07 is outside"),
    "x/L below 0": ({}, "-0.02,0.5\n", "csv", 1, "x/L = -0.02 is outside"),
    "c above 1": ({}, "0.1,0.5\n0.2,1.2\n", "csv", 2, "concentration = 1.2 is outside"),
    "c below 0": ({}, "0.1,-0.05\n", "csv", 1, "concentration = -0.05 is outside"),
    "not finite": ({}, "0.1,nan\n", "csv", 1, "not finite"),
    "three columns": ({}, "0.1,0.5,3\n", "csv", 1, "found 3"),
    "empty csv": ({}, "\n\n", "csv", 1, "no data rows"),
    "unknown condition unit": ({"conditions": {**DEPOSIT_META["conditions"], "L": "2 ft"}},
                               DEPOSIT_CSV, "json", 6, "unknown unit 'ft'"),
    "unknown value unit": ({"value_unit": "ppm"}, DEPOSIT_CSV, "json", 10, "unknown unit 'ppm'"),
    "unknown x unit": ({"x_unit": "inch"}, DEPOSIT_CSV, "json", 10, "unknown unit 'inch'"),
    "unknown kind": ({"kind": "temperature"}, DEPOSIT_CSV, "json", 2, "kind must be one of"),
    "unknown key": ({"uncertainity": 0.02}, DEPOSIT_CSV, "json", 10, "unknown key"),
    "unknown condition": ({"conditions": {**DEPOSIT_META["conditions"], "H": 1.0}},
                          DEPOSIT_CSV, "json", 8, "unknown condition 'H'"),
    "missing condition": ({"conditions": {"d_s": "1 mm", "d_l": "2 mm", "q": 1e-3}},
                          DEPOSIT_CSV, "json", 3, "missing condition 'L'"),
    "two flow rates": ({"conditions": {**DEPOSIT_META["conditions"], "v_r": "2 mm/s"}},
                       DEPOSIT_CSV, "json", 3, "exactly one of q, v_r, m_dot"),
    "feed without density": ({"conditions": {"d_s": "1 mm", "d_l": "2 mm", "L": 0.5,
                                             "m_dot": "18 g/s", "f": 0.6, "T": 0.009,
                                             "W": 0.44}},
                             DEPOSIT_CSV, "json", 7, "m_dot needs 'rho'"),
    "d_l below d_s": ({"conditions": {**DEPOSIT_META["conditions"], "d_l": "0.5 mm"}},
                      DEPOSIT_CSV, "json", 3, "d_l ≥ d_s"),
    "d_l below d_s in a sweep": ({"kind": "intensity", "sweep": "d_l"},
                                 "0.002,0.3\n0.0005,0.3\n", "csv", 2, "d_l ≥ d_s"),
    "malformed quantity": ({"conditions": {**DEPOSIT_META["conditions"], "d_s": "one mm"}},
                           DEPOSIT_CSV, "json", 4, "expected '<number> <unit>'"),
    "missing uncertainty": ({"uncertainty": None}, DEPOSIT_CSV, "json", 1,
                            "missing 'uncertainty'"),
    "negative uncertainty": ({"uncertainty": -0.1}, DEPOSIT_CSV, "json", 9, "must be > 0"),
    "invalid json": ("{\n  \"kind\": \"deposit\",\n  \"conditions\": {,\n}\n", DEPOSIT_CSV,
                     "json", 3, "not valid JSON"),
    "I_d above 1": ({"kind": "intensity", "sweep": "v_r"}, "0.002,0.3\n0.004,1.3\n", "csv", 2,
                    "I_d = 1.3 is outside"),
    "negative depth": ({"kind": "delta", "sweep": "q"}, "0.001,0.01\n0.002,-0.02\n", "csv", 2,
                       "delta = -0.02 must be > 0"),
    "sweep not positive": ({"kind": "D", "sweep": "q"}, "0.0,1e-5\n", "csv", 1,
                           "q = 0 must be > 0"),
    "scalar csv without sweep": ({"kind": "delta"}, "0.001,0.01\n", "json", 1, "needs 'sweep'"),
    "deposit with sweep": ({"sweep": "q"}, DEPOSIT_CSV, "json", 10, "a deposit has no sweep"),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_file_error_names_file_line_and_problem(tmp_path, case):
    change, csv, which, line, words = BAD_CASES[case]
    if isinstance(change, str):
        csv_path = write(tmp_path, "obs", None, csv, raw_json=change)
    else:
        meta = {**DEPOSIT_META, **change}
        meta = {k: v for k, v in meta.items() if v is not None}
        if meta["kind"] != "deposit":
            rate = {} if meta.get("sweep") in ("q", "v_r", "m_dot") else {"q": 1e-3}
            meta["conditions"] = {k: v for k, v in {"d_s": "1 mm", "d_l": "2 mm", "L": 0.5,
                                                    **rate}.items() if k != meta.get("sweep")}
        csv_path = write(tmp_path, "obs", meta, csv)
    with pytest.raises(DataFormatError) as info:
        load_observation_set(csv_path)
    error = info.value
    assert error.path.endswith(f"obs.{which}"), error
    assert error.line == line, error
    assert words in error.problem, error
    assert str(error).startswith(f"{error.path}, line {line}: ")


def test_missing_sidecar_and_missing_csv_are_named(tmp_path):
    (tmp_path / "orphan.csv").write_text(DEPOSIT_CSV)
    with pytest.raises(DataFormatError, match=r"orphan\.json, line 1: missing sidecar"):
        load_observation_set(tmp_path / "orphan.csv")
    with pytest.raises(DataFormatError, match="missing sidecar"):
        load_observations(tmp_path)  # a folder with a CSV that has no sidecar
    (tmp_path / "orphan.csv").unlink()
    write(tmp_path, "nodata", DEPOSIT_META)
    with pytest.raises(DataFormatError, match=r"nodata\.csv, line 1: missing data file"):
        load_observation_set(tmp_path / "nodata.json")


def test_a_single_value_is_read_in_its_value_unit(tmp_path):
    """'value_unit' was ignored next to a bare 'value': 0.17775 with "mm" was read as
    0.17775 m, and the fit returned C_S = 242 with no word."""
    conditions = {"d_s": "1.25 mm", "d_l": "2.25 mm", "q": 4.02e-3}
    write(tmp_path, "s", {"kind": "S", "conditions": conditions, "value": 0.17775,
                          "value_unit": "mm", "uncertainty": "5%"})
    np.testing.assert_allclose(load_observation_set(tmp_path / "s.json").values, [1.7775e-4],
                               rtol=1e-15)
    write(tmp_path, "i", {"kind": "I_d", "conditions": {**conditions, "L": 0.5}, "value": "47",
                          "value_unit": "%", "uncertainty": 0.02})
    np.testing.assert_allclose(load_observation_set(tmp_path / "i.json").values, [0.47],
                               rtol=1e-15)
    write(tmp_path, "both", {"kind": "S", "conditions": conditions, "value": "0.178 mm",
                             "value_unit": "mm", "uncertainty": "5%"})
    with pytest.raises(DataFormatError, match="give the unit once"):
        load_observation_set(tmp_path / "both.json")
    write(tmp_path, "pct", {"kind": "I_d", "conditions": {**conditions, "L": 0.5}, "value": 47,
                            "uncertainty": 0.02})
    with pytest.raises(DataFormatError, match=r"'value': I_d = 47 is outside \[0, 1\]"):
        load_observation_set(tmp_path / "pct.json")


def test_a_value_a_hair_outside_the_unit_interval_shows_its_digits(tmp_path):
    write(tmp_path, "hair", DEPOSIT_META, "0.05, 0.61\n1.0000001, 0.5\n")
    with pytest.raises(DataFormatError, match=r"x/L = 1.0000001 is outside \[0, 1\]"):
        load_observation_set(tmp_path / "hair.csv")


@pytest.mark.parametrize("conditions, sweep, csv, words", [
    ({"d_s": 1, "d_l": 2, "L": 0.5, "q": 8.2e-4}, None, DEPOSIT_CSV,
     r"dep\.json, line \d+: d_s = 1 m is outside 1e-05–0.1 m"),
    ({"d_s": "1 mm", "d_l": "4 mm", "L": 0.5, "q": 8.2e-4}, None, DEPOSIT_CSV,
     "size ratio R = d_l/d_s = 4 is above 3"),
    ({"d_s": "1 mm", "d_l": "2 mm", "L": 0.5}, "v_r", "0.5, 0.8\n2, 0.6\n20, 0.3\n",
     r"dep\.csv, line 2: the rise velocity v_r = q / \(L cos α\) = 2 m/s"),
    ({"d_s": "1 mm", "d_l": "2 mm", "L": "50 cm", "q": 8.2e-4}, "L", "500, 0.8\n1000, 0.6\n",
     r"dep\.csv, line 1: L = 500 m is outside 0.01–300 m"),
])
def test_conditions_that_look_like_a_unit_slip_warn_at_load(tmp_path, conditions, sweep, csv,
                                                            words):
    """The fit path skipped the warnings that the solver gives for concrete inputs: v_r in
    mm/s read as m/s fitted to χ²/dof 1.3 with C_S = 13 (the paper's 0.26), silently."""
    meta = ({**DEPOSIT_META, "conditions": conditions} if sweep is None else
            {"kind": "I_d", "sweep": sweep, "conditions": {k: v for k, v in conditions.items()
                                                           if k != sweep},
             "uncertainty": 0.02})
    if sweep == "L":
        meta["x_unit"] = "m"
    with pytest.warns(UserWarning, match=words):
        load_observation_set(write(tmp_path, "dep", meta, csv))


def test_shipped_data_load_without_a_warning():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(load_observations(shipped_data_dir())) == 14


def test_hidden_folders_are_skipped_and_said(tmp_path):
    """A Jupyter checkpoint copy (.ipynb_checkpoints/) was read as a second set: the data
    counted twice, χ² doubled and the standard errors √2 too small."""
    write(tmp_path, "dep", DEPOSIT_META, DEPOSIT_CSV)
    hidden = tmp_path / ".ipynb_checkpoints"
    hidden.mkdir()
    write(hidden, "dep-checkpoint", DEPOSIT_META, DEPOSIT_CSV)
    with pytest.warns(UserWarning, match=r"1 sidecar\(s\) in hidden folders or files skipped"):
        sets = load_observations(tmp_path)
    assert [s.name for s in sets] == ["dep"]
    assert [s.name for s in load_observations(hidden / "dep-checkpoint.json")] == [
        "dep-checkpoint"]  # named, it loads


def test_repeated_set_names_say_where(tmp_path):
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        write(tmp_path / folder, "dep", DEPOSIT_META, DEPOSIT_CSV)
    with pytest.raises(ValueError, match=r"repeated: \['dep'\] \('dep': .*a/dep\.json, "
                                         r".*b/dep\.json\)"):
        load_observations(tmp_path)


def test_a_condition_that_is_also_the_sweep_is_refused(tmp_path):
    """v_r given as a condition and as the sweep: the condition was dropped without a word."""
    meta = {"kind": "I_d", "sweep": "v_r", "x_unit": "mm/s", "uncertainty": 0.02,
            "conditions": {"d_s": "1 mm", "d_l": "2 mm", "L": 0.5, "v_r": "1 mm/s"}}
    with pytest.raises(DataFormatError, match="v_r is the sweep"):
        load_observation_set(write(tmp_path, "s", meta, "1, 0.6\n3, 0.4\n"))


def test_a_relative_uncertainty_of_a_zero_value_is_refused_at_its_line(tmp_path):
    """5 % of c = 0 is σ = 0: the fit failed later, 'sigma must be > 0', without file or line."""
    meta = {**DEPOSIT_META, "uncertainty": "5%"}
    with pytest.raises(DataFormatError, match=r"dep\.csv, line 2: concentration = 0 with a "
                                              r"relative uncertainty \(5%\)"):
        load_observation_set(write(tmp_path, "dep", meta, "0.1, 0.6\n0.9, 0\n"))


def test_a_posterior_report_among_the_data_is_skipped(tmp_path):
    """A fit report was skipped with a warning; a posterior report broke the load."""
    write(tmp_path, "dep", DEPOSIT_META, DEPOSIT_CSV)
    (tmp_path / "posterior_report.json").write_text(json.dumps(
        {"constants": {"C_S": {"median": 0.26}}, "diagnostics": {"passed": True}}))
    with pytest.warns(UserWarning, match="a fit or posterior report, not an observation"):
        assert [s.name for s in load_observations(tmp_path)] == ["dep"]


def test_an_absolute_uncertainty_of_a_fraction_above_one_is_refused(tmp_path):
    """'uncertainty': 2 beside 'value_unit': '%' was σ = 2 on concentrations in [0, 1]."""
    meta = {**DEPOSIT_META, "value_unit": "%", "uncertainty": 2}
    with pytest.raises(DataFormatError, match=r"is σ = 2 on a value in \[0, 1\]"):
        load_observation_set(write(tmp_path, "dep", meta, "0.1, 60\n0.9, 10\n"))


def test_a_row_repeated_exactly_warns_at_its_line(tmp_path):
    """A point digitized (or pasted) twice loaded without a word and counted twice in χ²;
    two values at one x (a steep front, replicate runs) are data and load silently."""
    import warnings

    repeated = DEPOSIT_CSV.replace("0.75, 0.10\n", "0.75, 0.10\n0.75, 0.10\n")
    with pytest.warns(UserWarning, match=r"dep\.csv, line 5 repeats line 4 exactly "
                                         r"\(0\.75, 0\.1\): the point counts twice"):
        s = load_observation_set(write(tmp_path, "dep", DEPOSIT_META, repeated))
    assert s.x.size == 6
    front = DEPOSIT_CSV.replace("0.75, 0.10\n", "0.75, 0.60\n0.75, 0.10\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_observation_set(write(tmp_path, "dep", DEPOSIT_META, front)).x.size == 6


def _release_pipe_readers(fifo, stop):
    """Open ``fifo`` for writing whenever a reader waits on it and close it at once (the
    reader gets end of file): a load that reads the pipe fails instead of hanging."""
    import errno
    import os
    import time

    while not stop.is_set():
        try:
            os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        except OSError as error:
            if error.errno != errno.ENXIO:  # ENXIO: no reader yet
                return
        time.sleep(0.05)


@pytest.mark.skipif(not hasattr(__import__("os"), "mkfifo"), reason="no named pipes")
def test_a_named_pipe_among_the_data_is_refused_by_name(tmp_path):
    """A *.csv that is a named pipe (mkfifo) hung load_observations and segjax fit forever."""
    import os
    import threading

    write(tmp_path, "dep", DEPOSIT_META, DEPOSIT_CSV)
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    (tmp_path / "pipe.json").write_text(json.dumps(DEPOSIT_META))
    stop = threading.Event()
    threading.Thread(target=_release_pipe_readers, args=(fifo, stop), daemon=True).start()
    try:
        for path in (tmp_path, fifo):
            with pytest.raises(DataFormatError, match=r"pipe\.csv, line 1: .*not a regular "
                                                      r"file \(a named pipe"):
                load_observations(path)
    finally:
        stop.set()


def test_a_heap_angle_as_a_number_string_is_in_degrees(tmp_path):
    """"alpha_deg": "24" failed with "unknown unit '' for a angle", where the bare number 24
    is degrees (fits/README.md: "deg (or a bare number, degrees)"), as "c0": "0.5" loads."""
    meta = {"kind": "intensity", "sweep": "v_r", "uncertainty": 0.02,
            "conditions": {"d_s": "1 mm", "d_l": "2 mm", "L": "0.5 m", "alpha_deg": 30}}
    loaded = {}
    for alpha in (30, "30", " 30 ", "30 deg"):
        meta["conditions"]["alpha_deg"] = alpha
        write(tmp_path, "sweep", meta, "0.002, 0.5\n0.004, 0.4\n")
        loaded[alpha] = load_observation_set(tmp_path / "sweep.json")
    for alpha, s in loaded.items():
        assert s.conditions["alpha_deg"] == 30.0, alpha
        np.testing.assert_array_equal(s.control_parameters()[2],
                                      loaded[30].control_parameters()[2])
    meta["conditions"]["alpha_deg"] = "30 rad"
    write(tmp_path, "sweep", meta, "0.002, 0.5\n0.004, 0.4\n")
    with pytest.raises(DataFormatError, match=r"condition alpha_deg: .*unknown unit 'rad'"):
        load_observation_set(tmp_path / "sweep.json")


@pytest.mark.parametrize("uncertainty, csv, match", [
    (1e-320, DEPOSIT_CSV, r"uncertainty 1e-320 gives σ = 1e-320 for concentration = 0.61 "
                          r"\(dep.csv, line 1\): σ must be at least 1e-15 × \|value\| \(for c "
                          r"and I_d at least 1e-15\)"),
    ("1e-14%", DEPOSIT_CSV, r"uncertainty '1e-14%' gives σ = 6.1e-17 for concentration"),
])
def test_an_uncertainty_below_the_values_rounding_is_refused_at_its_line(tmp_path, uncertainty,
                                                                         csv, match):
    """σ = 1e-320 loaded (it is > 0) and the fit ended in 'the misfit is not finite … try
    another initial guess'."""
    meta = {**DEPOSIT_META, "uncertainty": uncertainty}
    write(tmp_path, "dep", meta, csv)
    line = line_of(json.dumps(meta, indent=2), "uncertainty")
    with pytest.raises(DataFormatError, match=rf"dep\.json, line {line}: {match}"):
        load_observations(tmp_path)


def test_an_observation_set_name_cannot_leave_its_folder(tmp_path):
    """name="../../evil" wrote ../../evil.json beside the folder given to
    write_observation_set; the name is refused where the set is made (and by
    dataclasses.replace)."""
    import dataclasses

    good = synthetic_set("ok", "delta", {"d_s": 1e-3, "d_l": 2e-3, "q": 8e-4},
                         uncertainty="5%")
    for name in ("../../evil", "sub/x", "a\\b", "..", ".", "", None, 3):
        with pytest.raises(ValueError, match=r"observation set name must be a (plain file stem|"
                                             r"non-empty string).*got "):
            dataclasses.replace(good, name=name)
    folder = tmp_path / "a" / "b"
    write_observation_set(good, folder)
    assert sorted(p.name for p in tmp_path.rglob("*") if p.is_file()) == ["ok.json"]


@pytest.mark.parametrize("kind, change", [
    ("delta", dict(values=np.array([0.01]), sigma=np.array([0.001]))),  # uncertainty None
    ("deposit", dict(sigma=np.full(3, 0.015))),
    ("deposit", dict(sigma=np.array([0.01, 0.02, 0.03]))),  # varying, no one share: refused
    ("intensity", dict(sigma=0.04 * np.array([0.5, 0.4, 0.3]))),  # 4 % of each value
])
def test_a_written_set_loads_back_with_its_values_and_sigma(tmp_path, kind, change):
    """A set built in Python with uncertainty=None was written with "uncertainty": null (σ
    lost), and the file was refused on loading; overwrite="no" replaced existing files."""
    import dataclasses

    from segjax.fitting import ObservationSet

    conditions = {"d_s": 1e-3, "d_l": 2e-3, "q": 8e-4}
    made = {"delta": dict(x=None, sweep=None),
            "deposit": dict(x=np.array([0.1, 0.5, 0.9]), values=np.array([0.3, 0.5, 0.6]),
                            conditions={**conditions, "L": 0.5}, sweep=None),
            "intensity": dict(x=np.array([1e-3, 2e-3, 4e-3]), values=np.array([0.5, 0.4, 0.3]),
                              conditions={"d_s": 1e-3, "d_l": 2e-3, "L": 0.5}, sweep="v_r")}
    fields = dict(name="a", kind=kind, conditions=conditions, sweep=None, x=None,
                  values=np.array([0.5]), sigma=np.array([0.1]))
    s = ObservationSet(**{**fields, **made[kind], **change})
    if kind == "deposit" and np.ptp(s.sigma) > 0:
        with pytest.raises(ValueError, match="sigma varies from point to point"):
            write_observation_set(s, tmp_path)
        assert not list(tmp_path.iterdir())
        return
    write_observation_set(s, tmp_path)
    (back,) = load_observations(tmp_path)
    np.testing.assert_array_equal(back.values, s.values)
    np.testing.assert_allclose(back.sigma, s.sigma, rtol=1e-15)
    with pytest.raises(ValueError, match="overwrite must be True or False"):
        write_observation_set(dataclasses.replace(s, values=s.values * 0.9), tmp_path,
                              overwrite="no")
    np.testing.assert_array_equal(load_observations(tmp_path)[0].values, s.values)
