"""Where benchmarks write: nothing is replaced without ``--overwrite``.

The table-printing benchmarks take ``--out FILE [--overwrite]`` (print the table, and write it
to FILE); the ones with figures write a fixed set of files into ``--out-dir``."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_out_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, help="also write the table to this Markdown file")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out")


def refuse_existing(parser: argparse.ArgumentParser, paths, overwrite: bool) -> None:
    """Stop (a usage error) before any work if one of ``paths`` exists and may not be
    replaced."""
    existing = [str(path) for path in paths if path.exists()]
    if existing and not overwrite:
        parser.error(f"output exists: {', '.join(existing)}; pass --overwrite to replace it")


def refuse_existing_out(parser: argparse.ArgumentParser, args) -> None:
    """:func:`refuse_existing` for the ``--out`` option."""
    refuse_existing(parser, [] if args.out is None else [args.out], args.overwrite)


def emit(text: str, out: Path | None) -> None:
    """Print ``text``; also write it to ``out`` if given."""
    print(text)
    if out is not None:
        from segjax._atomic import write_text

        out.parent.mkdir(parents=True, exist_ok=True)
        write_text(out, text, overwrite=True)  # atomic; refuse_existing checked before work
        print(f"written to {out}")


def share(fraction: float) -> str:
    """A fraction as a percentage for a table: whole percents, but never "100%" or "0%" for a
    share that is not all or nothing (1596 of 1600 is "99.8%", not "100%")."""
    if fraction != fraction:  # NaN
        return "–"
    text = f"{fraction:.0%}"
    if (text == "100%" and fraction < 1.0) or (text == "0%" and fraction > 0.0):
        text = f"{fraction:.1%}"
        if text == "100.0%":
            text = ">99.9%"
        elif text == "0.0%":
            text = "<0.1%"
    return text
