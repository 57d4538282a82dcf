"""``segjax fit``: placeholder until segjax.fitting lands."""

from __future__ import annotations


def add_fit_parser(commands):
    fit = commands.add_parser("fit", help="refit the constants")
    fit.set_defaults(handler=lambda args: 0)
