"""``segjax phase``: placeholder until segjax._phase lands."""

from __future__ import annotations


def add_phase_parser(commands, add_grid_options, add_constants_option):
    phase = commands.add_parser("phase", help="I_d map or contour")
    phase.set_defaults(handler=lambda args: 0)
