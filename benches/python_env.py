#!/usr/bin/env python3
"""Steps per second of rl2's environment from Python, beside a pandapower step.

For ieee33 and ieee69 it times, in one run:

- ``rl2.AdnEnv.step`` (single env, called directly) and through ``gymnasium.make``
  (with gymnasium's default wrappers, as most training loops use it);
- ``rl2.AdnVecEnv(n).step`` for n = 16, 64 and 256 (steps/s counts env-steps);
- a pandapower step of the same feeder and devices: set the loads and the six device
  injections, one ``pandapower.runpp`` (Newton-Raphson), read voltages, branch loadings
  and the slack power -- the step of MAPDN's and RL-ADN's pandapower backends.

Random actions in [-1, 1]; an env that ends its day is reset (inside the timing).
Targets: single env >= 100x the pandapower step, vectorised >= 200,000
steps/s on ieee33.

Usage (from the repository root, after ``pip install ./python`` and
``pip install pandapower numba``; numba is pandapower's fast path):

    python3 benches/python_env.py [--seconds 2] [--json results.json]
"""

import argparse
import json
import platform
import re
import time
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np

import rl2

REPO = Path(__file__).resolve().parents[1]


def timed(fn, seconds):
    """Calls fn() (which returns the env-steps it did) until `seconds` have passed."""
    fn()  # warm-up
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        steps += fn()
    return steps / (time.perf_counter() - t0)


def single(env, seconds, rng):
    actions = rng.uniform(-1, 1, size=(96, 8)).astype(np.float32)
    env.reset(seed=0)

    def day():
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        return len(actions)

    return timed(day, seconds)


def vectorised(n, case, seconds, rng):
    vec = rl2.AdnVecEnv(n, case=case)
    vec.reset(seed=0)
    actions = rng.uniform(-1, 1, size=(16, n, 8))

    def burst():
        for a in actions:
            vec.step(a)
        return n * len(actions)

    return timed(burst, seconds)


def read_matpower(path):
    """The plain-data MATPOWER case of cases/ as a pypower-style dict."""
    text = Path(path).read_text()

    def matrix(name):
        m = re.search(rf"mpc\.{name}\s*=\s*\[(.*?)\];", text, re.S)
        rows = [r.split("%")[0].split() for r in m.group(1).replace(";", "\n").splitlines()]
        return np.array([[float(x) for x in r] for r in rows if r])

    base = float(re.search(r"mpc\.baseMVA\s*=\s*([\d.]+)", text).group(1))
    return {"version": "2", "baseMVA": base, "bus": matrix("bus"), "gen": matrix("gen"),
            "branch": matrix("branch")}


def pandapower_step_rate(case, seconds, rng):
    import pandapower as pp
    from pandapower.converter.pypower import from_ppc

    scenario = json.loads((REPO / case / "scenario.json").read_text())
    ppc = read_matpower(REPO / case / scenario["case_file"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        net = from_ppc(ppc, f_hz=50, validate_conversion=False)
    # from_ppc keeps the buses in the case's order.
    bus_of = {int(b): i for b, i in zip(ppc["bus"][:, 0], net.bus.index)}
    devices = [(d["bus"], d["p_max_mw"], d["q_max_mvar"]) for d in scenario["dgs"]]
    devices += [(p["bus"], p["s_max_mva"], p["s_max_mva"]) for p in scenario["pvs"]]
    devices += [(b["bus"], b["p_max_mw"], 0.0) for b in scenario["batteries"]]
    for bus, _, _ in devices:
        pp.create_sgen(net, bus_of[bus], p_mw=0.0, q_mvar=0.0)
    p0, q0 = net.load.p_mw.values.copy(), net.load.q_mvar.values.copy()
    p_max = np.array([d[1] for d in devices])
    q_max = np.array([d[2] for d in devices])
    actions = rng.uniform(-1, 1, size=(96, len(devices), 2))
    factors = 0.6 + 0.4 * np.sin(np.linspace(0, np.pi, 96))

    def day():
        for t in range(96):
            net.load["p_mw"] = p0 * factors[t]
            net.load["q_mvar"] = q0 * factors[t]
            net.sgen["p_mw"] = 0.5 * (actions[t, :, 0] + 1) * p_max
            net.sgen["q_mvar"] = actions[t, :, 1] * q_max
            pp.runpp(net)
            _ = net.res_bus.vm_pu.values, net.res_line.p_from_mw.values
            _ = net.res_ext_grid.p_mw.values
        return 96

    return timed(day, seconds)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="time per measurement")
    ap.add_argument("--json", help="also write the figures here")
    args = ap.parse_args()
    rng = np.random.default_rng(1)
    results = {"rl2_version": rl2.__version__, "python": platform.python_version(),
               "machine": platform.machine(), "seconds": args.seconds, "feeders": {}}
    try:
        import pandapower
        results["pandapower"] = pandapower.__version__
    except ImportError:
        pandapower = None
    for feeder in ["ieee33", "ieee69"]:
        case = f"cases/{feeder}"
        r = {}
        r["single"] = single(rl2.AdnEnv(case=case), args.seconds, rng)
        r["single_gym_make"] = single(gym.make(f"rl2/{feeder}-v0"), args.seconds, rng)
        for n in (16, 64, 256):
            r[f"vec{n}"] = vectorised(n, case, args.seconds, rng)
        if pandapower is not None:
            r["pandapower"] = pandapower_step_rate(case, max(args.seconds, 3.0), rng)
            r["single_over_pandapower"] = r["single"] / r["pandapower"]
        results["feeders"][feeder] = r
        print(f"{feeder}:")
        for k, v in r.items():
            unit = "x" if k.endswith("pandapower") and "over" in k else "steps/s"
            print(f"  {k:24} {v:14,.0f} {unit}" if unit == "steps/s" else f"  {k:24} {v:14,.1f} {unit}")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
