"""Run every benchmark and print its table: `python benchmarks/run.py [--quick]`."""

import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))

if __name__ == "__main__":
    quick = "--quick" in sys.argv
    for script, args in (("bench_solvers.py", ["--periods", "20", "--repeats", "1"] if quick
                          else []),
                         ("bench_sweep.py", ["--quick"] if quick else []),
                         ("bench_engine.py", ["--members", "64", "--transient", "30",
                                              "--record", "10"] if quick else []),
                         ("bench_regime_map.py", ["--quick"] if quick else [])):
        print(f"=== {script} ===", flush=True)
        subprocess.run([sys.executable, os.path.join(HERE, script), *args], check=True)
