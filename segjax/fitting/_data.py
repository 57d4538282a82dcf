"""Observation sets on disk: a two-column CSV (as WebPlotDigitizer exports it) + a JSON sidecar.

One observation set is one file pair ``name.csv`` + ``name.json`` (or a sidecar alone, for a
single number). The CSV has no header and two columns:

- ``deposit``: x (x/L, or a length) and the concentration c(x, −1) of the stated species;
- ``intensity``, ``delta``, ``D``, ``S``: the swept control parameter named by ``"sweep"``
  (e.g. v_r) and the observed I_d, δ, D or |S| at that condition.

The sidecar gives the conditions in SI units or as ``"<number> <unit>"`` strings — d_s, d_l, L
and one of q, v_r (with α), or ṁ (with ρ, f, T, W, α) — the kind, the units of the columns and
the stated uncertainty. ``fits/README.md`` documents the format. Every error names the file,
the line and the problem.
"""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np

from .._kinematics import (
    DEFAULT_HEAP_ANGLE_DEG,
    PLAUSIBLE_DIAMETER,
    PLAUSIBLE_LAYER_LENGTH,
    PLAUSIBLE_RISE_VELOCITY,
    SIZE_RATIO_VALIDATED,
    flow_rate_from_mass_feed,
    flow_rate_from_rise_velocity,
)
from .._solve import SOLVABLE_FEED
from ._files import (
    DataFormatError,
    check_rows,
    is_fit_report,
    line_of,
    not_regular,
    parse_csv,
    parse_field,
    read_sidecar,
)
from ._units import (
    CONDITION_DIMENSIONS,
    KIND_DIMENSIONS,
    UnitError,
    parse_quantity,
    parse_uncertainty,
    unit_factor,
)

KINDS = tuple(KIND_DIMENSIONS)
"""The observation kinds a sidecar may name: deposit, intensity, delta, D, S."""
_ALIASES = {"I_d": "intensity", "percolation_length": "S", "depth": "delta"}


@dataclasses.dataclass(frozen=True)
class ObservationSet:
    """One set of observations of one kind, with its conditions, all in SI units.

    Attributes:
        name: the file stem.
        kind: ``"deposit"``, ``"intensity"``, ``"delta"``, ``"D"`` or ``"S"``.
        conditions: the stated control parameters (SI; α in degrees), without the sweep.
        sweep: the control parameter swept along the first CSV column (scalar kinds), or None.
        x: x/L of each deposit point, or the swept values (SI); None for a single number.
        values: observed c (fraction), I_d, δ (m), D (m²/s) or |S| (m).
        sigma: standard uncertainty of each value, same unit.
        species: ``"small"`` or ``"large"``: whose concentration a deposit gives.
        c0: feed concentration of the small particles.
        synthetic: True for data made with this library (``fits/make_synthetic.py``).
        source: where the numbers come from.
        path: the sidecar file.
        uncertainty: the uncertainty as stated (a number, ``"<number> <unit>"`` or ``"p%"``).
    """

    name: str
    kind: str
    conditions: dict
    sweep: str | None
    x: np.ndarray | None
    values: np.ndarray
    sigma: np.ndarray
    species: str = "small"
    c0: float = 0.5
    synthetic: bool = False
    source: str = ""
    path: str = ""
    uncertainty: object = None

    def __post_init__(self):
        # The name becomes the files name.csv and name.json (write_observation_set): a path
        # in it ("../../x") would write outside the folder given.
        problem = name_problem(self.name)
        if problem:
            raise ValueError(f"observation set name {problem}; got {self.name!r}")

    def control_parameters(self, sweep_values=None):
        """(d_s, d_l, q, L) per observation (or at ``sweep_values`` of the swept parameter).

        Returns four NumPy arrays in m, m, m²/s, m, one entry per point (one for deposits);
        L is NaN when a δ, D or |S| set does not state it (they do not depend on it).
        """
        if self.sweep is None:
            n = 1 if self.kind == "deposit" or self.x is None else len(self.values)
            return tuple(np.full(n, v) for v in _resolve(self.conditions))
        values = self.x if sweep_values is None else np.asarray(sweep_values, float)
        return _resolve({**self.conditions, self.sweep: values})

    @property
    def num_points(self) -> int:
        return int(self.values.size)


