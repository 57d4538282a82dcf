"""The ``segjax`` command line and the reproduction of the paper, over the public API.

``main`` (the entry point, re-exported as ``segjax.cli.main``), ``common`` (errors, exit codes,
output paths), one module per subcommand (``solve``, ``phase``, ``fit``, ``bench``) and the
paper reproduction (``paper``: the cases and the run; ``paper_report``: its Markdown report).
Imports run one way: this package imports the library; the library never imports it.
"""
