"""The SUMO platoon-joining environment of platoon-join as a Gymnasium environment.

The environment itself is Rust (`join_env::Env`, on the real SUMO); this package gives it
Gymnasium's interface. See python/README.md for the episode semantics and the keys of
``info``.

    import gymnasium as gym
    import platoon_join  # registers PlatoonJoin-v0

    env = gym.make("PlatoonJoin-v0", loads=(2000, 2000))
    observation, info = env.reset(seed=1)
"""

from gymnasium.envs.registration import register

from ._native import ACTION_COUNT, OBSERVATION_LEN, PlatoonJoinError
from .env import PlatoonJoinEnv
from .vector import PlatoonJoinVectorEnv

__all__ = [
    "ACTION_COUNT",
    "OBSERVATION_LEN",
    "PlatoonJoinEnv",
    "PlatoonJoinError",
    "PlatoonJoinVectorEnv",
]

register(
    id="PlatoonJoin-v0",
    entry_point="platoon_join.env:PlatoonJoinEnv",
    vector_entry_point="platoon_join.vector:PlatoonJoinVectorEnv",
)
