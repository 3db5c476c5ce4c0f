#!/usr/bin/env python3
"""power-grid-model's AC power flow beside rl2's, on the same MATPOWER case.

The comparison for `rl2 pf --case FILE --repeat N` (N warm-start solves, load
alternating 99 % / 100 %; the CLI form of `cargo bench --bench powerflow`'s `warm/*`).
Not part of the build or the tests; needs `pip install power-grid-model` (checked with
1.12.110) and the release binary (`cargo build --release`).

What it does, in order:

1. Reads the MATPOWER case (format version 2: baseMVA, bus, gen, branch; MW, MVAr,
   per unit) with its own small parser (errors name file and line) and builds
   power-grid-model's input: a `node` per bus (u_rated = baseKV), a `source` at the
   slack (u_ref = the Vg of the slack's first in-service generator, else the bus's Vm,
   as rl2 does; sk = --sk VA, default 1e20, so strong that its internal impedance is
   negligible: power-grid-model's own default, 1e10 VA, moves case33bw's voltages by
   3.1e-4 pu), a `sym_load` (constant power) per bus with Pd or Qd, a `sym_gen` per in-service
   generator at a PQ bus (its Pg, Qg), a `line` per in-service branch (r1, x1 in ohm =
   per unit x baseKV^2 / baseMVA; c1 = (b_pu / z_base) / (2 pi 50 Hz), tan1 = 0, i_n
   large; the frequency only converts b to c1 and back, so it does not change the
   result) and a `shunt` per bus with Gs or Bs (MW, MVAr at 1 pu). Refused with a
   clear error: a tap ratio other than 0/1 or a phase shift (a transformer), a branch
   between different baseKV, a PV bus with an in-service generator (power-grid-model
   has no voltage-controlled generator).
2. Checks: the voltage magnitudes of one power-grid-model solve (error_tolerance
   1e-10) against `rl2 pf --case FILE --json` (rl2's tolerance: largest power mismatch
   1e-8 pu, which is what is left: ~2e-9 pu on case33bw, where power-grid-model's
   solution has a mismatch of 4e-14 pu in MATPOWER's own model). Prints the largest
   deviation; exits 1 if it is above 1e-5 pu.
3. Times power-grid-model, single-threaded:
   - batch: one calculate_power_flow over K scenarios (sym_load P, Q alternating
     100 % / 99 %), threading=-1 (power-grid-model: < 0 sequential, 0 = one thread per
     hardware thread, > 0 that many); reported as the median over R repeats of
     (batch wall time / K);
   - single: model.update() with one load level, then one non-batch
     calculate_power_flow(), alternating 100 % / 99 % (what an environment step does
     through the Python API); the median of K calls (the update alone is reported in
     the JSON as well).
   Both ask for the node voltages only (output_component_types = node u_pu, u_angle,
   columnar) and use --tolerance (default 1e-8). power-grid-model starts every
   calculation (and every batch scenario) afresh from its own linear initial guess:
   it has no warm start, while rl2's solve continues from the previous solution.
4. Runs `rl2 pf --case FILE --repeat N --json` R times (the median of the R medians)
   and prints the ratios power-grid-model / rl2 for both modes.

Output: one line per mode, then one JSON line (case, buses, versions, the us
figures, the ratios, the processor from `lscpu`); --json PATH also writes it there.

Usage (from the repository root):

    python3 benches/compare/pgm_powerflow.py cases/ieee33/case33bw.m [-K 1000] [-R 5] [-N 1000]

CASE may also be a scenario directory (cases/ieee33): its scenario.json's case_file.
"""

import argparse
import importlib.metadata
import json
import math
import platform
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]

BUS_COLS, GEN_COLS, BRANCH_COLS = 13, 8, 11
CHECK_TOL_PU = 1e-5  # fail above this deviation (the target is 1e-6)


class CaseError(Exception):
    """A malformed or unsupported case: file, line, message."""

    def __init__(self, file, line, msg):
        super().__init__(f"{file}:{line}: {msg}")


# ----------------------------------------------------------------------------- parsing