def name_problem(name) -> str | None:
    """What makes ``name`` unfit to be an observation set's file stem, or None."""
    if not isinstance(name, str) or not name.strip():
        return "must be a non-empty string (the file stem of name.csv and name.json)"
    if name in (".", "..") or any(c in name for c in "/\\\0"):
        return ("must be a plain file stem (no '/', '\\' or NUL character, not '.' or '..'): "
                "it names the files name.csv and name.json")
    return None


FEED_FLOOR = SOLVABLE_FEED["float64"]
"""The smallest feed c0 of a set: below it the model's I_d underflows (``SOLVABLE_FEED``)."""

SIGMA_FLOOR = 1e-15
"""The smallest σ relative to its value (to 1 for c and I_d): below it σ is under the value's own
rounding, and (m − y)/σ overflows χ² (σ = 1e-320 ended as 'the misfit is not finite … try
another initial guess')."""


def sigma_floor(kind: str, values) -> np.ndarray:
    """The smallest σ each value of a set of ``kind`` may have (:data:`SIGMA_FLOOR`)."""
    if KIND_DIMENSIONS[kind] == "fraction":
        return np.full(np.shape(values), SIGMA_FLOOR)
    return SIGMA_FLOOR * np.abs(values)


def missing_condition(stated, kind):
    """``(key, problem, missing)`` for the first rule that the stated conditions (the sweep
    included) break — ``key`` the sidecar key the problem is at, ``missing`` the condition
    missing, if that is the problem — or None. d_s and d_l always; L for deposits and I_d and
    where q comes from v_r or ṁ (δ, D and |S| do not depend on it); exactly one of q, v_r,
    m_dot; ṁ with rho, f, T, W."""
    needs_length = kind in ("deposit", "intensity") or "q" not in stated
    for key in ("d_s", "d_l", "L") if needs_length else ("d_s", "d_l"):
        if key not in stated:
            return "conditions", f"missing condition {key!r}", key
    rates = [k for k in ("q", "v_r", "m_dot") if k in stated]
    if len(rates) != 1:
        return "conditions", f"give exactly one of q, v_r, m_dot (found {rates or 'none'})", None
    if "m_dot" in stated:
        for key in ("rho", "f", "T", "W"):
            if key not in stated:
                return "m_dot", f"m_dot needs {key!r} (rho, f, T, W give q, eq. 4)", key
    return None


def _flow_rate(conditions):
    """q (m²/s) from q, from v_r and α, or from ṁ, ρ, f, T, W and α (eq. 4)."""
    if "q" in conditions:
        return np.asarray(conditions["q"], float)
    alpha = conditions.get("alpha_deg", DEFAULT_HEAP_ANGLE_DEG)
    if "v_r" in conditions:
        q = flow_rate_from_rise_velocity(conditions["v_r"], conditions["L"], alpha)
    else:
        q = flow_rate_from_mass_feed(
            conditions["m_dot"], conditions["L"], rho=conditions["rho"], f=conditions["f"],
            T=conditions["T"], W=conditions["W"], alpha_deg=alpha)
    return np.asarray(q, float)


def _resolve(conditions):
    """d_s, d_l, q, L from the stated conditions, broadcast to one shape (1-D)."""
    d_s, d_l, q, L = np.broadcast_arrays(
        *(np.asarray(conditions[k], float) for k in ("d_s", "d_l")), _flow_rate(conditions),
        np.asarray(conditions.get("L", np.nan), float))
    return tuple(np.atleast_1d(np.array(a, float)) for a in (d_s, d_l, q, L))


