#!/usr/bin/env python3
"""Convert MATPOWER's distribution feeders (ohms, kW, code at the end) to plain data.

MATPOWER's radial feeders (case22, case33bw, case69, case85, case118zh, case136ma,
case141) give branch r, x in ohms and loads in kW (case141: kVA at power factor 0.85)
and convert them with MATLAB statements after the data. rl2 does not execute MATLAB,
so this script applies exactly those statements once and writes the result as plain
MATPOWER data:

    Vbase = bus(1, BASE_KV) * 1e3            % V
    Sbase = baseMVA * 1e6                    % VA
    branch(:, [BR_R BR_X]) /= Vbase^2 / Sbase  % ohm -> pu on baseMVA
    bus(:, [PD QD]) /= 1e3                   % kW, kVAr -> MW, MVAr
    case141 only: QD = PD * sin(acos(0.85)); PD = PD * 0.85

Usage (from the repository root):
    python3 tools/convert_matpower.py /path/to/matpower/dir cases

It refuses to convert a file whose trailing code is not the expected conversion.
"""
import math
import os
import re
import sys

TARGETS = {
    "case33bw": "ieee33/case33bw.m",
    "case69": "ieee69/case69.m",
    "case22": "case22.m",
    "case85": "case85.m",
    "case118zh": "case118zh.m",
    "case136ma": "case136ma.m",
    "case141": "case141.m",
}

EXPECTED_CODE = [
    "Vbase = mpc.bus(1, BASE_KV) * 1e3;",
    "Sbase = mpc.baseMVA * 1e6;",
    "mpc.branch(:, [BR_R BR_X]) = mpc.branch(:, [BR_R BR_X]) / (Vbase^2 / Sbase);",
    "mpc.bus(:, [PD, QD]) = mpc.bus(:, [PD, QD]) / 1e3;",
]
PF_CODE = [
    "pf = 0.85;",
    "mpc.bus(:, QD) = mpc.bus(:, PD) * sin(acos(pf));",
    "mpc.bus(:, PD) = mpc.bus(:, PD) * pf;",
]


def fmt(x):
    if x == 0:
        return "0"
    s = repr(float(x))
    return s[:-2] if s.endswith(".0") else s


def convert(src, dst, name):
    lines = open(src, encoding="utf-8").read().splitlines()
    # Split off the conversion code: everything after the `];` closing gencost.
    gencost = next(i for i, l in enumerate(lines) if l.startswith("mpc.gencost"))
    end = next(i for i in range(gencost, len(lines)) if lines[i].strip() == "];")
    data, code = lines[: end + 1], lines[end + 1 :]
    code_stmts = [l.split("%")[0].strip() for l in code]
    code_stmts = [s for s in code_stmts if s]
    for stmt in EXPECTED_CODE:
        assert stmt in code_stmts, f"{src}: expected conversion `{stmt}` not found"
    with_pf = all(s in code_stmts for s in PF_CODE)
    assert with_pf == (name == "case141"), f"{src}: unexpected power-factor code"

    base_mva = float(re.search(r"mpc\.baseMVA\s*=\s*([0-9.eE+-]+)", "\n".join(data)).group(1))
    out, matrix, first_bus_kv, zbase = [], None, None, None
    # baseKV of bus 1 (first row of the bus matrix), as `mpc.bus(1, BASE_KV)` reads it.
    in_bus = False
    for l in data:
        if l.startswith("mpc.bus ="):
            in_bus = True
            continue
        if in_bus:
            cols = l.split("%")[0].replace(";", " ").split()
            if cols:
                first_bus_kv = float(cols[9])
                break
    zbase = (first_bus_kv * 1e3) ** 2 / (base_mva * 1e6)

    for l in data:
        s = l.strip()
        if s.startswith("mpc.bus =") or s.startswith("mpc.branch ="):
            matrix = "bus" if s.startswith("mpc.bus") else "branch"
            out.append(f"mpc.{matrix} = [")
            continue
        if matrix and s.startswith("];"):
            matrix = None
            out.append(l)
            continue
        if matrix and s and not s.startswith("%"):
            body, _, comment = l.partition("%")
            cols = body.replace(";", " ").split()
            vals = [float(c) for c in cols]
            if matrix == "bus":
                pd, qd = vals[2] / 1e3, vals[3] / 1e3
                if with_pf:
                    qd = pd * math.sin(math.acos(0.85))
                    pd = pd * 0.85
                vals[2], vals[3] = pd, qd
            else:
                vals[2] /= zbase
                vals[3] /= zbase
            row = "\t" + "\t".join(fmt(v) for v in vals) + ";"
            if comment:
                row += "\t%" + comment
            out.append(row)
            continue
        out.append(l)

    how = [
        "%",
        f"%   rl2: converted to plain data from MATPOWER's {name}.m",
        "%   (source: the MATPOWER distribution's data/ folder; license in",
        "%   LICENSE-MATPOWER in rl2's cases/ directory) by tools/convert_matpower.py,",
        "%   which applied the MATLAB conversion statements at the end of the original",
        "%   file once and dropped them:",
        f"%     r, x: ohms / (Vbase^2/Sbase) with Vbase = bus(1,BASE_KV) = {fmt(first_bus_kv)} kV,",
        f"%           Sbase = baseMVA = {fmt(base_mva)} MVA (Zbase = {zbase:.10g} ohm)",
        "%     Pd, Qd: kW, kVAr / 1e3 -> MW, MVAr",
    ]
    if with_pf:
        how.append("%     then (loads given in kVA): Qd = Pd*sin(acos(0.85)), Pd = Pd*0.85")
    how += [
        "%   So every value below is MW, MVAr and per unit on baseMVA; no code follows the data.",
    ]
    # Insert after the header comment block (the first run of `%` lines after `function`).
    i = 1
    while i < len(out) and out[i].startswith("%") and not out[i].startswith("%%"):
        i += 1
    out = out[:i] + how + out[i:]
    os.makedirs(os.path.dirname(dst), exist_ok=True)
    with open(dst + ".tmp", "w", encoding="utf-8") as f:
        f.write("\n".join(out) + "\n")
    os.replace(dst + ".tmp", dst)


def main():
    src_dir, out_dir = sys.argv[1], sys.argv[2]
    for name, rel in TARGETS.items():
        convert(os.path.join(src_dir, name + ".m"), os.path.join(out_dir, rel), name)
        print(f"{name}: {os.path.join(out_dir, rel)}")


if __name__ == "__main__":
    main()
