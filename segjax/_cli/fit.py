"""``segjax fit``: observation files in (``fits/README.md``), a fit report out.

    segjax fit fits/data --out my-fit
    segjax fit run1.csv run2.csv delta.json --fix C_delta --out my-fit

Each path is an observation set (``name.csv`` + ``name.json`` sidecar, either named) or a
folder of them. The fit is ``segjax.fitting.fit``; the report (``fit_report.json`` and
``fit_report.png``: constants ± standard errors, the Gauss–Newton eigen-analysis, residuals,
data against model) is written by ``segjax.fitting``'s report writer. With concentration data
alone the constants are determined only up to (C_S, C_δ, C_D) → (a² C_S, a C_δ, a³ C_D): the
fit then warns and names the direction; add δ, D or |S| data or hold a constant (``--fix``).
"""

from __future__ import annotations

import sys
from pathlib import Path

from .._units import UnitError, integer, number, parse_number
from .common import (
    CommandError,
    UsageError,
    add_constants_option,
    add_grid_options,
    constants_from,
    grid_from,
    grid_options_given,
    out_folder,
)


def add_fit_parser(commands):
    fit = commands.add_parser(
        "fit", help="refit the five constants to data files; a report out",
        description="Fit the five scaling constants (C_S, C_delta, beta_delta, C_D, beta_D) to "
                    "observation sets (fits/README.md describes the files) and write "
                    "fit_report.json and fit_report.png into DIR. Concentration data alone "
                    "determine the constants only up to (C_S, C_delta, C_D) -> (a^2 C_S, "
                    "a C_delta, a^3 C_D): the fit then warns and names the direction; add "
                    "delta, D or |S| data, or hold a constant with --fix.",
        epilog="Example: segjax fit fits/data --out my-fit")
    fit.add_argument("paths", nargs="+", metavar="PATH",
                     help="observation files (name.csv / name.json) or folders of them")
    fit.add_argument("--out", default="segjax-fit", metavar="DIR",
                     help="report folder (default: segjax-fit)")
    fit.add_argument("--name", default="fit_report", help="report file stem (fit_report)")
    fit.add_argument("--fix", action="append", metavar="NAME[=VALUE]",
                     help="hold a constant (at its initial value, or VALUE); repeatable")
    add_constants_option(fit, "initial guess of the constants (default: the paper's): "
                              "'C_S=0.3,beta_D=1.4' or a JSON file")
    fit.add_argument("--optimizer", choices=("lbfgs", "adam"), default="lbfgs")
    fit.add_argument("--max-steps", type=integer, default=200, metavar="N",
                     help="most optimizer steps (200)")
    fit.add_argument("--restarts", type=integer, default=0, metavar="N",
                     help="extra random starts around the initial guess (0)")
    fit.add_argument("--seed", type=integer, default=0, help="seed of the restarts (0)")
    add_grid_options(fit)
    fit.add_argument("--refined-grid", action="store_true",
                     help="choose the forward model's grids by refinement: each solved "
                          "condition on the coarsest grid that gives it an estimated I_d error "
                          "within 1e-3 (and a condition with a profile a deposit within 2e-3 "
                          "in L1), at the initial constants and at the optimum (for data "
                          "beyond the paper's band; not with the other grid options)")
    fit.add_argument("--table", action="store_true",
                     help="read the model's I_d off the shipped table of converged solves "
                          "(segjax.tabulated_intensity: no solve) for I_d, delta, D and S data "
                          "inside its domain (Λ 1e-2..1e2, Pe 1..1e3, c0 0.1..0.9; no deposit "
                          "data; not with the grid options; with --posterior the sampler "
                          "runs on the table too)")
    bayes = fit.add_argument_group("posterior (needs segjax[bayes])")
    bayes.add_argument("--posterior", action="store_true",
                       help="also sample the posterior (NUTS) and write its report, corner plot "
                            "and predictive bands")
    bayes.add_argument("--chains", type=integer, metavar="N", help="chains (4)")
    bayes.add_argument("--draws", type=integer, metavar="N", help="draws per chain (1000)")
    bayes.add_argument("--warmup", type=integer, metavar="N",
                       help="adaptation steps per chain (300)")
    bayes.add_argument("--prior-width", type=number, metavar="S",
                       help="log-width of the default log-normal prior, around the paper's "
                            "constants (1.0: a factor e at one standard deviation)")
    fit.add_argument("--overwrite", action="store_true", help="replace an existing report")
    fit.add_argument("--no-progress", action="store_true", help="no progress bar")
    fit.set_defaults(handler=run_fit)


def _fixed(specs):
    if not specs:
        return None
    fixed = {}
    for spec in specs:
        name, equals, value = spec.partition("=")
        name = name.strip()
        if name in fixed:
            raise CommandError(f"--fix {name} is given twice")
        if not equals:
            fixed[name] = None
            continue
        try:
            fixed[name] = parse_number(value)
        except UnitError:
            raise CommandError(f"--fix {spec}: {value!r} is not a number") from None
    return fixed


POSTERIOR_DEFAULTS = {"chains": 4, "draws": 1000, "warmup": 300, "prior_width": 1.0}
"""The sampler options of ``fit --posterior`` and their defaults."""


def _posterior_options(args):
    """Fill in the sampler options; given without ``--posterior`` they would do nothing."""
    given = [name for name in POSTERIOR_DEFAULTS if getattr(args, name) is not None]
    if given and not args.posterior:
        options = ", ".join("--" + name.replace("_", "-") for name in given)
        raise UsageError(f"{options} {'sets' if len(given) == 1 else 'set'} the posterior "
                         "sampler: add --posterior (or leave out the option)")
    for name, default in POSTERIOR_DEFAULTS.items():
        if getattr(args, name) is None:
            setattr(args, name, default)
    if args.posterior:
        _check_sampler_options(args)


