"""Stable-Baselines3 PPO trains on the environment and its actor, exported to the
controller's blob, computes what SB3 computes."""

import numpy as np
import pytest

sb3_lib = pytest.importorskip("stable_baselines3")

from platoon_join import PlatoonJoinEnv, sb3  # noqa: E402


def test_a_trained_sb3_actor_exports_to_the_controllers_blob(tmp_path):
    env = sb3.normalised(PlatoonJoinEnv(loads=(2000, 2000), seed=3))
    model = sb3_lib.PPO(
        "MlpPolicy", env, policy_kwargs=sb3.policy_kwargs(), n_steps=128, batch_size=64,
        n_epochs=2, seed=3, verbose=0,
    )
    model.learn(total_timesteps=256)
    # Raw observations the environment gave.
    raw = []
    inner = env.unwrapped
    obs, _ = inner.reset(seed=9)
    for i in range(40):
        raw.append(obs)
        obs, _, terminated, truncated, _ = inner.step([3, 1, 5, 3, 0][i % 5])
        if terminated or truncated:
            obs, _ = inner.reset()
    raw = np.asarray(raw, dtype=np.float32)
    env.close()

    blob = tmp_path / "sb3.blob"
    assert sb3.export(model, blob, "sb3-test") > 36_000
    ours = sb3.blob_outputs(blob, raw)
    import torch

    with torch.no_grad():
        normalised = torch.as_tensor((raw - sb3.MEAN) / sb3.STD)
        latent = model.policy.mlp_extractor.forward_actor(normalised)
        theirs = model.policy.action_net(latent).numpy()
    np.testing.assert_allclose(ours, theirs, rtol=1e-5, atol=1e-5)
    actions, _ = model.predict((raw - sb3.MEAN) / sb3.STD, deterministic=True)
    np.testing.assert_array_equal(ours.argmax(axis=1), actions)


def test_a_network_of_another_shape_is_refused(tmp_path):
    env = sb3.normalised(PlatoonJoinEnv())
    model = sb3_lib.PPO("MlpPolicy", env, verbose=0)
    with pytest.raises(ValueError, match="controller's is"):
        sb3.export(model, tmp_path / "x.blob", "x")
    env.close()
