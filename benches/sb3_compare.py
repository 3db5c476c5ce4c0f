#!/usr/bin/env python3
"""Stable-Baselines3's SAC beside `rl2 train` on the same ieee33 task.

Both train the paper's preset (Table II) on the same environment: rl2's engine through
the Python package (`rl2.AdnEnv`, the paper's observation, the default L2 penalty,
reward r' of eq. 24), for the same number of 96-step episodes and the same seed
number, then run their deterministic policy on the scenario's test day. Printed (and
written as JSON with --out): wall time of the training and the test day's cost, VVR
and violations of each, beside the idle and rule policies.

    pip install ./python stable-baselines3
    python3 benches/sb3_compare.py --episodes 500 --out results/sb3-compare.json

Table II mapped to SB3: net_arch 3 x 256 (actor and critics), buffer 10,000, batch 256,
gamma 0.99, tau 0.005, fixed alpha 0.04 (ent_coef), the learning rate decayed
exponentially from 1e-3 to 1e-4 over the run (rl2 steps it per episode, SB3 per update:
the same curve), 1,000 random warm-up steps, one gradient step per environment step.
What SB3's SAC cannot take: rl2 steps the actor every second update
(`policy_update_every = 2`), SB3 every update; SB3's actor clamps log sigma to
[-20, 2], rl2's to [-5, 2]. Both use 2 threads (rl2 two batch shards, torch
set_num_threads(2)); run nothing else meanwhile.
"""

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch
from stable_baselines3 import SAC

import rl2

ROOT = Path(__file__).resolve().parent.parent


def sb3_run(episodes, seed, threads):
    torch.set_num_threads(threads)
    env = rl2.AdnEnv(case=str(ROOT / "cases/ieee33"), observation="paper")
    steps = env.steps
    lr0, lr1 = 1e-3, 1e-4

    def lr(progress_remaining):
        # progress_remaining runs 1 -> 0 over the run: exp decay lr0 -> lr1.
        return lr0 * math.exp((1.0 - progress_remaining) * math.log(lr1 / lr0))

    model = SAC(
        "MlpPolicy",
        env,
        learning_rate=lr,
        buffer_size=10_000,
        learning_starts=1_000,
        batch_size=256,
        tau=0.005,
        gamma=0.99,
        train_freq=1,
        gradient_steps=1,
        ent_coef=0.04,
        policy_kwargs={"net_arch": [256, 256, 256]},
        seed=seed,
        device="cpu",
        verbose=0,
    )
    started = time.perf_counter()
    model.learn(total_timesteps=episodes * steps, progress_bar=False)
    train_s = time.perf_counter() - started
    obs, _ = env.reset(options={"day": env.test_day})
    done = False
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
    day = env.day_summary("sb3-sac")
    return {"train_seconds": train_s, "test_day": day, "test_day_name": env.test_day}


def rl2_run(episodes, seed, binary):
    out = Path(tempfile.mkdtemp(prefix="rl2-train-"))
    cmd = [
        binary, "train", "--case", str(ROOT / "cases/ieee33"), "--preset", "paper",
        "--episodes", str(episodes), "--seed", str(seed), "--out", str(out / "run"),
        "--quiet",
    ]
    started = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    wall_s = time.perf_counter() - started
    record = json.loads((out / "run" / "train.json").read_text())
    return {"command": " ".join(cmd[1:]), "wall_seconds": wall_s, "train_record": record}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2, help="torch threads")
    ap.add_argument("--rl2", default=str(ROOT / "target/release/rl2"), help="the rl2 binary")
    ap.add_argument("--skip-rl2", action="store_true")
    ap.add_argument("--out", help="write the figures as JSON here")
    args = ap.parse_args()

    res = {"episodes": args.episodes, "seed": args.seed, "rl2_version": rl2.__version__}
    res["sb3"] = sb3_run(args.episodes, args.seed, args.threads)
    day = res["sb3"]["test_day_name"]
    if not args.skip_rl2:
        res["rl2"] = rl2_run(args.episodes, args.seed, args.rl2)
    res["idle"] = rl2.simulate(str(ROOT / "cases/ieee33"), day=day, policy="idle")
    res["rule"] = rl2.simulate(str(ROOT / "cases/ieee33"), day=day, policy="rule")

    print(f"ieee33, Table II, {args.episodes} episodes, seed {args.seed}; test day {day}")
    print(f"  {'':12} {'train (s)':>10} {'cost (k)':>10} {'VVR mean':>10} {'V viol.':>8}")
    s = res["sb3"]["test_day"]
    print(f"  {'SB3 SAC':12} {res['sb3']['train_seconds']:10.1f} {s['cost_k']:10.3f}"
          f" {s['vvr_mean']:10.5f} {s['voltage_violations']:8d}")
    if "rl2" in res:
        t = res["rl2"]["train_record"].get("test", {})
        print(f"  {'rl2 train':12} {res['rl2']['train_record']['wall_s']:10.1f} {t.get('cost_k', float('nan')):10.3f}"
              f" {t.get('vvr_mean', float('nan')):10.5f} {t.get('voltage_violations', -1):8d}")
    for name in ("idle", "rule"):
        r = res[name]
        print(f"  {name:12} {'':>10} {r['cost_k']:10.3f} {r['vvr_mean']:10.5f} {r['voltage_violations']:8d}")
    if args.out:
        tmp = args.out + ".tmp"
        with open(tmp, "w") as f:
            json.dump(res, f, indent=1)
        os.replace(tmp, args.out)


if __name__ == "__main__":
    sys.exit(main())
