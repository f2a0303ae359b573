"""Trains Stable-Baselines3 PPO on PlatoonJoin-v0 for a short budget, exports the actor to
the controller's flash blob and evaluates it with the Rust side's `train eval`, so SB3 and
our learners are compared on equal terms (python/README.md):

    .venv/bin/python python/examples/sb3_ppo.py --timesteps 20000 --out out/sb3
"""

import argparse
import json
import subprocess
import time
from pathlib import Path

from stable_baselines3 import PPO

from platoon_join import PlatoonJoinEnv
from platoon_join import sb3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--timesteps", type=int, default=20_000)
    parser.add_argument("--loads", default="2000,2000")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--eval-events", type=int, default=50)
    parser.add_argument("--out", default="out/sb3")
    parser.add_argument("--train", default="target/release/train", help="the train program")
    args = parser.parse_args()
    loads = tuple(int(v) for v in args.loads.split(","))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    env = sb3.normalised(PlatoonJoinEnv(loads=loads, seed=args.seed))
    model = PPO("MlpPolicy", env, policy_kwargs=sb3.policy_kwargs(), seed=args.seed, verbose=0)
    started = time.monotonic()
    model.learn(total_timesteps=args.timesteps, progress_bar=False)
    wall = time.monotonic() - started
    env.close()
    blob = out / "sb3-ppo.blob"
    size = sb3.export(model, blob, "sb3-ppo")
    print(f"trained {args.timesteps} steps in {wall:.0f} s ({args.timesteps / wall:.0f} steps/s); {blob}: {size} bytes")

    result = subprocess.run(
        [
            args.train, "--json", "eval", "--policy", f"model:{blob}", "--loads", args.loads,
            "--events", str(args.eval_events), "--seed", "20261215", "--out", str(out / "eval"),
        ],
        check=True, capture_output=True, text=True,
    )
    print(result.stdout.strip().splitlines()[-1] if result.stdout else result.stderr)
    (out / "train.json").write_text(json.dumps({"timesteps": args.timesteps, "wall_s": wall}))


if __name__ == "__main__":
    main()