def _conditions(path, text, meta, sweep, kind):
    raw = meta.get("conditions")
    if not isinstance(raw, dict):
        raise DataFormatError(path, line_of(text, "conditions"), "missing 'conditions': an "
                              "object with d_s, d_l, L and one of q, v_r, m_dot")
    conditions = {}
    for key, value in raw.items():
        line = line_of(text, key)
        if key not in CONDITION_DIMENSIONS:
            raise DataFormatError(path, line, f"unknown condition {key!r} "
                                  f"(known: {', '.join(CONDITION_DIMENSIONS)})")
        try:  # α is in degrees (its key says so): "24" is 24°, as the bare number 24 is
            conditions[key] = parse_quantity(value, CONDITION_DIMENSIONS[key],
                                             default_unit="deg" if key == "alpha_deg" else "")
        except UnitError as error:
            raise DataFormatError(path, line, f"condition {key}: {error}") from error
    if sweep in conditions:  # it was dropped for column 1's values without a word
        raise DataFormatError(path, line_of(text, sweep), f"{sweep} is the sweep (column 1 of "
                              "the CSV) and cannot also be a condition: remove one")
    found = missing_condition(set(conditions) | ({sweep} if sweep else set()), kind)
    if found:
        raise DataFormatError(path, line_of(text, found[0]), found[1])
    return conditions


