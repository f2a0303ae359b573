"""Stable-Baselines3 on the environment, on equal terms with the Rust learners: the same
network shape and activation as the controller's MLP (15-32-64-64-32-6, LeakyReLU 0.01),
a fixed input normalisation the blob carries, and an export of the trained actor to the
controller's flash blob, which ``train eval --policy model:PATH`` (and the car, and the
firmware) runs.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from . import _native

# Input normalisation x' = (x - mean) / std, per observation value (v_e .. l_p): speeds
# around 30 m/s, head distances within R = 200 m, d_target signed, lanes 0/1.
MEAN = np.array([30.0] * 7 + [100.0] * 4 + [0.0, 100.0, 0.5, 0.5], dtype=np.float32)
STD = np.array([10.0] * 7 + [100.0] * 4 + [100.0, 100.0, 0.5, 0.5], dtype=np.float32)

#: The hidden layers of the controller's MLP.
HIDDEN = [32, 64, 64, 32]


def normalised(env: gym.Env) -> gym.Env:
    """``env`` with the observation normalised as the exported blob will normalise it."""
    low = (env.observation_space.low - MEAN) / STD
    high = (env.observation_space.high - MEAN) / STD
    space = gym.spaces.Box(low=low.astype(np.float32), high=high.astype(np.float32), dtype=np.float32)
    return gym.wrappers.TransformObservation(
        env, lambda o: ((o - MEAN) / STD).astype(np.float32), observation_space=space
    )


def policy_kwargs() -> dict:
    """SB3 ``policy_kwargs`` for an actor of the controller's shape (the critic is free)."""
    import torch

    return {
        "net_arch": {"pi": HIDDEN, "vf": [64, 64]},
        "activation_fn": torch.nn.LeakyReLU,
    }


def actor_layers(model) -> list[tuple[list[list[float]], list[float]]]:
    """The actor of an SB3 PPO (or the Q-network of a DQN) as five (weight, bias) pairs."""
    import torch

    policy = model.policy
    if hasattr(policy, "mlp_extractor"):
        hidden = [m for m in policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
        layers = hidden + [policy.action_net]
    else:
        layers = [m for m in policy.q_net.q_net if isinstance(m, torch.nn.Linear)]
    shapes = [(l.in_features, l.out_features) for l in layers]
    expected = list(zip([15] + HIDDEN, HIDDEN + [6]))
    if shapes != expected:
        raise ValueError(f"the network is {shapes}; the controller's is {expected}")
    return [
        (l.weight.detach().cpu().float().tolist(), l.bias.detach().cpu().float().tolist())
        for l in layers
    ]


def export(model, path: str | Path, name: str, kind: str = "ppo") -> int:
    """Writes the trained actor, with the normalisation, as the controller's flash blob."""
    return _native.write_blob(
        str(path),
        actor_layers(model),
        name,
        kind=kind,
        decision_steps=int(model.num_timesteps),
        mean=MEAN.tolist(),
        std=STD.tolist(),
    )


def blob_outputs(path: str | Path, observations: np.ndarray) -> np.ndarray:
    """The raw outputs the controller's network computes from ``path`` for raw observations."""
    return np.asarray(_native.blob_outputs(str(path), np.asarray(observations, dtype=np.float32).tolist()), dtype=np.float32)
