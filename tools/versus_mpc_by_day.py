#!/usr/bin/env python3
"""A trained policy's seeds against the committed MPC rows and optimum, day by day.

    python3 tools/versus_mpc_by_day.py ieee69 results/study/runs/demo14/d14-mpc-clone-wide-ieee69

runs `rl2 test --day D --json` on each of the feeder's 30 validation days for every
seed<k>/ under the run directory, takes the mean of the seeds per day, and prints its
mean, its mean ratio to each day's optimum, and on how many days it is cheaper than
each MPC row of results/paper/<feeder>/results.json (with the range of the differences).
"""

import json
import os
import statistics as st
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RL2 = os.path.join(ROOT, "target", "release", "rl2")


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    feeder, run = sys.argv[1], sys.argv[2]
    with open(os.path.join(ROOT, "results", "paper", feeder, "results.json")) as f:
        results = json.load(f)
    optimum = {d["day"]: d["ac_cost_k"] for d in results["optima"]["days"]}
    mpc = {
        m["policy"]: {v["metrics"]["day"]: v["metrics"]["cost_k"] for v in m["validation"]}
        for m in results["mpc"]
    }
    days = list(next(iter(mpc.values())).keys())
    seeds = sorted(d for d in os.listdir(run) if d.startswith("seed"))
    if not seeds:
        sys.exit(f"{run}: no seed<k>/ directories")
    per_day = {d: [] for d in days}
    for seed in seeds:
        for day in days:
            out = subprocess.run(
                [RL2, "test", "--case", f"cases/{feeder}", "--policy",
                 os.path.join(run, seed), "--day", day, "--json"],
                capture_output=True, text=True, check=True,
            ).stdout
            per_day[day].append(json.loads(out)["cost_k"])
    mean = {d: st.mean(v) for d, v in per_day.items()}
    print(f"{feeder}, {len(seeds)} seeds, {len(days)} validation days")
    print(f"mean cost {st.mean(mean.values()):.4f} k, "
          f"mean ratio to the day's optimum {st.mean(mean[d] / optimum[d] for d in days):.4f}")
    for name, row in mpc.items():
        diff = [mean[d] - row[d] for d in days]
        print(f"against {name} ({st.mean(row.values()):.4f} k): cheaper on "
              f"{sum(x < 0 for x in diff)} of {len(days)} days, "
              f"{min(diff):+.3f} ... {max(diff):+.3f} k a day")


if __name__ == "__main__":
    main()
