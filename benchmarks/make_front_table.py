"""Make the table of the front stations' cluster, ``segjax/data/front_table.npz``
(``segjax._front_table``).

At every node of the table (1/8 decade in |Λ| over [1e-4, 1e4] and in Pe over [1e-2, 1e6],
17 feeds uniform in logit c0 over [0.01, 0.99]: 71 825 heaps) the two coarse pre-passes of
``Grid(grading="front")`` measure the deposit front's position, width and drop
(``segjax._solve.prepass_front``, float64, not rounded), in batches of ``--batch`` heaps.
The file holds them with the nodes, the solver fingerprint of the code that measured them
(``solver_fingerprint(tables=False)``) and this command; it is not replaced without
``--overwrite``.

    python benchmarks/make_front_table.py [--overwrite] [--batch 4096]
"""

from __future__ import annotations

import argparse
import io
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from _fingerprint import solver_fingerprint

from segjax import Grid
from segjax._atomic import Staged, check_free
from segjax._front_table import FEED_NODES, LOG_LAM_NODES, LOG_PE_NODES
from segjax._numerics import Physics
from segjax._solve import prepass_front

jax.config.update("jax_enable_x64", True)

TARGET = Path(__file__).resolve().parents[1] / "segjax" / "data" / "front_table.npz"


def measure(lam, pe, c0, batch):
    """(position, width, drop) of the pre-passes at flat (Λ, Pe, c0), in batches."""
    grid = Grid(grading="front")
    run = jax.jit(lambda lam, pe, c0: prepass_front(Physics(lam, 1.0 / pe, c0), grid))
    parts = []
    for start in range(0, lam.size, batch):
        chunk = [np.pad(a[start:start + batch], (0, max(0, start + batch - a.size)),
                        mode="edge") for a in (lam, pe, c0)]
        values = run(*(jnp.asarray(a) for a in chunk))
        parts.append(np.stack([np.asarray(v) for v in values])[:, :min(batch, lam.size - start)])
        print(f"  {min(start + batch, lam.size)} of {lam.size} heaps", flush=True)
    return np.concatenate(parts, axis=1)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--overwrite", action="store_true", help="replace the existing table")
    parser.add_argument("--batch", type=int, default=4096, help="heaps per compiled batch")
    args = parser.parse_args(argv)
    check_free([TARGET], args.overwrite)
    lam, pe, c0 = np.meshgrid(10.0**LOG_LAM_NODES, 10.0**LOG_PE_NODES, FEED_NODES,
                              indexing="ij")
    shape = lam.shape
    start = time.perf_counter()
    position, width, drop = measure(lam.ravel(), pe.ravel(), c0.ravel(), args.batch)
    seconds = time.perf_counter() - start
    print(f"measured {lam.size} heaps in {seconds:.0f} s; {int(np.sum(drop > 0))} with a front")
    buffer = io.BytesIO()
    np.savez_compressed(buffer, log_lam=LOG_LAM_NODES, log_pe=LOG_PE_NODES, c0=FEED_NODES,
                        position=position.reshape(shape).astype(np.float32),
                        width=width.reshape(shape).astype(np.float32),
                        drop=drop.reshape(shape).astype(np.float32),
                        fingerprint=solver_fingerprint(tables=False),
                        command="python benchmarks/make_front_table.py" + (
                            " --overwrite" if args.overwrite else ""),
                        seconds=seconds)
    with Staged(args.overwrite) as stage:
        stage.path(TARGET).write_bytes(buffer.getvalue())
        stage.commit()
    print(f"written to {TARGET}")


if __name__ == "__main__":
    main()
