"""The ``--out FILE [--overwrite]`` option of the table-printing benchmarks: print the table,
and write it to FILE, which is replaced only with ``--overwrite``."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_out_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, help="also write the table to this Markdown file")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out")


def refuse_existing_out(parser: argparse.ArgumentParser, args) -> None:
    """Stop (a usage error) before any work if ``--out`` exists and may not be replaced."""
    if args.out is not None and args.out.exists() and not args.overwrite:
        parser.error(f"--out {args.out} exists; pass --overwrite to replace it")


def emit(text: str, out: Path | None) -> None:
    """Print ``text``; also write it to ``out`` if given."""
    print(text)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
        print(f"written to {out}")
