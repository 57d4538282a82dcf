"""The multi-process path of ``phase_map``: two local CPU processes joined by
``jax.distributed`` (a coordinator on localhost, gloo collectives) shard one map between them,
and every point equals the one-process map.

Each column is marched on its own, so the only difference the sharding may make is the
vectorisation of a chunk: agreement is asked to 1e-13.
"""

import os
import socket
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np

import segjax

WORKER = Path(__file__).with_name("distributed_worker.py")


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("localhost", 0))
        return probe.getsockname()[1]


def test_two_process_map_equals_one_process_map(tmp_path):
    out, port = tmp_path / "map.npz", _free_port()
    env = {**os.environ, "PYTHONPATH": str(WORKER.parents[1]), "JAX_PLATFORMS": "cpu",
           "XLA_FLAGS": "--xla_force_host_platform_device_count=1"}
    workers = [subprocess.Popen([sys.executable, str(WORKER), str(i), "2", str(port), str(out)],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
               for i in range(2)]
    logs = []
    try:
        for worker in workers:
            logs.append(worker.communicate(timeout=240)[0].decode(errors="replace"))
    finally:
        for worker in workers:
            worker.kill()
    assert all(w.returncode == 0 for w in workers), "\n".join(log[-2000:] for log in logs)
    sharded = np.load(out)
    assert int(sharded["processes"]) == 2 and int(sharded["devices"]) == 2

    lam, pe = np.geomspace(0.1, 3.0, 5), np.geomspace(2.0, 40.0, 7)
    grid = segjax.Grid(num_x=48, num_z=24, safeguard=False)
    alone = segjax.phase_map("lam", lam, "pe", pe, grid=grid, chunk_size=16,
                             devices=jax.devices()[:1], progress=False)
    np.testing.assert_allclose(sharded["intensity"], alone.intensity, rtol=0, atol=1e-13)
    np.testing.assert_array_equal(sharded["resolved"], alone.resolved)
    assert np.all(np.isfinite(alone.intensity)) and np.ptp(alone.intensity) > 0.1