def load_observation_set(path) -> ObservationSet:
    """Load one observation set from ``name.csv`` + ``name.json`` (either path may be given).

    Raises:
        DataFormatError: naming the file, the line and the problem, for a missing sidecar or
            column, text where a number belongs, x/L or a concentration outside [0, 1], a
            non-positive δ, D or |S|, an unknown unit, kind, key or condition.
    """
    path = Path(path)
    sidecar, csv_path = path.with_suffix(".json"), path.with_suffix(".csv")
    if not sidecar.exists():
        raise DataFormatError(sidecar, 1, f"missing sidecar: {csv_path.name} needs "
                              f"{sidecar.name} giving its conditions (see fits/README.md)")
    text, meta = read_sidecar(sidecar)
    kind = _ALIASES.get(meta.get("kind"), meta.get("kind"))
    if kind not in KINDS:
        raise DataFormatError(sidecar, line_of(text, "kind"),
                              f"kind must be one of {', '.join(KINDS)}; got {meta.get('kind')!r}")
    dimension = KIND_DIMENSIONS[kind]
    sweep = meta.get("sweep")
    if kind == "deposit" and sweep is not None:
        raise DataFormatError(sidecar, line_of(text, "sweep"), "a deposit has no sweep: its "
                              "first column is x")
    if sweep is not None and sweep not in ("d_s", "d_l", "L", "q", "v_r", "m_dot"):
        raise DataFormatError(sidecar, line_of(text, "sweep"),
                              f"sweep must be one of d_s, d_l, L, q, v_r, m_dot; got {sweep!r}")
    conditions = _conditions(sidecar, text, meta, sweep, kind)
    species = meta.get("species", "small")
    if species not in ("small", "large"):
        raise DataFormatError(sidecar, line_of(text, "species"),
                              f"species must be 'small' or 'large'; got {species!r}")
    c0 = parse_field(sidecar, text, "c0", lambda: parse_quantity(meta.get("c0", 0.5), "fraction"))
    value_factor = parse_field(sidecar, text, "value_unit", lambda: unit_factor(
        meta["value_unit"], dimension) if "value_unit" in meta else 1.0)
    if "uncertainty" not in meta:
        raise DataFormatError(sidecar, 1, "missing 'uncertainty': a number (absolute, SI), "
                              "'<number> <unit>' or '<p>%' (relative)")
    absolute, relative = parse_field(sidecar, text, "uncertainty",
                                     lambda: parse_uncertainty(meta["uncertainty"], dimension))
    if not FEED_FLOOR <= c0 < 1.0:
        raise DataFormatError(sidecar, line_of(text, "c0"), f"c0 = {c0:g} is outside "
                              f"[{FEED_FLOOR:g}, 1) (a smaller feed's I_d underflows)")
    if dimension == "fraction" and absolute >= 1.0:  # "2" meant as 2 %: σ = 2 on a fraction
        raise DataFormatError(sidecar, line_of(text, "uncertainty"), f"uncertainty "
                              f"{meta['uncertainty']!r} is σ = {absolute:g} on a value in "
                              "[0, 1] (a bare number is in the fraction itself, whatever "
                              "value_unit says): for percent points write e.g. '0.02', for a "
                              "relative one '2%'")

    has_csv = csv_path.exists()
    if "value" in meta:
        if has_csv or kind == "deposit" or sweep is not None:
            raise DataFormatError(sidecar, line_of(text, "value"), "'value' states one number "
                                  "of a scalar kind without sweep and without a CSV file")
        values = np.array([parse_field(sidecar, text, "value",
                                       lambda: _single_value(meta, dimension))])
        x, lines, data_path = None, [line_of(text, "value")], sidecar
    else:
        if not has_csv:
            raise DataFormatError(csv_path, 1, f"missing data file {csv_path.name} (or a "
                                  f"'value' in {sidecar.name})")
        if kind != "deposit" and sweep is None:
            raise DataFormatError(sidecar, 1, f"a CSV of {kind} values needs 'sweep': the "
                                  "control parameter in its first column")
        rows, lines = parse_csv(csv_path)
        _warn_repeated_rows(csv_path, rows, lines)
        x, values, data_path = rows[:, 0], rows[:, 1] * value_factor, csv_path
        x_unit = meta.get("x_unit", "x/L" if kind == "deposit" else None)
        if kind == "deposit" and x_unit not in ("x/L", "1", ""):
            if "L" not in conditions:
                raise DataFormatError(sidecar, line_of(text, "x_unit"),
                                      "x in a length unit needs the condition L")
            x = x * parse_field(sidecar, text, "x_unit",
                                lambda: unit_factor(x_unit, "length")) / conditions["L"]
        elif kind != "deposit" and x_unit is not None:
            x = x * parse_field(sidecar, text, "x_unit",
                                lambda: unit_factor(x_unit, CONDITION_DIMENSIONS[sweep]))
        check_rows(csv_path, lines, 1, x, "x/L" if kind == "deposit" else sweep,
                   unit_interval=kind == "deposit")
    what = {"deposit": "concentration", "intensity": "I_d"}.get(kind, kind)
    check_rows(data_path, lines, 2 if x is not None else "'value'", values, what,
               unit_interval=dimension == "fraction")
    if absolute == 0.0 and np.any(values == 0.0):  # σ = p % of 0: a point of infinite weight
        at = int(np.flatnonzero(values == 0.0)[0])
        raise DataFormatError(data_path, lines[at], f"{what} = 0 with a relative uncertainty "
                              f"({meta['uncertainty']}) has σ = 0: give an absolute "
                              "uncertainty (a number, or '<number> <unit>')")

    sigma = np.maximum(absolute, relative * np.abs(values)) * np.ones_like(values)
    small = np.flatnonzero(~(sigma >= sigma_floor(kind, values)))
    if small.size:  # 1e-320 passed as > 0 and ended as 'the misfit is not finite'
        at = int(small[0])
        raise DataFormatError(sidecar, line_of(text, "uncertainty"), f"uncertainty "
                              f"{meta['uncertainty']!r} gives σ = {sigma[at]:.3g} for {what} = "
                              f"{values[at]:g}"
                              + (f" ({data_path.name}, line {lines[at]})" if x is not None else "")
                              + f": σ must be at least {SIGMA_FLOOR:g} × |value|"
                              + (f" (for c and I_d at least {SIGMA_FLOOR:g})"
                                 if dimension == "fraction" else "")
                              + "; a smaller one is below the value's own rounding")

    observation = ObservationSet(
        name=sidecar.stem, kind=kind, conditions=conditions, sweep=sweep, x=x, values=values,
        sigma=sigma, species=species, c0=c0, synthetic=bool(meta.get("synthetic", False)),
        source=str(meta.get("source", "")), path=str(sidecar), uncertainty=meta["uncertainty"],
    )
    try:
        problem = _condition_problem(*observation.control_parameters())
    except ValueError as error:
        raise DataFormatError(sidecar, line_of(text, "conditions"), str(error)) from error
    if problem:
        index, message = problem
        where = (data_path, lines[index]) if sweep else (sidecar, line_of(text, "conditions"))
        raise DataFormatError(*where, message)
    for index, message in _implausible_conditions(observation):
        line = lines[index] if sweep else line_of(text, "conditions")
        warnings.warn(f"{data_path if sweep else sidecar}, line {line}: {message}",
                      stacklevel=3)
    return observation


def _warn_repeated_rows(path, rows, lines):
    """Warn at the first row that repeats an earlier one exactly (x and value): a point
    digitized or pasted twice counts twice in the fit's χ². Rows at one x with different
    values (a steep front, replicate runs) are data and pass without a word."""
    seen = {}
    for row, line in zip(map(tuple, rows), lines, strict=True):
        if row in seen:
            warnings.warn(f"{path}, line {line} repeats line {seen[row]} exactly "
                          f"({row[0]:g}, {row[1]:g}): the point counts twice in the fit "
                          "(delete one if it was digitized twice)", stacklevel=4)
            return
        seen[row] = line


