"""Ray RLlib PPO on PlatoonJoin-v0 with several env runners, each with its own SUMO, and
the environment steps per second it sampled (python/README.md):

    .venv/bin/python python/examples/rllib_ppo.py --runners 2 --iterations 3

On this machine Ray starts a local cluster. To train on a Ray cluster instead, start it
(`ray start --head` on one machine, `ray start --address=HEAD:6379` on the others, every
machine with this project's venv, so platoon_join and SUMO are there) and run the same
command with `RAY_ADDRESS=HEAD:6379` in the environment and more `--runners`: nothing in
this script changes.
"""

import argparse
import json
import time

import ray
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
from ray.rllib.utils.metrics import ENV_RUNNER_RESULTS, NUM_ENV_STEPS_SAMPLED_LIFETIME
from ray.tune.registry import register_env


def make_env(config):
    """One environment per runner and vector slot, each with its own seed (and SUMO)."""
    from platoon_join import PlatoonJoinEnv

    seed = config.get("seed", 0) * 1000 + 10 * config.worker_index + config.vector_index
    loads = tuple(config.get("loads", (2000, 2000)))
    return PlatoonJoinEnv(loads=loads, seed=seed)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runners", type=int, default=2, help="env runners (one SUMO each)")
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--batch", type=int, default=1000, help="env steps per iteration")
    parser.add_argument("--loads", default="2000,2000")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    # With RAY_ADDRESS set this joins that cluster; without, it starts a local one.
    ray.init(logging_level="ERROR", log_to_driver=False)
    register_env("PlatoonJoin-v0", make_env)
    config = (
        PPOConfig()
        .environment(
            "PlatoonJoin-v0",
            env_config={"loads": [int(v) for v in args.loads.split(",")], "seed": args.seed},
        )
        .env_runners(num_env_runners=args.runners, num_envs_per_env_runner=1)
        .training(
            train_batch_size_per_learner=args.batch,
            minibatch_size=min(128, args.batch),
            num_epochs=4,
        )
        # The controller's network shape, as for Stable-Baselines3 (python/README.md).
        .rl_module(
            model_config=DefaultModelConfig(
                fcnet_hiddens=[32, 64, 64, 32], fcnet_activation="relu"
            )
        )
        .debugging(seed=args.seed)
    )
    algo = config.build_algo()
    rows = []
    started = time.monotonic()
    sampled = 0
    for i in range(args.iterations):
        result = algo.train()
        sampled = result[ENV_RUNNER_RESULTS][NUM_ENV_STEPS_SAMPLED_LIFETIME]
        elapsed = time.monotonic() - started
        rows.append({"iteration": i + 1, "env_steps": sampled, "wall_s": elapsed})
        print(f"iteration {i + 1}: {sampled} env steps, {elapsed:.0f} s")
    # Steps per second after the first iteration (which includes starting the runners
    # and their SUMOs).
    if len(rows) > 1:
        steps = rows[-1]["env_steps"] - rows[0]["env_steps"]
        seconds = rows[-1]["wall_s"] - rows[0]["wall_s"]
        rate = steps / seconds
    else:
        rate = rows[0]["env_steps"] / rows[0]["wall_s"]
    print(json.dumps({"runners": args.runners, "env_steps_per_s": rate, "iterations": rows}))
    algo.stop()
    ray.shutdown()


if __name__ == "__main__":
    main()
