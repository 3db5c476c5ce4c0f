"""Smoke test: Stable-Baselines3's SAC trains a few episodes on `rl2/ieee33-v0`
(learning quality is a benchmark's business, not a test's).

Skips, saying why, where stable-baselines3 or torch is not installed; `.ci/run` installs
both, so there it always runs.
"""

import importlib.util

import gymnasium as gym
import numpy as np
import pytest

import rl2  # noqa: F401  (registers the ids)

MISSING = [m for m in ("torch", "stable_baselines3") if importlib.util.find_spec(m) is None]


@pytest.mark.skipif(bool(MISSING), reason=f"not installed: {', '.join(MISSING)} (pip install stable-baselines3)")
def test_sb3_sac_trains_a_few_episodes():
    import torch
    from stable_baselines3 import SAC
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    torch.set_num_threads(1)
    env = gym.make("rl2/ieee33-v0")
    sb3_check_env(env.unwrapped)
    steps = 3 * 96
    model = SAC("MlpPolicy", env, learning_starts=96, batch_size=64, buffer_size=steps,
                policy_kwargs={"net_arch": [64, 64]}, seed=1, verbose=0)
    model.learn(total_timesteps=steps)
    assert model.num_timesteps == steps
    # The trained policy acts on the test day without error.
    obs, _ = env.reset(options={"day": "2016-02-04"})
    cost = 0.0
    for _ in range(96):
        action, _ = model.predict(obs, deterministic=True)
        obs, r, terminated, truncated, info = env.step(action)
        assert np.isfinite(r)
        cost += info["cost_k"]
        if terminated or truncated:
            break
    assert np.isfinite(cost)