def read_case(path):
    """MATPOWER version 2 as {'base_mva', 'version', 'bus', 'gen', 'branch', 'warnings'}.

    A matrix is a list of (line, [floats]). Rows end at `;` or a line break, columns are
    split at blanks, tabs or commas, `...` continues a row, `%` starts a comment. Cell
    arrays (`mpc.bus_name = {...};`) are skipped; any other statement is NOT executed and
    reported as a warning (as rl2 does), so the two solvers see the same data.
    """
    file = str(path)
    try:
        lines = Path(path).read_text().splitlines()
    except OSError as e:
        raise CaseError(file, 0, f"cannot read: {e.strerror}") from None
    out = {"version": None, "base_mva": None, "matrices": {}, "warnings": []}
    not_executed = []
    cur = None  # (name, start line, rows, current row, current row's line)
    skipping_cell = False
    for no, raw in enumerate(lines, 1):
        text = raw.split("%", 1)[0]
        if skipping_cell:
            if "}" in text:
                skipping_cell = False
            continue
        if cur is None:
            s = text.strip()
            if not s or s.startswith("function"):
                continue
            m = re.match(r"mpc\.(\w+)\s*=\s*(.*)$", s)
            if not m:
                not_executed.append(no)
                continue
            name, rest = m.group(1), m.group(2).strip()
            if rest.startswith("["):
                if name in out["matrices"]:
                    raise CaseError(file, no, f"mpc.{name} is defined twice")
                cur = [name, no, [], [], None]
                text = rest[1:]
            elif rest.startswith("{"):
                skipping_cell = "}" not in rest
                continue
            elif name == "version":
                v = re.match(r"'([^']*)'\s*;?$", rest)
                if not v:
                    raise CaseError(file, no, f"mpc.version = {rest!r}: expected a quoted string")
                out["version"] = (no, v.group(1))
                continue
            elif name == "baseMVA":
                try:
                    out["base_mva"] = (no, float(rest.rstrip(";").strip()))
                except ValueError:
                    raise CaseError(file, no, f"mpc.baseMVA = {rest!r} is not a number") from None
                continue
            else:
                not_executed.append(no)
                continue
        # Inside a matrix.
        name, start, rows, row, row_line = cur
        end = "]" in text
        body = text.split("]", 1)[0] if end else text
        cont = "..." in body
        body = body.replace("...", " ")
        for k, chunk in enumerate(body.split(";")):
            if k > 0 and row:  # a `;` ends the row
                rows.append((row_line, row))
                row, row_line = [], None
            for tok in re.split(r"[\s,]+", chunk.strip()):
                if not tok:
                    continue
                try:
                    val = float(tok)
                except ValueError:
                    raise CaseError(file, no, f"mpc.{name}: {tok!r} is not a number") from None
                if row_line is None:
                    row_line = no
                row.append(val)
        if (not cont or end) and row:  # a line break ends the row
            rows.append((row_line, row))
            row, row_line = [], None
        if end:
            out["matrices"][name] = (start, rows)
            cur = None
        else:
            cur = [name, start, rows, row, row_line]
    if cur is not None:
        raise CaseError(file, cur[1], f"mpc.{cur[0]} = [ is never closed by ];")
    if skipping_cell:
        raise CaseError(file, len(lines), "a cell array { is never closed by }")
    if out["version"] is not None and out["version"][1] != "2":
        raise CaseError(file, out["version"][0],
                        f"mpc.version = '{out['version'][1]}': only format version 2 is read")
    if out["base_mva"] is None:
        raise CaseError(file, len(lines), "mpc.baseMVA is missing")
    if not out["base_mva"][1] > 0:
        raise CaseError(file, out["base_mva"][0], "mpc.baseMVA must be positive")
    for name, cols in (("bus", BUS_COLS), ("gen", GEN_COLS), ("branch", BRANCH_COLS)):
        if name not in out["matrices"]:
            raise CaseError(file, len(lines), f"mpc.{name} is missing")
        start, rows = out["matrices"][name]
        if not rows:
            raise CaseError(file, start, f"mpc.{name} has no rows")
        for line, r in rows:
            if len(r) < cols:
                raise CaseError(file, line, f"mpc.{name} row has {len(r)} columns, needs {cols}")
            if not all(math.isfinite(x) for x in r[:cols]):
                raise CaseError(file, line, f"mpc.{name} row holds Inf or NaN in its first {cols} columns")
    if not_executed:
        out["warnings"].append(
            f"{file}: lines {', '.join(map(str, not_executed[:5]))}{' ...' if len(not_executed) > 5 else ''} "
            "hold statements that were NOT executed (rl2 does not run them either)")
    return {
        "file": file,
        "base_mva": out["base_mva"][1],
        "bus": out["matrices"]["bus"][1],
        "gen": out["matrices"]["gen"][1],
        "branch": out["matrices"]["branch"][1],
        "warnings": out["warnings"],
    }