SAMPLER_OPTIONS = {"num_chains": "--chains", "num_samples": "--draws", "num_warmup": "--warmup",
                   "log_width": "--prior-width"}
"""The sampler's parameter names and the options that set them."""


def _check_sampler_options(args):
    """The sampler's own checks of --chains, --draws, --warmup and --prior-width, made before
    the fit writes its report (a value the sampler refuses ended the run after the fit, and
    the corrected rerun met the report just written), named by the options."""
    from ..fitting._posterior import check_sampler
    from ..fitting._priors import default_priors

    try:
        check_sampler(args.chains, args.draws, args.warmup)
        default_priors(args.prior_width)
    except ValueError as error:
        name = str(error).split(" ", 1)[0]
        raise CommandError(f"{SAMPLER_OPTIONS.get(name, name)}: {error}") from None


def run_fit(args):
    _posterior_options(args)
    from .. import fitting
    from ..fitting._report import check_writable, report_paths, write_report

    out_dir = out_folder(args.out)
    if out_dir.exists() and not out_dir.is_dir():
        raise ValueError(f"--out {out_dir} exists and is not a folder")
    try:
        paths = report_paths(out_dir, args.name)
    except ValueError as error:
        raise CommandError(f"--name: {error}") from None
    for data in map(Path, args.paths):  # a report among the data would be read as data
        if data.is_dir() and (out_dir.resolve() == data.resolve()
                              or data.resolve() in out_dir.resolve().parents):
            raise CommandError(f"--out {out_dir} is inside the data folder {data}: the next "
                               "fit of that folder would read the report as data; choose "
                               "another --out")
        if (not data.is_dir() and (data.exists() or data.with_suffix(".json").exists())
                and out_dir.resolve() == data.resolve().parent):
            raise CommandError(f"--out {out_dir} is the data folder of {data}: the next fit "
                               "of that folder would read the report as data; choose another "
                               "--out")
    # Every file the run writes, checked before any work (a folder, a dangling link, /proc
    # failed after the fit, minutes in).
    check_writable(paths, args.overwrite, option="--out")
    if args.posterior:
        from ..fitting._posterior import _blackjax
        from ..fitting._posterior_report import posterior_paths

        check_writable(posterior_paths(out_dir), args.overwrite, option="--out")
        try:  # the install command, before any work, when BlackJAX is missing
            _blackjax()
        except ImportError as error:
            raise CommandError(str(error)) from None
    grid = grid_from(args)
    if args.refined_grid and args.table:
        raise UsageError("--refined-grid and --table are two models: give one")
    flag = "--refined-grid" if args.refined_grid else "--table" if args.table else None
    if flag is not None:  # a model that the fit chooses: no grid of the user's
        if grid_options_given(args):
            raise UsageError(f"{flag} chooses the model itself; give no grid option with it")
        if args.posterior and args.refined_grid:
            raise UsageError(f"{flag} and --posterior do not go together (the sampler runs "
                             "on one small grid, or on the table with --table)")
        grid = "refined" if args.refined_grid else "table"
    sets = fitting.load_observations(*args.paths)
    print(f"{len(sets)} observation sets: "
          + ", ".join(f"{s.name} ({s.kind}, {s.num_points})" for s in sets))
    result = fitting.fit(
        sets, initial=constants_from(args.constants), fixed=_fixed(args.fix),
        optimizer=args.optimizer, max_steps=args.max_steps, restarts=args.restarts,
        seed=args.seed, grid=grid, progress=not args.no_progress,
    )
    paths = write_report(result, sets, out_dir, name=args.name, overwrite=args.overwrite,
                         extra={"inputs": [str(p) for p in args.paths]})
    print(result.summary())
    for path in paths:
        print(f"written: {path}")
    print(f"use them: segjax solve ... --constants {paths[0]}")
    if args.posterior:
        _posterior(args, sets, result, out_dir)
    else:
        from ..fitting._posterior_report import posterior_paths

        stale = [path for path in posterior_paths(out_dir) if path.exists()]
        if stale:  # not this fit's: say so, so that the folder is not read as one run
            print(f"note: {', '.join(map(str, stale))} {'is' if len(stale) == 1 else 'are'} "
                  "from an earlier run with --posterior, not from this fit (left as "
                  "they were)", file=sys.stderr)
    return 0


def _posterior(args, sets, result, out_dir):
    from .. import fitting
    from ..fitting._posterior_report import write_posterior_report
    from ..fitting._shipped import FIG7_CASES

    explicit_grid = (args.num_x is not None or args.num_z is not None or args.accurate
                     or args.stiff or args.table)  # --table: the fit's table, as it is
    grid = result.grid if explicit_grid else fitting.POSTERIOR_GRID
    if not explicit_grid:
        # The sampler starts at the optimum on its own grid: refit there from the fit just
        # made (itself started from --constants), not from the paper's constants.
        result = fitting.fit(sets, initial=result.constants, fixed=_fixed(args.fix),
                             optimizer=args.optimizer, max_steps=args.max_steps, grid=grid,
                             progress=not args.no_progress)
    posterior = fitting.sample_posterior(
        sets, priors=fitting.default_priors(args.prior_width), num_chains=args.chains,
        num_samples=args.draws, num_warmup=args.warmup, fixed=_fixed(args.fix), grid=grid,
        seed=args.seed, fit_result=result, progress=not args.no_progress)
    paths = write_posterior_report(posterior, sets, out_dir, overwrite=args.overwrite,
                                   intensity_cases=FIG7_CASES,
                                   extra={"inputs": [str(p) for p in args.paths]})
    print(posterior.summary())
    for path in paths:
        print(f"written: {path}")
