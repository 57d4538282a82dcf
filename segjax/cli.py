"""The ``segjax`` command's entry point (``segjax.cli:main``).

The command line lives in :mod:`segjax._cli`: ``main`` parses and dispatches, one module per
subcommand (``solve``, ``phase``, ``fit``, ``bench``) and the paper reproduction (``paper``,
``paper_report``). It is a consumer of the library API; nothing of the model lives there.
"""

from ._cli.main import main as main

__all__ = ["main"]