def resolve_case(arg):
    """A case file, or a scenario directory's case_file."""
    p = Path(arg)
    if p.is_dir():
        sc = p / "scenario.json"
        if sc.is_file():
            return p / json.loads(sc.read_text())["case_file"]
        ms = sorted(p.glob("*.m"))
        if len(ms) == 1:
            return ms[0]
        sys.exit(f"error: {p} is a directory without scenario.json and with {len(ms)} .m files")
    return p


# ----------------------------------------------------------------- power-grid-model input


def build_pgm(case, sk_va):
    """power-grid-model input data, the node ids of the buses and the loads' ids, P, Q."""
    from power_grid_model import ComponentType as C, DatasetType as D, LoadGenType, initialize_array

    file, base_mva = case["file"], case["base_mva"]
    buses = case["bus"]
    idx, slack = {}, None
    for k, (line, r) in enumerate(buses):
        bid = r[0]
        if not (bid >= 1 and bid.is_integer()):
            raise CaseError(file, line, f"bus number {bid} must be a positive integer")
        if bid in idx:
            raise CaseError(file, line, f"bus {int(bid)} appears twice")
        if r[1] not in (1, 2, 3):
            raise CaseError(file, line, f"bus {int(bid)} has type {r[1]}; supported: 1, 2, 3")
        if r[1] == 3:
            if slack is not None:
                raise CaseError(file, line, f"second slack bus {int(bid)}")
            slack = k
        if not r[9] > 0:
            raise CaseError(file, line, f"bus {int(bid)}: baseKV = {r[9]}; power-grid-model needs a rated voltage > 0")
        idx[bid] = k
    if slack is None:
        raise CaseError(file, buses[0][0], "no slack bus (type 3)")

    def bus_of(v, line, what):
        if v not in idx:
            raise CaseError(file, line, f"{what} refers to bus {v:g}, which is not in mpc.bus")
        return idx[v]

    n = len(buses)
    u_rated = np.array([r[9] * 1e3 for _, r in buses])  # V
    z_base = np.array([r[9] ** 2 / base_mva for _, r in buses])  # ohm

    # Generators: the slack's voltage; injections at PQ buses; PV buses refused.
    slack_vm = None
    gens = []  # (bus index, Pg MW, Qg MVAr)
    for line, r in case["gen"]:
        k = bus_of(r[0], line, "gen")
        if not r[7] > 0:
            continue
        if r[5] <= 0:
            raise CaseError(file, line, f"gen at bus {r[0]:g}: Vg = {r[5]} must be positive")
        kind = buses[k][1][1]
        if kind == 3:
            if slack_vm is None:
                slack_vm = r[5]
        elif kind == 2:
            raise CaseError(file, line, f"gen at PV bus {r[0]:g}: power-grid-model has no "
                            "voltage-controlled generator; only the slack may hold a voltage")
        else:
            gens.append((k, r[1], r[2]))
    if slack_vm is None:
        vm = buses[slack][1][7]
        slack_vm = vm if vm > 0 else 1.0

    next_id = n  # node ids are 0..n-1 (the bus's row), other components follow
    def ids(m):
        nonlocal next_id
        out = np.arange(next_id, next_id + m)
        next_id += m
        return out

    node = initialize_array(D.input, C.node, n)
    node["id"] = np.arange(n)
    node["u_rated"] = u_rated

    src = initialize_array(D.input, C.source, 1)
    src["id"] = ids(1)
    src["node"] = slack
    src["status"] = 1
    src["u_ref"] = slack_vm
    src["u_ref_angle"] = math.radians(buses[slack][1][8])
    src["sk"] = sk_va
    src["rx_ratio"] = 0.1
    src["z01_ratio"] = 1.0

    lines = []  # (from, to, r ohm, x ohm, c F)
    for line, r in case["branch"]:
        f, t = bus_of(r[0], line, "branch"), bus_of(r[1], line, "branch")
        if not r[10] > 0:
            continue  # out of service
        if f == t:
            raise CaseError(file, line, f"branch {r[0]:g}-{r[1]:g} connects a bus to itself")
        if r[8] not in (0.0, 1.0) or r[9] != 0.0:
            raise CaseError(file, line, f"branch {r[0]:g}-{r[1]:g}: tap ratio {r[8]:g}, shift "
                            f"{r[9]:g} deg is a transformer; this script models lines only")
        if u_rated[f] != u_rated[t]:
            raise CaseError(file, line, f"branch {r[0]:g}-{r[1]:g} joins {u_rated[f] / 1e3:g} kV "
                            f"and {u_rated[t] / 1e3:g} kV buses (a transformer); lines only")
        if r[2] == 0.0 and r[3] == 0.0:
            raise CaseError(file, line, f"branch {r[0]:g}-{r[1]:g} has zero impedance")
        zb = z_base[f]
        lines.append((f, t, r[2] * zb, r[3] * zb, (r[4] / zb) / (2 * math.pi * 50.0)))
    ln = initialize_array(D.input, C.line, len(lines))
    ln["id"] = ids(len(lines))
    ln["from_node"] = [x[0] for x in lines]
    ln["to_node"] = [x[1] for x in lines]
    ln["from_status"] = 1
    ln["to_status"] = 1
    ln["r1"] = [x[2] for x in lines]
    ln["x1"] = [x[3] for x in lines]
    ln["c1"] = [x[4] for x in lines]
    ln["tan1"] = 0.0
    ln["r0"], ln["x0"], ln["c0"], ln["tan0"] = ln["r1"], ln["x1"], ln["c1"], 0.0  # unused (symmetric)
    ln["i_n"] = 1e9

    load_bus = [k for k, (_, r) in enumerate(buses) if r[2] != 0.0 or r[3] != 0.0]
    load = initialize_array(D.input, C.sym_load, len(load_bus))
    load["id"] = ids(len(load_bus))
    load["node"] = load_bus
    load["status"] = 1
    load["type"] = LoadGenType.const_power
    load["p_specified"] = [buses[k][1][2] * 1e6 for k in load_bus]
    load["q_specified"] = [buses[k][1][3] * 1e6 for k in load_bus]

    gen = initialize_array(D.input, C.sym_gen, len(gens))
    gen["id"] = ids(len(gens))
    gen["node"] = [g[0] for g in gens]
    gen["status"] = 1
    gen["type"] = LoadGenType.const_power
    gen["p_specified"] = [g[1] * 1e6 for g in gens]
    gen["q_specified"] = [g[2] * 1e6 for g in gens]

    sh_bus = [k for k, (_, r) in enumerate(buses) if r[4] != 0.0 or r[5] != 0.0]
    sh = initialize_array(D.input, C.shunt, len(sh_bus))
    sh["id"] = ids(len(sh_bus))
    sh["node"] = sh_bus
    sh["status"] = 1
    # Gs, Bs are MW consumed / MVAr injected at 1 pu: y_pu = (Gs + j Bs) / baseMVA,
    # y_S = y_pu / z_base = (Gs + j Bs) 1e6 / u_rated^2; power-grid-model's b1 > 0 is
    # capacitive (injects Q), as MATPOWER's Bs.
    sh["g1"] = [buses[k][1][4] * 1e6 / u_rated[k] ** 2 for k in sh_bus]
    sh["b1"] = [buses[k][1][5] * 1e6 / u_rated[k] ** 2 for k in sh_bus]
    sh["g0"], sh["b0"] = sh["g1"], sh["b1"]

    data = {C.node: node, C.source: src, C.line: ln, C.sym_load: load}
    if len(gens):
        data[C.sym_gen] = gen
    if len(sh_bus):
        data[C.shunt] = sh
    bus_ids = [int(r[0]) for _, r in buses]
    return data, bus_ids, load["id"].copy(), load["p_specified"].copy(), load["q_specified"].copy()


