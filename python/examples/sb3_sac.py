#!/usr/bin/env python3
"""Stable-Baselines3's SAC on rl2's ieee33 environment, tested on the scenario's test day
beside rl2's idle and rule policies.

    pip install ./python stable-baselines3
    python3 python/examples/sb3_sac.py --episodes 20        # a few minutes on a CPU

The figures printed are the same as `rl2 simulate --json` and `rl2 test` report: the
day's cost (k), mean VVR and the bus-steps outside the voltage band.
"""

import argparse

import gymnasium as gym
import torch
from stable_baselines3 import SAC

import rl2


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=20, help="training days (96 steps each)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=1, help="torch threads")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    env = gym.make("rl2/ieee33-v0")
    steps = env.unwrapped.steps
    model = SAC("MlpPolicy", env, learning_starts=2 * steps, seed=args.seed, verbose=0)
    model.learn(total_timesteps=args.episodes * steps, progress_bar=False)

    test_day = env.unwrapped.test_day
    obs, _ = env.reset(options={"day": test_day})
    done = False
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
    sac = env.unwrapped.day_summary("sb3-sac")
    rows = [sac] + [rl2.simulate("ieee33", day=test_day, policy=p) for p in ("idle", "rule")]
    print(f"ieee33 test day {test_day}, SB3 SAC after {args.episodes} episodes:")
    print(f"  {'policy':10} {'cost (k)':>10} {'VVR mean':>10} {'V viol.':>8}")
    for r in rows:
        print(f"  {r['policy']:10} {r['cost_k']:10.4f} {r['vvr_mean']:10.5f} {r['voltage_violations']:8d}")


if __name__ == "__main__":
    main()
