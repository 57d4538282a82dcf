"""segjax.configure_cpu: the XLA flags it sets exist in this jax, and change no result."""

import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

import segjax
from segjax._cpu import CODEGEN_FLAGS, cpu_flags

ROOT = Path(__file__).resolve().parents[1]

_CHILD = """
import json
import segjax
import numpy as np
applied = segjax.configure_cpu(2)
import jax
lam = np.array([0.05, 0.83, 3.0, 10.0, 30.0])
pe = np.array([5.0, 19.4, 50.0, 100.0, 1000.0])
values = segjax.intensity(lam, pe, warn=False)
front = segjax.Grid(grading="front")
slope = jax.grad(lambda a: segjax.intensity(a, 19.4, grid=front, warn=False))(0.83)
print(json.dumps({"applied": applied, "devices": jax.device_count(),
                  "intensity": np.asarray(values).tolist(), "front_slope": float(slope)}))
"""


def test_configured_process_has_all_devices_and_the_same_results():
    """Also a gradient on front stations: with the code-generation flags its compile took over
    ten minutes (the station inversion unrolled; the timeout fails it), now seconds."""
    env = {key: value for key, value in os.environ.items() if key != "XLA_FLAGS"}
    run = subprocess.run([sys.executable, "-c", _CHILD], env=env, cwd=ROOT, check=True,
                         capture_output=True, text=True, timeout=300)
    child = json.loads(run.stdout.strip().splitlines()[-1])
    assert child["applied"] is True
    assert child["devices"] == 2
    lam = np.array([0.05, 0.83, 3.0, 10.0, 30.0])
    pe = np.array([5.0, 19.4, 50.0, 100.0, 1000.0])
    here = np.asarray(segjax.intensity(lam, pe, warn=False))
    # Stiff cases included: a different code generation may round differently, but the
    # safeguard's decisions and the results must stay the same.
    np.testing.assert_allclose(child["intensity"], here, rtol=0, atol=1e-12)
    front = segjax.Grid(grading="front")
    slope = jax.grad(lambda a: segjax.intensity(a, 19.4, grid=front, warn=False))(0.83)
    np.testing.assert_allclose(child["front_slope"], float(slope), rtol=1e-10)


def test_flags_keep_what_the_user_set():
    flags = cpu_flags(4, current="--xla_force_host_platform_device_count=8 --foo=1")
    assert "--xla_force_host_platform_device_count=8" in flags.split()
    assert "--xla_force_host_platform_device_count=4" not in flags.split()
    assert "--foo=1" in flags.split()
    assert all(flag in flags.split() for flag in CODEGEN_FLAGS)
    assert cpu_flags(3, codegen=False) == "--xla_force_host_platform_device_count=3"


def test_too_late_warns_and_changes_nothing(monkeypatch):
    segjax.intensity(0.5, 5.0, warn=False)  # the backend has started in this process
    monkeypatch.setenv("XLA_FLAGS", "--keep")
    with pytest.warns(UserWarning, match="no effect"):
        assert segjax.configure_cpu(2) is False
    assert os.environ["XLA_FLAGS"] == "--keep"


@pytest.mark.parametrize("devices", [0, -1, 1.5, True, "2"])
def test_bad_device_count_names_the_parameter(devices):
    with pytest.raises(ValueError, match="devices must be a positive integer"):
        cpu_flags(devices)


def test_command_line_runs_configured_and_agrees_with_the_library():
    # The `segjax` command configures the CPU itself (a fresh process: the only place the
    # flags can take effect); its I_d must be the library's.
    env = {key: value for key, value in os.environ.items() if key != "XLA_FLAGS"}
    code = ("import sys, jax; from segjax.cli import main; rc = main(sys.argv[1:]); "
            "print('DEVICES', jax.device_count()); sys.exit(rc)")
    run = subprocess.run([sys.executable, "-c", code, "solve", "--lam", "0.83", "--pe", "19.4",
                          "--json"], env=env, cwd=ROOT, capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr
    body, devices = run.stdout.rsplit("DEVICES", 1)
    assert int(devices) == (os.cpu_count() or 1)
    result = json.loads(body)
    expected = float(segjax.intensity(0.83, 19.4, warn=False))
    assert abs(result["intensity"] - expected) < 1e-12
