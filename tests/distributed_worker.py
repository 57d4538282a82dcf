"""One process of a multi-process phase map (run by tests/test_distributed.py, not by pytest).

    python tests/distributed_worker.py PROCESS_ID NUM_PROCESSES PORT OUT.npz

Each process joins a ``jax.distributed`` cluster on localhost (CPU, gloo collectives), computes
the same small phase map sharded over the devices of all processes, and process 0 saves it.
"""

import os
import sys

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402

jax.config.update("jax_cpu_collectives_implementation", "gloo")


def main(argv):
    process_id, num_processes, port, out = int(argv[0]), int(argv[1]), int(argv[2]), argv[3]
    jax.distributed.initialize(coordinator_address=f"localhost:{port}",
                               num_processes=num_processes, process_id=process_id,
                               initialization_timeout=60)
    import numpy as np

    import segjax

    assert jax.process_count() == num_processes and jax.device_count() >= num_processes
    lam, pe = np.geomspace(0.1, 3.0, 5), np.geomspace(2.0, 40.0, 7)
    grid = segjax.Grid(num_x=48, num_z=24, safeguard=False)  # compiles in half the time
    result = segjax.phase_map("lam", lam, "pe", pe, grid=grid, chunk_size=16, progress=False)
    if process_id == 0:
        np.savez(out, intensity=result.intensity, resolved=result.resolved,
                 devices=jax.device_count(), processes=jax.process_count())
    jax.distributed.shutdown()


if __name__ == "__main__":
    main(sys.argv[1:])
