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
    flow_rate_from_mass_feed,
    flow_rate_from_rise_velocity,
)
from ._files import (
    DataFormatError,
    check_rows,
    is_fit_report,
    line_of,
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
        try:
            conditions[key] = parse_quantity(value, CONDITION_DIMENSIONS[key])
        except UnitError as error:
            raise DataFormatError(path, line, f"condition {key}: {error}") from error
    stated = set(conditions) | ({sweep} if sweep else set())
    # δ, D and |S| do not depend on L; it is needed only to turn v_r or ṁ into q.
    needs_length = kind in ("deposit", "intensity") or "q" not in stated
    for key in ("d_s", "d_l", "L") if needs_length else ("d_s", "d_l"):
        if key not in stated:
            raise DataFormatError(path, line_of(text, "conditions"), f"missing condition {key!r}")
    rates = [k for k in ("q", "v_r", "m_dot") if k in stated]
    if len(rates) != 1:
        raise DataFormatError(path, line_of(text, "conditions"),
                              f"give exactly one of q, v_r, m_dot (found {rates or 'none'})")
    if "m_dot" in stated:
        for key in ("rho", "f", "T", "W"):
            if key not in stated:
                raise DataFormatError(path, line_of(text, "m_dot"),
                                      f"m_dot needs {key!r} (rho, f, T, W give q, eq. 4)")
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
    if not 0.0 < c0 < 1.0:
        raise DataFormatError(sidecar, line_of(text, "c0"), f"c0 = {c0:g} is outside (0, 1)")

    has_csv = csv_path.exists()
    if "value" in meta:
        if has_csv or kind == "deposit" or sweep is not None:
            raise DataFormatError(sidecar, line_of(text, "value"), "'value' states one number "
                                  "of a scalar kind without sweep and without a CSV file")
        values = np.array([parse_field(sidecar, text, "value",
                                       lambda: parse_quantity(meta["value"], dimension))])
        x, lines, data_path = None, [line_of(text, "value")], sidecar
    else:
        if not has_csv:
            raise DataFormatError(csv_path, 1, f"missing data file {csv_path.name} (or a "
                                  f"'value' in {sidecar.name})")
        if kind != "deposit" and sweep is None:
            raise DataFormatError(sidecar, 1, f"a CSV of {kind} values needs 'sweep': the "
                                  "control parameter in its first column")
        rows, lines = parse_csv(csv_path)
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
    check_rows(data_path, lines, 2, values, what, unit_interval=dimension == "fraction")

    observation = ObservationSet(
        name=sidecar.stem, kind=kind, conditions=conditions, sweep=sweep, x=x, values=values,
        sigma=np.maximum(absolute, relative * np.abs(values)) * np.ones_like(values),
        species=species, c0=c0, synthetic=bool(meta.get("synthetic", False)),
        source=str(meta.get("source", "")), path=str(sidecar), uncertainty=meta["uncertainty"],
    )
    try:
        d_s, d_l, q, L = observation.control_parameters()
        bad = np.flatnonzero(~((d_s > 0) & (d_l >= d_s) & (q > 0) & ((L > 0) | np.isnan(L))))
    except ValueError as error:
        raise DataFormatError(sidecar, line_of(text, "conditions"), str(error)) from error
    if bad.size:
        where = (data_path, lines[bad[0]]) if sweep else (sidecar, line_of(text, "conditions"))
        raise DataFormatError(*where,
                              "conditions need d_l ≥ d_s > 0, q > 0, L > 0; got d_s = "
                              f"{d_s[bad[0]]:g} m, d_l = {d_l[bad[0]]:g} m, q = {q[bad[0]]:g} "
                              f"m²/s, L = {L[bad[0]]:g} m")
    return observation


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
        path = Path(path)
        if path.is_dir():
            for other in sorted(path.rglob("*")):
                if other.suffix.lower() in (".json", ".csv") and other.suffix not in (".json",
                                                                                      ".csv"):
                    raise DataFormatError(other, 1, f"the suffix {other.suffix!r} is not read: "
                                          "observation files end in lower-case .json and .csv "
                                          "(rename it)")
            sidecars = []
            for sidecar in sorted(path.rglob("*.json")):
                if is_fit_report(sidecar):  # a report written among the data: not data
                    warnings.warn(f"{sidecar}: a fit report, not an observation sidecar; "
                                  "skipped (keep reports out of data folders)", stacklevel=2)
                else:
                    sidecars.append(sidecar)
            orphans = sorted(p for p in path.rglob("*.csv") if not p.with_suffix(".json").exists())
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
        raise ValueError(f"observation sets must have distinct names; repeated: {duplicates}")
    return sets


def gather_sets(observations) -> list[ObservationSet]:
    """:class:`ObservationSet` objects as given, plus those loaded from paths (files or
    folders) among ``observations`` (a single path may be given alone)."""
    if isinstance(observations, (str, bytes)) or hasattr(observations, "__fspath__"):
        observations = [observations]
    sets = [s for s in observations if isinstance(s, ObservationSet)]
    paths = [o for o in observations if not isinstance(o, ObservationSet)]
    return sets + (load_observations(*paths) if paths else [])
