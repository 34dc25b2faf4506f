"""Beyond one machine (issue 13): two processes on localhost, joined by
`jax.distributed.initialize` with CPU (gloo) collectives, run one sweep; each process gets the
whole result, equal bit for bit to a one-process run (the lane engine's members do not depend on
their neighbours, the device count or the process that ran them)."""

import os
import socket
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import gearjax as gj

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

WORKER = textwrap.dedent("""
    import sys
    import jax
    rank, port, out = int(sys.argv[1]), sys.argv[2], sys.argv[3]
    jax.config.update("jax_enable_x64", True)
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator_address=f"localhost:{port}", num_processes=2,
                               process_id=rank)
    import numpy as np
    import gearjax as gj
    assert jax.process_count() == 2 and len(jax.devices()) > len(jax.local_devices())
    model = gj.SatoModel(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0)
    res = gj.sweep(model, {"nu": np.linspace(1.3, 2.4, 7)}, np.zeros(2), 2, 3, progress=False,
                   lyapunov=True, n_blocks=2, chunk_size=4)
    # One member on two processes: one of them has nothing to run.
    single = gj.sweep(model, {"nu": [1.7]}, np.zeros(2), 2, 3, progress=False)
    np.savez(f"{out}/rank{rank}.npz", ys=res.ys, exponents=res.exponents, status=res.status,
             num_steps=res.num_steps, single=single.ys)
""")


def _free_port():
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_two_processes_run_one_sweep_equal_to_one_process(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES")}
    env.update(PYTHONPATH=ROOT, GEARJAX_CPU_DEVICES="1")
    port = str(_free_port())
    procs = [subprocess.Popen([sys.executable, "-c", WORKER, str(r), port, str(tmp_path)],
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True) for r in range(2)]
    logs = [p.communicate(timeout=300)[0] for p in procs]
    for p, log in zip(procs, logs):
        assert p.returncode == 0, log[-3000:]
    model = gj.SatoModel(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0)
    one = gj.sweep(model, {"nu": np.linspace(1.3, 2.4, 7)}, np.zeros(2), 2, 3, progress=False,
                   lyapunov=True, n_blocks=2, chunk_size=4)
    assert np.all(one.ok)
    one_single = gj.sweep(model, {"nu": [1.7]}, np.zeros(2), 2, 3, progress=False)
    for r in range(2):
        with np.load(tmp_path / f"rank{r}.npz") as z:
            assert np.array_equal(z["ys"], one.ys)
            assert np.array_equal(z["exponents"], one.exponents)
            assert np.array_equal(z["status"], one.status)
            assert np.array_equal(z["num_steps"], one.num_steps)
            assert np.array_equal(z["single"], one_single.ys)
