"""Python overhead per `Simulation.step()` call against the CLI (BENCHMARKS.md).

For each N: the CLI's step loop (`skinswarm run --scale N --steps K --backend cpu`,
its `summary.json` wall_time_s: the library's loop with the metrics of every step),
then K calls of `sim.step()` from Python timed around each call, and the
library's own time for those steps (the package's `summary()["wall_time_s"]`).
Overhead per call = Python time per call - library time per step.

    python python/benchmarks/step_overhead.py [--sizes 1000 100000] [--steps 200 20] [--cli target/release/skinswarm]
"""

import argparse
import json
import os
import pathlib
import subprocess
import tempfile
import time

import skinswarm

ROOT = pathlib.Path(__file__).resolve().parents[2]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 100000])
    ap.add_argument("--steps", type=int, nargs="+", default=[300, 30], help="steps per size")
    ap.add_argument("--cli", default=str(ROOT / "target" / "release" / "skinswarm"))
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "scaling.toml"))
    args = ap.parse_args()
    print(f"{'N':>8} {'steps':>6} {'CLI ms/step':>12} {'lib ms/step':>12} {'py ms/call':>11} {'overhead us/call':>17}")
    for n, k in zip(args.sizes, args.steps):
        with tempfile.TemporaryDirectory() as out:
            env = dict(os.environ, XDG_RUNTIME_DIR=os.environ.get("XDG_RUNTIME_DIR", "/tmp/skinswarm-xdg-runtime"))
            subprocess.run(
                [args.cli, "run", args.scenario, "--backend", "cpu", "--scale", str(n), "--steps", str(k),
                 "--quiet", "--out", out],
                check=True, env=env, capture_output=True,
            )
            cli_s = json.loads(pathlib.Path(out, "summary.json").read_text())["wall_time_s"] / k
        sc = skinswarm.Scenario.load(args.scenario, **{"scale.agents": n, "steps": k})
        sim = skinswarm.Simulation(sc, backend="cpu")
        calls = 0.0
        for _ in range(k):
            t = time.perf_counter()
            sim.step()
            calls += time.perf_counter() - t
        py_s = calls / k
        lib_s = sim.summary()["wall_time_s"] / k
        print(f"{sc.n_agents:>8} {k:>6} {1e3 * cli_s:>12.3f} {1e3 * lib_s:>12.3f} {1e3 * py_s:>11.3f} "
              f"{1e6 * (py_s - lib_s):>17.1f}")


if __name__ == "__main__":
    main()