# --------------------------------------------------------------------------------- rl2


def run_rl2(rl2, case_file, *extra):
    cmd = [str(rl2), "pf", "--case", str(case_file), "--json", *extra]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"error: {' '.join(cmd)} failed ({p.returncode}):\n{p.stderr.strip()}")
    return json.loads(p.stdout)


def processor():
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


# ------------------------------------------------------------------------------- main


def main():
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n")[0],
        epilog=__doc__.split("\n", 2)[2],
        formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("case", help="MATPOWER case file (version 2), or a scenario directory")
    ap.add_argument("-K", "--scenarios", type=int, default=1000, help="scenarios per batch and single calls timed (default 1000)")
    ap.add_argument("-R", "--repeats", type=int, default=5, help="batch repeats and rl2 runs; medians are reported (default 5)")
    ap.add_argument("-N", "--rl2-solves", type=int, default=1000, help="rl2 pf --repeat N (default 1000)")
    ap.add_argument("--tolerance", type=float, default=1e-8, help="power-grid-model error_tolerance (pu voltage) when timing (default 1e-8)")
    ap.add_argument("--threading", type=int, default=-1, help="power-grid-model threading of the batch: <0 sequential (default -1), 0 all hardware threads, >0 that many")
    ap.add_argument("--sk", type=float, default=1e20, help="short-circuit power of the slack source, VA (default 1e20: its voltage drop is negligible)")
    ap.add_argument("--rl2", default=str(REPO / "target" / "release" / "rl2"), help="the rl2 binary (default target/release/rl2)")
    ap.add_argument("--json", metavar="PATH", help="also write the final JSON line to PATH")
    ap.add_argument("--skip-check", action="store_true", help="do not fail on a voltage deviation above 1e-5 pu (still printed)")
    args = ap.parse_args()
    if args.scenarios < 2 or args.repeats < 1 or args.rl2_solves < 1:
        ap.error("-K must be >= 2, -R and -N >= 1")
    if not Path(args.rl2).is_file():
        sys.exit(f"error: rl2 binary {args.rl2} not found (cargo build --release, or --rl2 PATH)")

    from power_grid_model import CalculationMethod, ComponentType as C, DatasetType as D, PowerGridModel, initialize_array
    from power_grid_model.validation import assert_valid_input_data

    case_file = resolve_case(args.case)
    try:
        case = read_case(case_file)
        data, bus_ids, load_ids, p0, q0 = build_pgm(case, args.sk)
    except CaseError as e:
        sys.exit(f"error: {e}")
    for w in case["warnings"]:
        print(f"warning: {w}", file=sys.stderr)
    assert_valid_input_data(data, calculation_type="power_flow", symmetric=True)
    pgm_version = importlib.metadata.version("power-grid-model")
    n_bus = len(bus_ids)
    name = case_file.parent.name if case_file.stem == "case" else case_file.stem

    # 1. Correctness: one tight solve against rl2's.
    model = PowerGridModel(data, system_frequency=50.0)
    res = model.calculate_power_flow(
        symmetric=True, error_tolerance=1e-10, max_iterations=50,
        calculation_method=CalculationMethod.newton_raphson)
    u_pgm = dict(zip(res[C.node]["id"].tolist(), res[C.node]["u_pu"].tolist()))
    ref = run_rl2(args.rl2, case_file)
    u_rl2 = {b["bus"]: b["vm_pu"] for b in ref["buses"]}
    if set(u_rl2) != set(bus_ids):
        sys.exit(f"error: rl2 reports buses {sorted(set(u_rl2) ^ set(bus_ids))[:5]} ... that the case parse does not")
    dev = [(abs(u_pgm[k] - u_rl2[b]), b) for k, b in enumerate(bus_ids)]
    max_dev, worst_bus = max(dev)
    print(f"{name} ({case_file}): {n_bus} buses, {len(data[C.line])} lines, "
          f"{len(load_ids)} loads; power-grid-model {pgm_version}")
    print(f"check: max |V_pgm - V_rl2| = {max_dev:.2e} pu at bus {worst_bus} "
          f"(min V {min(u_pgm.values()):.6f} / rl2 {ref['min_vm_pu']:.6f} pu)")
    if max_dev > CHECK_TOL_PU and not args.skip_check:
        sys.exit(f"error: the voltages disagree by {max_dev:.2e} pu > {CHECK_TOL_PU:g} pu")

    K, R = args.scenarios, args.repeats
    out_types = {C.node: ["u_pu", "u_angle"]}  # columnar, voltages only
    calc = dict(symmetric=True, error_tolerance=args.tolerance, max_iterations=20,
                calculation_method=CalculationMethod.newton_raphson, output_component_types=out_types)

    # 2. Batch of K scenarios, alternating 100 % / 99 %.
    upd = initialize_array(D.update, C.sym_load, (K, len(load_ids)))
    f = np.where(np.arange(K) % 2 == 0, 1.0, 0.99)[:, None]
    upd["id"] = load_ids[None, :]
    upd["p_specified"] = p0[None, :] * f
    upd["q_specified"] = q0[None, :] * f
    model.calculate_power_flow(update_data={C.sym_load: upd[:2]}, threading=args.threading, **calc)  # warm-up
    batch_us = []
    for _ in range(R):
        t0 = time.perf_counter()
        out = model.calculate_power_flow(update_data={C.sym_load: upd}, threading=args.threading, **calc)
        batch_us.append((time.perf_counter() - t0) * 1e6 / K)
    u_b = out[C.node]["u_pu"]
    assert u_b.shape == (K, n_bus)
    batch_med = statistics.median(batch_us)

    # 3. Single calls: update() then calculate_power_flow(), alternating 100 % / 99 %.
    one = [upd[0], upd[1]]
    for i in range(20):  # warm-up
        model.update(update_data={C.sym_load: one[i % 2]})
        model.calculate_power_flow(**calc)
    single_us, update_us = [], []
    clk = time.perf_counter_ns
    for i in range(K):
        t0 = clk()
        model.update(update_data={C.sym_load: one[(i + 1) % 2]})
        t1 = clk()
        r = model.calculate_power_flow(**calc)
        t2 = clk()
        _ = r[C.node]["u_pu"]
        single_us.append((t2 - t0) / 1e3)
        update_us.append((t1 - t0) / 1e3)
    single_med = statistics.median(single_us)
    # The last single call used one[K % 2] = upd[K % 2]: batch scenario K % 2's voltages.
    batch_single_dev = float(np.max(np.abs(r[C.node]["u_pu"] - u_b[K % 2])))

    # 4. rl2's warm solves.
    rl2_runs = [run_rl2(args.rl2, case_file, "--repeat", str(args.rl2_solves)) for _ in range(R)]
    rl2_med = statistics.median(r["median_us"] for r in rl2_runs)
    rl2_min = min(r["min_us"] for r in rl2_runs)
    rl2_iters = rl2_runs[0]["iterations"]
    rl2_version = subprocess.run([args.rl2, "--version"], capture_output=True, text=True).stdout.strip()

    thr = "sequential" if args.threading < 0 else f"threading={args.threading}"
    print(f"pgm batch  ({K} scenarios, {thr}, median of {R}): {batch_med:10.2f} us/scenario  "
          f"= {batch_med / rl2_med:7.1f} x rl2")
    print(f"pgm single (update + calculate_power_flow, median of {K}): {single_med:10.2f} us/call  "
          f"= {single_med / rl2_med:7.1f} x rl2   (update alone {statistics.median(update_us):.2f} us)")
    print(f"rl2 pf --repeat {args.rl2_solves} (warm start, median of {R} runs): {rl2_med:10.2f} us/solve "
          f"(min {rl2_min:.2f}, {rl2_iters} iterations)")
    result = {
        "case": name, "case_file": str(case_file), "buses": n_bus,
        "lines": int(len(data[C.line])), "loads": int(len(load_ids)),
        "power_grid_model": pgm_version, "rl2": rl2_version,
        "python": platform.python_version(), "numpy": np.__version__,
        "processor": processor(), "cpus": __import__("os").cpu_count(),
        "max_voltage_deviation_pu": max_dev, "worst_bus": worst_bus,
        "batch_vs_single_deviation_pu": batch_single_dev,
        "scenarios": K, "repeats": R, "rl2_solves": args.rl2_solves,
        "tolerance": args.tolerance, "threading": args.threading, "sk_va": args.sk,
        "pgm_batch_us": batch_med, "pgm_batch_us_all": batch_us,
        "pgm_single_us": single_med, "pgm_single_update_us": statistics.median(update_us),
        "pgm_single_min_us": min(single_us),
        "rl2_us": rl2_med, "rl2_min_us": rl2_min, "rl2_iterations": rl2_iters,
        "ratio_batch": batch_med / rl2_med, "ratio_single": single_med / rl2_med,
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    line = json.dumps(result)
    print(line)
    if args.json:
        Path(args.json).write_text(line + "\n")


if __name__ == "__main__":
    main()
