#!/usr/bin/env python3
"""The policy-quality study: train every variant of a stage with `rl2 train`,
one training at a time, and tabulate test-day and validation-day figures.

    python3 tools/study.py results/study/screen.json          # run what is missing, then tabulate
    python3 tools/study.py results/study/screen.json --table  # tabulate only

A stage file:

    {"stage": "screen", "case": "cases/ieee33", "episodes": 150, "seeds": [1, 2],
     "variants": [{"name": "paper", "preset": {"base": "paper"}}, ...]}

(a variant may override "case", "episodes" and "seeds"). Runs go to
results/study/runs/<stage>/<variant>/seed<k>/ (not committed: checkpoints); a run whose
train.json exists is skipped and one with a checkpoint but no train.json is resumed, so
an interrupted stage continues where it stopped. The table goes to
results/study/<stage>.md with the exact commands.
"""

import json
import math
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RL2 = os.path.join(ROOT, "target", "release", "rl2")


def stats(xs):
    xs = [x for x in xs if x is not None and not math.isnan(x)]
    if not xs:
        return float("nan"), float("nan")
    m = sum(xs) / len(xs)
    sd = math.sqrt(sum((x - m) ** 2 for x in xs) / (len(xs) - 1)) if len(xs) > 1 else 0.0
    return m, sd


def run_dir(stage, variant, seed):
    return os.path.join(ROOT, "results", "study", "runs", stage, variant, f"seed{seed}")


def command(stage_file, stage, v, seed):
    out = run_dir(stage["stage"], v["name"], seed)
    preset = os.path.join(ROOT, "results", "study", "presets", f"{v['name']}.json")
    return out, preset, [
        RL2, "train", "--case", v.get("case", stage["case"]),
        "--episodes", str(v.get("episodes", stage["episodes"])),
        "--seed", str(seed), "--out", out, "--quiet",
    ], ["--preset", preset]


def train_all(stage_file, stage):
    os.makedirs(os.path.join(ROOT, "results", "study", "presets"), exist_ok=True)
    for v in stage["variants"]:
        for seed in v.get("seeds", stage["seeds"]):
            out, preset, cmd, preset_args = command(stage_file, stage, v, seed)
            if os.path.exists(os.path.join(out, "train.json")):
                continue
            with open(preset + ".tmp", "w") as f:
                json.dump(dict(v["preset"], name=v["name"]), f, indent=1)
            os.replace(preset + ".tmp", preset)
            if os.path.exists(os.path.join(out, "checkpoint.rl2")):
                cmd = cmd + ["--resume"]
            else:
                cmd = cmd + preset_args
            print(f"[study] {v['name']} seed {seed}", flush=True)
            subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)


def table(stage_file, stage):
    rows = []
    yard = None
    for v in stage["variants"]:
        recs = []
        for seed in v.get("seeds", stage["seeds"]):
            p = os.path.join(run_dir(stage["stage"], v["name"], seed), "train.json")
            if os.path.exists(p):
                with open(p) as f:
                    recs.append(json.load(f))
        if not recs:
            continue
        yard = recs[0]["yardsticks"]
        tc = stats([r["test"]["cost_k"] for r in recs])
        tv = stats([r["test"]["vvr_mean"] for r in recs])
        vc = stats([r["validation"]["mean_cost_k"] for r in recs])
        vv = stats([r["validation"]["mean_vvr"] for r in recs])
        wall = stats([r["wall_s"] for r in recs])
        rows.append((v, recs, tc, tv, vc, vv, wall))
    lines = [
        f"# Study stage `{stage['stage']}`",
        "",
        f"Produced by `python3 tools/study.py {os.path.relpath(stage_file, ROOT)}` "
        f"(each run: `rl2 train --case CASE --episodes N --seed S --preset "
        f"results/study/presets/<variant>.json --out results/study/runs/{stage['stage']}/<variant>/seed<S>`). "
        f"{stage.get('note', '')}",
        "",
        "Deterministic policy; test day = the scenario's typical day, validation = mean of its 30 validation days. "
        "Cost in k, mean ± std over the seeds; VVR is the mean voltage violation rate (eq. 32).",
        "",
        "| variant | case | episodes | seeds | test cost | test VVR | validation cost | validation VVR | train s | what it changes |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for v, recs, tc, tv, vc, vv, wall in rows:
        seeds = ",".join(str(r["seed"]) for r in recs)
        lines.append(
            f"| {v['name']} | {v.get('case', stage['case']).split('/')[-1]} | "
            f"{v.get('episodes', stage['episodes'])} | {seeds} | "
            f"{tc[0]:.2f} ± {tc[1]:.2f} | {tv[0]:.1e} | {vc[0]:.2f} ± {vc[1]:.2f} | {vv[0]:.1e} | "
            f"{wall[0]:.0f} | {v.get('what', '')} |"
        )
    if yard:
        lines += [
            "",
            f"Yardsticks (same days): rule policy test {yard['rule']['cost_k']:.2f} k "
            f"(VVR {yard['rule']['vvr_mean']:.1e}), validation {yard['rule_validation']['mean_cost_k']:.2f} k; "
            f"idle test {yard['idle']['cost_k']:.2f} k, validation {yard['idle_validation']['mean_cost_k']:.2f} k.",
        ]
    lines += ["", "Per seed (test cost k / validation cost k / test voltage violations):", ""]
    for v, recs, *_ in rows:
        per = "; ".join(
            f"s{r['seed']}: {r['test']['cost_k']:.2f} / {r['validation']['mean_cost_k']:.2f} / {r['test']['voltage_violations']}"
            for r in recs
        )
        lines.append(f"- {v['name']}: {per}")
    path = os.path.join(ROOT, "results", "study", f"{stage['stage']}.md")
    with open(path + ".tmp", "w") as f:
        f.write("\n".join(lines) + "\n")
    os.replace(path + ".tmp", path)
    print("\n".join(lines))


def main():
    if len(sys.argv) < 2:
        print(__doc__)
        sys.exit(2)
    stage_file = os.path.abspath(sys.argv[1])
    with open(stage_file) as f:
        stage = json.load(f)
    if "--table" not in sys.argv:
        train_all(stage_file, stage)
    table(stage_file, stage)


if __name__ == "__main__":
    main()
