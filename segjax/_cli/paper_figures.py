"""The figures of ``segjax paper``: each figure function of ``segjax.plotting``, as PNG.

The figures themselves are library functions (``segjax.plotting.figure7`` …); this module
only decides which of them the paper reproduction writes, and where.
"""

from __future__ import annotations

import pathlib

from tqdm.auto import tqdm

from .. import plotting
from .._atomic import save_figure

FIGURE_NAMES = ("figure7", "figure8", "figure9", "figure10a", "figure10b", "figure11",
                "figure_lambda_pe")
"""The functions of ``segjax.plotting`` that ``segjax paper`` draws, in the report's order."""


def write_paper_figures(out_dir, *, quick=False, overwrite=False,
                        progress=True) -> list[pathlib.Path]:
    """Write the figures of :data:`FIGURE_NAMES` as ``<out_dir>/<name>.png``; return the paths.

    Existing files are refused (``FileExistsError``, before anything is computed) unless
    ``overwrite=True``. ``quick`` draws the coarse versions.
    """
    out = pathlib.Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"out_dir must be a directory; got the file {str(out)!r}")
    paths = [out / f"{name}.png" for name in FIGURE_NAMES]
    existing = [str(p) for p in paths if p.exists()]
    if existing and not overwrite:
        raise FileExistsError(f"refusing to overwrite {', '.join(existing)}; "
                              "pass overwrite=True to replace them")
    out.mkdir(parents=True, exist_ok=True)
    for name, path in tqdm(list(zip(FIGURE_NAMES, paths, strict=True)), desc="figures",
                           disable=not progress):
        fig = getattr(plotting, name)(quick=quick)
        save_figure(fig, path, overwrite=overwrite, dpi=150)  # atomic: never a partial PNG
    return paths