def _implausible_conditions(observation) -> list[tuple[int, str]]:
    """``(index, message)`` of the first point of each kind of condition that looks like a unit
    slip (a diameter outside ``PLAUSIBLE_DIAMETER``, v_r or L far outside the validated range)
    or lies beyond the validated size ratio; an empty list where none does. A fit to such data
    converges to constants that absorb the slip (measured: v_r in mm/s read as m/s fitted
    with χ²/dof 1.3 and C_S = 13, the paper's 0.26), so the loader says so."""
    d_s, d_l, q, L = observation.control_parameters()
    alpha = np.deg2rad(observation.conditions.get("alpha_deg", DEFAULT_HEAP_ANGLE_DEG))
    v_r = q / (L * np.cos(alpha))  # NaN where L is not stated
    checks = [(d_s, PLAUSIBLE_DIAMETER, "d_s", "m", "diameters are in metres"),
              (d_l, PLAUSIBLE_DIAMETER, "d_l", "m", "diameters are in metres"),
              (v_r, PLAUSIBLE_RISE_VELOCITY, "the rise velocity v_r = q / (L cos α)", "m/s",
               "v_r is in m/s, q in m²/s; validated 0.1–100 mm/s"),
              (L, PLAUSIBLE_LAYER_LENGTH, "L", "m", "lengths are in metres; validated 0.1–30 m")]
    found = []
    for values, (low, high), name, unit, hint in checks:
        odd = np.flatnonzero((values < low) | (values > high))
        if odd.size:
            i = int(odd[0])
            found.append((i, f"{name} = {values[i]:g} {unit} is outside {low:g}–{high:g} "
                             f"{unit} ({hint}): a unit slip?"))
    ratio = d_l / d_s
    above = np.flatnonzero(ratio > SIZE_RATIO_VALIDATED)
    if above.size:
        i = int(above[0])
        found.append((i, f"size ratio R = d_l/d_s = {ratio[i]:.3g} is above "
                         f"{SIZE_RATIO_VALIDATED:g}: the percolation law |S| = C_S d_s ln R was "
                         "validated for 1/3 < R < 3 and is extrapolated"))
    return found


def _single_value(meta, dimension) -> float:
    """A sidecar's ``"value"`` in SI: a bare number (or number string) in ``value_unit`` where
    one is given, else SI; ``"<number> <unit>"`` in its own unit, which ``value_unit`` must then
    not also state."""
    raw, unit = meta["value"], meta.get("value_unit")
    if unit is None:
        return parse_quantity(raw, dimension)
    if isinstance(raw, str):
        try:
            float(raw)
        except ValueError:
            raise UnitError(f"{raw!r} carries its own unit and 'value_unit' is {unit!r}: give "
                            "the unit once, in 'value' or in 'value_unit'") from None
    return parse_quantity(raw, dimension, default_unit=unit)


def _condition_problem(d_s, d_l, q, L):
    """``(index, message)`` of the first point whose conditions break d_l ≥ d_s > 0, q > 0,
    L > 0 (L may be NaN: δ, D and |S| do not need it), or None."""
    bad = np.flatnonzero(~((d_s > 0) & (d_l >= d_s) & (q > 0) & ((L > 0) | np.isnan(L))))
    if not bad.size:
        return None
    i = int(bad[0])
    return i, (f"conditions need d_l ≥ d_s > 0, q > 0, L > 0; got d_s = {d_s[i]:g} m, "
               f"d_l = {d_l[i]:g} m, q = {q[i]:g} m²/s, L = {L[i]:g} m")


