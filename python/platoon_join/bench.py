"""Decision steps per second through the Python binding next to the Rust environment
alone, in the same run and on the same actions and seed:

    python -m platoon_join.bench --decision-steps 3000

prints one line of JSON: both rates and the binding's overhead per step.
"""

from __future__ import annotations

import argparse
import json
import time

from . import _native
from .env import PlatoonJoinEnv


def python_loop(decision_steps: int, loads: tuple[int, int], seed: int) -> float:
    """Seconds for the steps through ``PlatoonJoinEnv`` (the Gymnasium class)."""
    actions = _native.bench_actions()
    env = PlatoonJoinEnv(loads=loads, seed=seed)
    env.reset()
    started = time.perf_counter()
    for i in range(decision_steps):
        _, _, terminated, truncated, _ = env.step(actions[i % len(actions)])
        if truncated:
            env.reset()
    elapsed = time.perf_counter() - started
    env.close()
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--decision-steps", type=int, default=3000)
    parser.add_argument("--loads", default="2000,2000", help="mixed,platoon veh/h")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rounds", type=int, default=2, help="alternating rounds of each")
    args = parser.parse_args()
    loads = tuple(int(v) for v in args.loads.split(","))
    rust, python = [], []
    # Alternating, so that the machine's drift hits both alike.
    for _ in range(args.rounds):
        rust.append(_native.bench_rust_env(args.decision_steps, loads, args.seed))
        python.append(python_loop(args.decision_steps, loads, args.seed))
    n = args.decision_steps
    best_rust, best_python = min(rust), min(python)
    print(
        json.dumps(
            {
                "decision_steps": n,
                "loads": loads,
                "rounds": args.rounds,
                "rust_steps_per_s": n / best_rust,
                "python_steps_per_s": n / best_python,
                "ratio": best_rust / best_python,
                "overhead_us_per_step": (best_python - best_rust) / n * 1e6,
                "rust_s": rust,
                "python_s": python,
            }
        )
    )


if __name__ == "__main__":
    main()
