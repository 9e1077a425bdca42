"""Closed-loop control from Python: steer the threat swarm around the defense.

Every step reads the state, and while the threats are within `--radius` of the
defense's centre, pushes each threat sideways (perpendicular to the line from the
defense's centre to it, all to the same side) with a force of `--gain` times its
mass. Prints the threats' closest approach to the defense's centre and the
barrier's deployment with and without the controller.

    python python/examples/steer_threats.py [--steps 300] [--gain 4] [--backend cpu]
"""

import argparse
import pathlib

import numpy as np

import skinswarm

ROOT = pathlib.Path(__file__).resolve().parents[2]


def closest_approach(sim, controller, steps):
    """Runs `steps` steps with `controller(state) -> force or None`; returns the
    smallest distance of the threats' centroid to the defense's centroid."""
    nd = sim.scenario.n_defense
    best = np.inf
    for _ in range(steps):
        s = sim.state()
        q = np.array([s["x"][:nd].mean(), s["y"][:nd].mean()])
        c = np.array([s["x"][nd:].mean(), s["y"][nd:].mean()])
        best = min(best, float(np.linalg.norm(c - q)))
        sim.step(external_force=controller(s, q))
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--gain", type=float, default=4.0, help="sideways acceleration (force / mass)")
    ap.add_argument("--radius", type=float, default=150.0, help="steer within this distance of the defense")
    ap.add_argument("--backend", default="cpu", choices=skinswarm.BACKENDS)
    args = ap.parse_args()

    sc = skinswarm.Scenario.load(ROOT / "scenarios" / "barrier.toml", **{"steps": args.steps, "output.snapshots": []})
    nd, n = sc.n_defense, sc.n_agents
    mass = sc.resolved()["threat"]["mass"]

    def steer(s, q):
        d = np.stack([s["x"][nd:] - q[0], s["y"][nd:] - q[1]], axis=1)
        r = np.linalg.norm(d, axis=1, keepdims=True)
        near = (r[:, 0] < args.radius) & (r[:, 0] > 0)
        if not near.any():
            return None
        side = np.stack([-d[:, 1], d[:, 0]], axis=1) / np.maximum(r, 1e-6)  # counter-clockwise tangent
        f = np.zeros((n, 2))
        f[nd:][near] = args.gain * mass * side[near]
        return f

    free = skinswarm.Simulation(sc, backend=args.backend)
    d_free = closest_approach(free, lambda s, q: None, args.steps)
    steered = skinswarm.Simulation(sc, backend=args.backend)
    d_steered = closest_approach(steered, steer, args.steps)
    for name, sim, d in [("uncontrolled", free, d_free), ("steered", steered, d_steered)]:
        m = sim.metrics()
        print(
            f"{name:>12}: closest approach {d:7.1f}  barrier units (max) {int(m['n_barrier'].max()):3d}  "
            f"DSR {m['dsr'][-1]:.3f}  core intrusions {int(m['core_intrusion'].sum())}"
        )


if __name__ == "__main__":
    main()