def load_observations(*paths) -> list[ObservationSet]:
    """Load observation sets from files or folders (a folder: every ``*.json`` sidecar in it,
    and in its subfolders, sorted by path). A CSV without a sidecar is an error.

    The file format is described in ``fits/README.md`` (and the docs' "Data format" page).

    Example:
        The data that ship with segjax (``fits/data``: the paper's Fig. 4 datum and synthetic
        sets at the paper's conditions):

        >>> import segjax
        >>> sets = segjax.load_observations(segjax.fitting.shipped_data_dir())
        >>> len(sets), sorted({s.kind for s in sets})
        (14, ['D', 'S', 'delta', 'deposit', 'intensity'])
        >>> sets[0].name, sets[0].kind
        ('fig4_percolation_length', 'S')
    """
    sets = []
    for path in paths:
        if not _is_path(path):
            raise ValueError("load_observations takes paths of observation files or folders; "
                             f"got {path!r}")
        path = Path(path)
        if path.is_dir():
            hidden = sorted(p for p in path.rglob("*.json") if _hidden_below(p, path))
            if hidden:  # e.g. .ipynb_checkpoints: copies that would count the data twice
                warnings.warn(f"{path}: {len(hidden)} sidecar(s) in hidden folders or files "
                              f"skipped (the first: {hidden[0]}); name a hidden set's path "
                              "to load it", stacklevel=2)
            for other in sorted(p for p in path.rglob("*") if not _hidden_below(p, path)):
                if other.suffix in (".json", ".csv") and not other.is_file():
                    # a named pipe was read, and waited for a writer, forever
                    raise DataFormatError(other, 1, not_regular(other))
                if other.suffix.lower() in (".json", ".csv") and other.suffix not in (".json",
                                                                                      ".csv"):
                    raise DataFormatError(other, 1, f"the suffix {other.suffix!r} is not read: "
                                          "observation files end in lower-case .json and .csv "
                                          "(rename it)")
            sidecars = []
            for sidecar in sorted(p for p in path.rglob("*.json") if not _hidden_below(p, path)):
                if is_fit_report(sidecar):  # a report written among the data: not data
                    warnings.warn(f"{sidecar}: a fit or posterior report, not an observation "
                                  "sidecar; skipped (keep reports out of data folders)",
                                  stacklevel=2)
                else:
                    sidecars.append(sidecar)
            orphans = sorted(p for p in path.rglob("*.csv")
                             if not p.with_suffix(".json").exists() and not _hidden_below(p, path))
            if orphans:
                load_observation_set(orphans[0])  # raises: names the missing sidecar
            if not sidecars:
                raise DataFormatError(path, 1, "no observation sets (*.json sidecars) in folder")
            sets.extend(load_observation_set(p) for p in sidecars)
        elif path.suffix in (".csv", ".json") and (path.exists()
                                                   or path.with_suffix(".json").exists()):
            sets.append(load_observation_set(path))
        elif path.suffix.lower() in (".csv", ".json") and path.exists():
            raise DataFormatError(path, 1, f"the suffix {path.suffix!r} is not read: observation "
                                  "files end in lower-case .json and .csv (rename it)")
        elif path.exists():
            raise DataFormatError(path, 1, "not an observation file (name.csv or name.json) or "
                                  "a folder of them")
        else:
            raise DataFormatError(path, 1, "no such observation file or folder")
    names = [s.name for s in sets]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        where = [s.path for s in sets if s.name == duplicates[0]]
        raise ValueError(f"observation sets must have distinct names; repeated: {duplicates} "
                         f"({duplicates[0]!r}: {', '.join(where)})")
    return sets


def _hidden_below(path: Path, folder: Path) -> bool:
    """Whether ``path`` or a folder between it and ``folder`` is hidden (a name with a dot)."""
    return any(part.startswith(".") for part in path.relative_to(folder).parts)


def _is_path(item) -> bool:
    return isinstance(item, str) or hasattr(item, "__fspath__")


_SI_UNITS = {"length": "SI: m", "area rate": "SI: m²/s", "velocity": "SI: m/s",
             "mass rate": "SI: kg/s", "density": "SI: kg/m³", "fraction": "a fraction: 0.6, not 60",
             "angle": "degrees"}
"""The unit of each condition's dimension in an :class:`ObservationSet` (for messages)."""


def _check_conditions(where, observation):
    """The conditions of a set built in Python: a dict of known conditions, each one finite
    number in SI units (unit strings are read from sidecar files only), with those the kind
    needs (:func:`missing_condition`)."""
    conditions = observation.conditions
    if not isinstance(conditions, dict):
        raise ValueError(f"{where}: conditions must be a dict of d_s, d_l, L and one of q, "
                         f"v_r, m_dot (SI); got {conditions!r}")
    for key, value in conditions.items():
        if key not in CONDITION_DIMENSIONS:
            raise ValueError(f"{where}: conditions: unknown condition {key!r} (known: "
                             f"{', '.join(CONDITION_DIMENSIONS)})")
        unit = _SI_UNITS[CONDITION_DIMENSIONS[key]]
        array = None if isinstance(value, (str, bytes)) else np.asarray(value)
        if array is None or array.ndim != 0 or array.dtype.kind not in "iuf":
            hint = ("; a string with a unit such as '1 mm' is read from sidecar files only"
                    if isinstance(value, str) else "; True and False are switches, not numbers"
                    if array is not None and array.dtype.kind == "b" else "")
            raise ValueError(f"{where}: conditions[{key!r}] must be a single number ({unit}"
                             f"{hint}); got {value!r}")
        if not np.isfinite(array):
            raise ValueError(f"{where}: conditions[{key!r}] must be a finite number ({unit}); "
                             f"got {value!r}")
    stated = set(conditions) | ({observation.sweep} if observation.sweep else set())
    found = missing_condition(stated, observation.kind)
    if found and found[2] in ("rho", "f", "T", "W"):
        raise ValueError(f"{where}: conditions lack {found[2]!r}: m_dot needs rho, f, T and W "
                         "(they give q, eq. 4)")
    if found and found[2]:
        raise ValueError(f"{where}: conditions lack {found[2]!r}; they need d_s, d_l, L and "
                         "one of q, v_r, m_dot (SI; L may be left out of a delta, D or S set "
                         "with q, which does not depend on it)")
    if found:
        raise ValueError(f"{where}: conditions: {found[1]}")


def checked_set(observation: ObservationSet) -> ObservationSet:
    """``observation`` with x, values and sigma as float arrays, after the checks that
    :func:`load_observation_set` makes of a file (for a set built in Python, e.g. with
    ``dataclasses.replace``); a ValueError names the set, the field and the value."""
    if not isinstance(observation, ObservationSet):
        raise ValueError(f"expected an ObservationSet (segjax.fitting.ObservationSet, or "
                         f"load_observations(...)); got {observation!r}")
    where = f"observation set {observation.name!r}"
    if observation.kind not in KINDS:
        raise ValueError(f"{where}: kind must be one of {', '.join(KINDS)}; "
                         f"got {observation.kind!r}")
    if observation.species not in ("small", "large"):
        raise ValueError(f"{where}: species must be 'small' or 'large'; "
                         f"got {observation.species!r}")
    if not (isinstance(observation.c0, (int, float, np.floating, np.integer))
            and not isinstance(observation.c0, bool) and FEED_FLOOR <= observation.c0 < 1.0):
        raise ValueError(f"{where}: c0 must be a number in [{FEED_FLOOR:g}, 1) (a smaller "
                         f"feed's I_d underflows); got {observation.c0!r}")

    def array(field, value):
        try:
            if isinstance(value, (str, bytes)) or np.asarray(value).dtype.kind not in "iuf":
                raise TypeError  # text or True/False are no numbers (NumPy takes "1", True)
            result = np.asarray(value, float)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: {field} must be an array of numbers; "
                             f"got {value!r}") from None
        if result.ndim != 1 or result.size == 0:
            raise ValueError(f"{where}: {field} must be a 1-D array of at least one number; "
                             f"got the shape {result.shape}")
        if not np.all(np.isfinite(result)):
            raise ValueError(f"{where}: {field} must be finite; got "
                             f"{result[~np.isfinite(result)][0]:g} at index "
                             f"{int(np.flatnonzero(~np.isfinite(result))[0])}")
        return result

    values = array("values", observation.values)
    fraction = KIND_DIMENSIONS[observation.kind] == "fraction"
    bad = np.flatnonzero(((values < 0.0) | (values > 1.0)) if fraction else ~(values > 0.0))
    if bad.size:
        rule = "in [0, 1]" if fraction else "> 0"
        raise ValueError(f"{where}: values of kind {observation.kind!r} must be {rule}; got "
                         f"{values[bad[0]]:g} at index {int(bad[0])}")
    sigma = array("sigma", np.broadcast_to(observation.sigma, values.shape)
                  if np.ndim(observation.sigma) == 0 else observation.sigma)
    if sigma.shape != values.shape:
        raise ValueError(f"{where}: sigma needs one entry per value ({values.size}); got "
                         f"{sigma.size}")
    small = np.flatnonzero(~(sigma > 0.0) | ~(sigma >= sigma_floor(observation.kind, values)))
    if small.size:  # 1e-320 passed as > 0 and ended as 'the misfit is not finite'
        at = int(small[0])
        raise ValueError(f"{where}: sigma must be > 0 and at least {SIGMA_FLOOR:g} × |value|"
                         + (f" (for c and I_d at least {SIGMA_FLOOR:g})" if fraction else "")
                         + f": a smaller σ is below the value's own rounding; got "
                         f"{sigma[at]:.3g} at index {at} (value {values[at]:g})")
    x = None if observation.x is None else array("x", observation.x)
    sweep = observation.sweep
    if observation.kind == "deposit" and x is None:
        raise ValueError(f"{where}: a deposit needs x (x/L of each value)")
    if x is not None and x.shape != values.shape:
        raise ValueError(f"{where}: x needs one entry per value ({values.size}); got {x.size}")
    if observation.kind == "deposit" and np.any((x < 0.0) | (x > 1.0)):
        raise ValueError(f"{where}: x/L of a deposit must be in [0, 1]; got "
                         f"{x[(x < 0.0) | (x > 1.0)][0]:g}")
    if sweep is not None and (observation.kind == "deposit" or sweep not in CONDITION_DIMENSIONS):
        raise ValueError(f"{where}: sweep must be None for a deposit, else one of "
                         f"{', '.join(CONDITION_DIMENSIONS)}; got {sweep!r}")
    if observation.kind != "deposit":
        if sweep is not None and x is None:
            raise ValueError(f"{where}: sweep {sweep!r} needs x, the swept values (one per "
                             f"value, SI); got x = None")
        if sweep is None and x is not None:
            raise ValueError(f"{where}: x holds swept values but sweep is None: name the "
                             "swept condition (sweep='q', ...), or give x = None for a single "
                             "value")
        if sweep is None and values.size != 1:
            raise ValueError(f"{where}: without a sweep a {observation.kind} set is a single "
                             f"value; got {values.size} values (give sweep and x, the swept "
                             "values, for several)")
    if sweep is not None and not np.all(x > 0.0):
        raise ValueError(f"{where}: the swept {sweep} (x) must be > 0; got {x[~(x > 0.0)][0]:g}")
    _check_conditions(where, observation)
    observation = dataclasses.replace(observation, x=x, values=values, sigma=sigma)
    try:
        problem = _condition_problem(*observation.control_parameters())
    except (TypeError, ValueError) as error:
        raise ValueError(f"{where}: conditions: {error}") from None
    if problem:
        raise ValueError(f"{where}: {problem[1]}")
    return observation


def gather_sets(observations) -> list[ObservationSet]:
    """:class:`ObservationSet` objects as given (checked: :func:`checked_set`), plus those
    loaded from paths (files or folders) among ``observations`` (a single path may be given
    alone); their names must be distinct (each set's residuals are filed under its name)."""
    if _is_path(observations) or isinstance(observations, ObservationSet):
        observations = [observations]
    try:
        items = list(observations)
    except TypeError:
        raise ValueError("observations must be observation sets, paths of observation files "
                         f"or folders, or a list of them; got {observations!r}") from None
    for item in items:
        if not (isinstance(item, ObservationSet) or _is_path(item)):
            raise ValueError("observations must be ObservationSet objects or paths of "
                             f"observation files or folders; got {item!r}")
    if not items:
        raise ValueError("observations is empty: give at least one observation set or path")
    sets = [checked_set(s) for s in items if isinstance(s, ObservationSet)]
    paths = [o for o in items if not isinstance(o, ObservationSet)]
    sets += load_observations(*paths) if paths else []
    names = [s.name for s in sets]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:  # the second set's residuals replaced the first's in the result and report
        raise ValueError(f"observation sets must have distinct names; repeated: {repeated} "
                         f"({names.count(repeated[0])} sets named {repeated[0]!r})")
    return sets
