#!/usr/bin/env python3
"""Import one SimBench grid, or several stacked behind one slack bus, as an rl2 scenario
directory (MATPOWER case, profiles, scenario).

Command (from the repository root; the wheel is `pip download simbench==1.6.3 --no-deps
-d /tmp/simbench`, 91 MB):

    python3 tools/simbench_import.py \\
        --from /tmp/simbench/simbench-1.6.3-py3-none-any.whl \\
        --code 1-MV-rural--0-sw --out cases/simbench-mv-rural \\
        [--code CODE]... [--pf-result FILE [--pf-result-note TEXT]] [--dg BUS]... \\
        [--battery BUS]... [--name NAME] [--force]

cases/simbench-mv-rural was made by exactly

    python3 tools/simbench_import.py \\
        --from /tmp/simbench/simbench-1.6.3-py3-none-any.whl \\
        --code 1-MV-rural--0-sw --out cases/simbench-mv-rural \\
        --pf-result tests/fixtures/simbench/NodePFResult-1-MV-rural--0-sw.csv \\
        --pf-result-note "a stand-in for SimBench's NodePFResult, computed with pandapower 3.5.6 \\
from simbench 1.6.3 by tests/fixtures/simbench/make_node_pf_result.py"

`--code` given several times (repeats allowed) stacks the grids behind one slack bus (see
"Several grids" below). The radial feeder of 925 buses (924 branches) of the README's
scaling table, the three 20 kV MV grids 1-MV-rural, 1-MV-semiurb and 1-MV-comm each three
times behind one substation, not shipped (profiles.csv 22 MB), is made by exactly

    python3 tools/simbench_import.py \\
        --from /tmp/simbench/simbench-1.6.3-py3-none-any.whl \\
        --code 1-MV-rural--0-sw --code 1-MV-semiurb--0-sw --code 1-MV-comm--0-sw \\
        --code 1-MV-rural--0-sw --code 1-MV-semiurb--0-sw --code 1-MV-comm--0-sw \\
        --code 1-MV-rural--0-sw --code 1-MV-semiurb--0-sw --code 1-MV-comm--0-sw \\
        --out /tmp/simbench-mv-925

(1 + 3 x (93 + 113 + 102) = 925 buses: bus 1 and each grid's buses but its slack.) The
10 kV 1-MV-urban (136 buses but its slack) stacks too, as through an ideal transformer:
the four MV grids twice are 889 buses.

Python's standard library only. `--from` is the simbench wheel (or any zip) read in place,
or a folder: an unpacked wheel, a `1-complete_data-mixed-all-<s>-sw` folder or a per-grid
download of simbench.de (the folder holding Node.csv). Every error is one line on stderr
naming the file, the line (header = line 1) and the column, with exit status 1; the
scenario is written to a temporary directory beside `--out` and renamed into place only
when everything is written, so a failed import leaves no half-written scenario and an
existing `--out` untouched (`--force` is needed to replace one).

Which rows (mirroring simbench 1.6.3, networks/extract_simbench_grids_from_csv.py)
------------------------------------------------------------------------------------
A code `<version>-<level>-<type>--<scenario>-<sw|no_sw>` with one voltage level (no LV part:
`1-MV-rural--0-sw`, `1-LV-rural1--0-sw`, ...) names the subnet `<level><n>.101` (MV rural
= MV1.101; LV semiurb5 and urban6 are LV5.201, LV6.201) of the data set
`1-complete_data-mixed-all-<scenario>-sw`. As simbench's `_extract_csv_table_by_subnet`
does for such a code, a row is the grid's when its `subnet` split at `_` starts with the
subnet; rows of Node (and Switch, if neither end is an auxiliary node) also when the
second part is the subnet (the nodes on the upper side of the feeding transformers).
(simbench's "lv_hv" branch for Node/Switch compares an all-NaN frame and selects nothing;
its LV-subnet branches are empty for a single-level code.) Of these rows the case keeps
the grid's own voltage level (`voltLvl` 5 for MV, 7 for LV): the feeding transformers
(HV/MV) and the upper side are replaced by the slack.

Topology: every closed switch (`cond` = 1) merges its two nodes (bus-bus couplers and the
switches between a busbar and the auxiliary node at a line end alike); an open switch
leaves the auxiliary node at a line end floating, and that line is dropped. Its charging
is not: the cable stays energised from its closed end, as in SimBench's own power flow
(pandapower models an open line switch the same way), so the exact input admittance of
the open-ended line, y = jb/2 + 1/(z + 2/(jb)), becomes a bus shunt (Gs, Bs) at the
closed end. Leaving it out moves the MV-rural voltages by up to 8e-4 pu. The result
must be a tree fed by one slack: the low-side busbar of the feeding transformer(s) (two
transformers whose busbars are coupled count as one); a loop, an isolated node that
carries a load or generator, or several separate feeding busbars are errors. The `-sw`
variants are radial once the open loop-line switches are dropped; `no_sw` gives the same
case.

Lines: LineType r, x (ohm/km), b (uS/km) times the length, in per unit on baseMVA = 10
MVA and the nodes' rated voltage Node.vmR (kV): z_base = vmR^2 / 10. Buses are numbered
depth-first from the slack (bus 1), each feeder's buses consecutive.

The reference state, NodePFResult
---------------------------------
SimBench's NodePFResult is the power flow of the *static* element values: each load at
Load.pLoad/qLoad, each generator at RES.pRES/qRES, each storage at Storage.pStor/qStor
(what simbench calls the base case "bc", not one of the StudyCases hL, n1, hW, hPV, lW,
lPV, which scale it), the slack at the ExternalNet node's Node.vmSetp, every transformer at
its Transformer.tappos, angles reported without the transformers' vector-group shift.
Checked on the one NodePFResult at hand (1-LV-rural1--0-no_sw, as committed in
ie3-institute/simBench2psdm; the fixture of python/tests/test_simbench_import.py):
pandapower 3.5.6 on simbench's own conversion at those values reproduces all 15 voltages
to 4.1e-6 pu, the rounding of the file (5 decimals), and the angles to 5e-6 degrees once
the 150 degrees of the Dyn5 transformer are added; `rl2 pf` on this script's case of that
grid reproduces the file to 5.1e-6 pu. (That grid's transformer has autoTap 0, so whether
SimBench's power flow regulates an autoTap transformer, as the HV/MV ones of the MV grids
are, is not checked; the pandapower stand-in below keeps tappos.)
So case.m's bus Pd/Qd is that state: the sum of pLoad (qLoad) and pStor (qStor) at the bus
minus the sum of pRES (qRES), and the slack voltage is NodePFResult's vm at the slack
busbar; `rl2 pf --case case.m` then reproduces NodePFResult on the grid's level.

The simbench wheel (checked: 1.6.3) does NOT contain NodePFResult.csv; the per-grid
downloads of simbench.de do. Where the source has none, `--pf-result FILE` gives one in
NodePFResult's format (`node;vm;va;...`; it takes precedence over the source's).
cases/simbench-mv-rural was imported with
tests/fixtures/simbench/NodePFResult-1-MV-rural--0-sw.csv, which
tests/fixtures/simbench/make_node_pf_result.py computes with pandapower exactly as the LV
check above (the MV busbar comes out at 1.01366 pu, with 8.1 MW flowing back into the HV
grid). Without either, the slack voltage is the slack busbar's Node.vmSetp (the
set point of its transformer's tap controller) and no reference-pf.csv is written.

Several grids behind one slack (--code given more than once)
-------------------------------------------------------------
Each `--code` is read as above, in the given order; repeats are separate copies. The codes
must share one data set (one scenario digit) and one voltage level. Every grid's slack, the
low-side busbar of its feeding transformer(s), is merged into the one slack bus 1, as if all
the grids were fed from one substation busbar; here, unlike with one code, a grid whose
feeding transformers feed separate busbars (1-MV-urban: MV3.101 busbar1A and busbar1B, their
coupler open) has them all merged into bus 1 too. The other buses follow grid by grid, each
grid's buses consecutive and numbered depth first from its busbar as alone: bus 1, then
grid 1's buses 2..n1, grid 2's n1+1.., and so on, so a grid's bus b (b > 1) alone is bus
b + (the buses of the grids before it, bus 1 not counted) here, and `--dg` / `--battery`
take these stacked numbers. Each grid stays in per unit on its own Node.vmR (a 10 kV grid
on a 20 kV grid's bus 1 hangs on it as through an ideal transformer of ratio 1 pu); bus
1's Pd/Qd and shunt are the sum of the grids' slack busbars'. Loads, RES, storage and their
profile references are kept; the profile file holds the union of the referenced columns (each
once; SimBench's profile names are shared by all grids). Names written out (case.m's line
comments, bus-names.csv, the transformer list) stay unique: every node, line, transformer
and storage name of a grid whose code is given more than once gets ` #k`, k = the position
of its `--code` (1-based): `MV1.101 Bus 4 #1`, `MV1.101 Bus 4 #5`; a code given once keeps
SimBench's names. The slack voltage is grid 1's (NodePFResult's vm if the source has one,
otherwise Node.vmSetp: 1.025 pu in all four MV grids). `--pf-result` is an error with
several codes; a source's own NodePFResult (a per-grid download, one grid repeated) gives
reference-pf.csv and the self-check only if every grid has one at that same slack voltage
(the ideal slack decouples the grids, so each grid's NodePFResult holds in the stack), and
is not used for a grid whose feeding busbars were merged. Default devices: the one-grid rule
below applied to each grid by itself (its own peak-load and surplus steps, its own voltages,
which with the ideal slack are those it has in the stack), so two DGs and two batteries per
grid, each scaled by its own grid's peak load; a `--dg` / `--battery` device is scaled by the
peak of the grid its bus is in.

Output (in --out)
-----------------
case.m          MATPOWER version 2, baseMVA 10, MW/MVAr/per unit; the gen row of the slack.
profiles.csv    rl2's profile format (src/env/profiles.rs): `time,<col>,...`, 35,136 rows,
                time = interval start as ISO local time (CET/CEST, "clock":
                "eu_summer_time": on 2016-03-27 01:45 is followed by 03:00, on 2016-10-30
                02:00-02:45 appears twice), the factors exactly as SimBench gives them.
                Columns: `<profile>_pload`, `<profile>_qload` of the grid's loads (from
                LoadProfile.csv), the RES profiles (RESProfile.csv) and storage profiles
                (StorageProfile.csv; a name RESProfile also uses gets `_storage` appended)
                the grid uses, nothing else. Larger than --split-profiles-above MiB
                (default 8), it is written as profiles-loads.csv (the load columns) and
                profiles-generation.csv (the others), the same rows, both listed in
                scenario.json's "profiles": {"file": [...]}.
scenario.json   `loads`: one entry per Load row (P = pLoad * <profile>_pload[t], Q = qLoad *
                <profile>_qload[t]). PV plants (RES type PV*) are the agent's `pvs`, one
                per bus and profile (plants at the same bus with the same profile are
                added up), s_max_mva = the summed pRES, so that the availability
                s_max * profile is SimBench's P of the plant (its sR is what the inverter
                could do in Q; pRES = sR in the MV grids). Every other RES (wind, hydro,
                biomass, the LV-grid equivalents `lv_RES`) is an `injection` (P = pRES *
                profile, Q = qRES * profile). Storage of type PV_Storage (the home
                batteries behind the LV-grid equivalents of scenarios 1 and 2, which
                SimBench runs on a schedule) follows its StorageProfile column: an
                injection of -pStor (a load if pStor > 0). Other storage rows become
                `batteries` (p = +-sR, energy eStore, efficiency etaStore, ieee33's SOC
                limits and costs). s_max_mva is the smallest thermal rating
                sqrt(3) * vmR * iMax of the case's lines (the weakest line sets the one
                limit rl2 applies to every branch).
                DGs and batteries: `--dg BUS` / `--battery BUS` (repeatable; case bus
                numbers) place them; without `--dg`, two DGs go to the lowest-voltage bus at
                the step of the year with the largest total load and the lowest-voltage bus
                of another feeder; without `--battery`, two batteries go to the
                highest-voltage bus at the step with the largest surplus of generation
                (least load minus generation) and the highest of another feeder, DG buses
                excluded (voltages from this script's own radial power flow of that step,
                the PVs at their availability). Ratings are ieee33's (DG 0.8 MW, Q -0.4..0.6 MVAr,
                ramp 0.2 MW/step; battery +-0.5 MW, 2 MWh) times k = (the grid's coincident
                peak load of 2016) / 3.715 MW (ieee33's peak: case33bw's total load, whose
                profile is scaled to its annual maximum), to 4 significant digits; costs,
                SOC limits and efficiency are ieee33's. With several `--code`: this per grid
                (two DGs, two batteries in each, that grid's k; see "Several grids").
bus-names.csv   bus, SimBench node name (the busbar or node that stands for the bus), vmR,
                subnet, and all SimBench nodes merged into the bus.
reference-pf.csv  bus, node, vm_pu, va_deg: NodePFResult on the case's buses, va relative to
                the slack busbar.
NOTICE          SimBench's attribution and the ODbL 1.0.

The tariff, days and training noise are ieee33's (cases/ieee33/scenario.json).
"""

import argparse
import csv
import io
import json
import math
import os
import re
import shutil
import sys
import tempfile
import zipfile

PROG = "simbench_import"
BASE_MVA = 10.0
IEEE33_PEAK_MW = 3.715
STEPS_2016 = 366 * 96

# ieee33's scenario values (cases/ieee33/scenario.json), copied so that the importer runs
# from anywhere; python/tests/test_simbench_import.py checks they are still the same.
IEEE33_TARIFF = {
    "buy": [
        {"from": "00:00", "to": "08:00", "price_per_kwh": 0.3},
        {"from": "08:00", "to": "10:00", "price_per_kwh": 0.6},
        {"from": "10:00", "to": "15:00", "price_per_kwh": 1.0},
        {"from": "15:00", "to": "18:00", "price_per_kwh": 0.6},
        {"from": "18:00", "to": "21:00", "price_per_kwh": 1.0},
        {"from": "21:00", "to": "22:00", "price_per_kwh": 0.6},
        {"from": "22:00", "to": "24:00", "price_per_kwh": 0.3},
    ],
    "sell_fraction_of_buy": 0.5,
}
IEEE33_DG = {"p_min_mw": 0.0, "p_max_mw": 0.8, "q_min_mvar": -0.4, "q_max_mvar": 0.6,
             "ramp_mw_per_step": 0.2, "p_initial_mw": 0.0, "cost_per_kwh": 0.55}
IEEE33_BATTERY = {"p_min_mw": -0.5, "p_max_mw": 0.5, "energy_mwh": 2.0,
                  "soc_min_frac": 0.1, "soc_max_frac": 0.9, "soc_initial_frac": 0.5,
                  "efficiency": 0.95, "cost_charge_per_kwh": 0.02,
                  "cost_discharge_per_kwh": 0.02}
SCALED_DG_KEYS = ("p_max_mw", "q_min_mvar", "q_max_mvar", "ramp_mw_per_step")
SCALED_BATTERY_KEYS = ("p_min_mw", "p_max_mw", "energy_mwh")

# simbench's _grid_number_dict and the subnet rule of _simple_hv_subnet_determination.
GRID_NUMBERS = {
    "EHV": {"mixed": 1},
    "HV": {"mixed": 1, "urban": 2},
    "MV": {"rural": 1, "semiurb": 2, "urban": 3, "comm": 4},
    "LV": {"rural1": 1, "rural2": 2, "rural3": 3, "semiurb4": 4, "semiurb5": 5, "urban6": 6},
}
VOLT_LEVEL = {"EHV": 1, "HV": 3, "MV": 5, "LV": 7}

NOTICE_TEXT = """\
SimBench data (c) University of Kassel, TU Dortmund, RWTH Aachen University, Fraunhofer IEE,
https://simbench.de , made available under the Open Database License 1.0 (ODbL),
https://opendatacommons.org/licenses/odbl/1-0/ ; contents under the Database Contents
License 1.0, https://opendatacommons.org/licenses/dbcl/1-0/ .

The files of this directory (case.m, the profile file or files, scenario.json,
bus-names.csv, reference-pf.csv) are a derived database of SimBench: {grids} of the data set
{dataset}, {source}, converted by rl2's tools/simbench_import.py (rows of the grid
selected, switches resolved, values converted to per unit; profile values unchanged,
time stamps rewritten as ISO 8601). They are offered under the same license, the ODbL 1.0:
anyone who redistributes them, or a database derived from them, must keep this attribution
and offer it under the same license. The ODbL covers these data files only, not rl2's
source code. The DG and battery entries of scenario.json are rl2's, not SimBench's.

reference-pf.csv: {pf_source}
"""


class Failure(Exception):
    """An import error: printed as one line, exit status 1."""


def fail(where, message):
    raise Failure(f"{where}: {message}")


def natural_key(s):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", s)]


# ---------------------------------------------------------------------------------------
# Reading the source: a zip (the wheel) or a folder.


class Source:
    """The CSV files of one SimBench data set, in a zip archive or a folder."""

    def __init__(self, path, dataset):
        self.path = path
        self.dataset = dataset
        if not os.path.exists(path):
            fail(path, "no such file or directory (--from)")
        if os.path.isdir(path):
            self.zip = None
            candidates = [path, os.path.join(path, "simbench", "networks", dataset),
                          os.path.join(path, "networks", dataset), os.path.join(path, dataset)]
            found = [c for c in candidates if os.path.isfile(os.path.join(c, "Node.csv"))]
            if not found:
                fail(path, f"no Node.csv in it, nor in simbench/networks/{dataset}/ "
                     "(--from must be the simbench wheel, an unpacked wheel or a folder "
                     "of SimBench CSV files)")
            self.folder = found[0]
        else:
            try:
                self.zip = zipfile.ZipFile(path)
            except (zipfile.BadZipFile, OSError) as e:
                fail(path, f"not a zip archive ({e}); --from must be the simbench wheel "
                     "or a folder of SimBench CSV files")
            names = self.zip.namelist()
            wanted = f"simbench/networks/{dataset}/"
            if any(n == wanted + "Node.csv" for n in names):
                self.folder = wanted
            else:
                dirs = sorted({n[: -len("Node.csv")] for n in names
                               if n == "Node.csv" or n.endswith("/Node.csv")})
                if len(dirs) == 1:
                    self.folder = dirs[0]
                elif not dirs:
                    fail(path, f"no {wanted}Node.csv in the archive (is it the simbench "
                         "wheel?)")
                else:
                    fail(path, f"no {wanted}Node.csv in the archive, and Node.csv in "
                         f"{len(dirs)} other folders ({', '.join(d or '.' for d in dirs[:4])}"
                         f"{', ...' if len(dirs) > 4 else ''})")

    def display(self, table):
        if self.zip is None:
            return os.path.join(self.folder, table + ".csv")
        return f"{self.path}[{self.folder}{table}.csv]"

    def exists(self, table):
        if self.zip is None:
            return os.path.isfile(os.path.join(self.folder, table + ".csv"))
        try:
            self.zip.getinfo(self.folder + table + ".csv")
            return True
        except KeyError:
            return False

    def open_text(self, table):
        name = self.display(table)
        if not self.exists(table):
            where = "in the archive" if self.zip is not None else "in " + self.folder
            fail(name, f"missing: the grid needs {table}.csv and there is none {where}")
        try:
            if self.zip is None:
                return open(os.path.join(self.folder, table + ".csv"), encoding="utf-8-sig",
                            newline="")
            raw = self.zip.open(self.folder + table + ".csv")
            return io.TextIOWrapper(raw, encoding="utf-8-sig", newline="")
        except (OSError, zipfile.BadZipFile) as e:
            fail(name, f"cannot be read: {e}")


class Row:
    """One CSV row: its file, line number and fields by column name."""

    __slots__ = ("table", "line", "fields")

    def __init__(self, table, line, fields):
        self.table = table
        self.line = line
        self.fields = fields

    def where(self, column):
        return f"{self.table.name}: line {self.line}, column `{column}`"

    def text(self, column, null_ok=False):
        value = self.fields[self.table.index[column]].strip()
        if value in ("", "NULL"):
            if null_ok:
                return None
            fail(self.where(column), f"`{value or 'empty'}` where a value is required")
        return value

    def number(self, column, null_ok=False, positive=False, non_negative=False):
        value = self.text(column, null_ok=null_ok)
        if value is None:
            return None
        try:
            x = float(value)
        except ValueError:
            x = math.nan
        if not math.isfinite(x):
            fail(self.where(column), f"`{value}` is not a finite number")
        if positive and not x > 0:
            fail(self.where(column), f"{value} must be positive")
        if non_negative and x < 0:
            fail(self.where(column), f"{value} must not be negative")
        return x


class Table:
    """A whole SimBench table in memory (the element and type tables)."""

    def __init__(self, source, name, columns):
        self.name = source.display(name)
        self.rows = []
        with source.open_text(name) as f:
            try:
                reader = csv.reader(f, delimiter=";")
                header = next(reader, None)
                if header is None:
                    fail(self.name, "empty file (no header line)")
                self.header = [h.strip() for h in header]
                self.index = {h: i for i, h in enumerate(self.header)}
                for c in columns:
                    if c not in self.index:
                        fail(f"{self.name}: line 1, column `{c}`",
                             f"missing from the header ({';'.join(self.header)})")
                for fields in reader:
                    line = reader.line_num
                    if not fields or all(not x.strip() for x in fields):
                        continue
                    check_field_count(self.name, line, self.header, fields)
                    self.rows.append(Row(self, line, fields))
            except csv.Error as e:
                fail(f"{self.name}: line {reader.line_num}", f"malformed CSV: {e}")
            except UnicodeDecodeError as e:
                fail(self.name, f"not UTF-8 text: {e}")


def check_field_count(name, line, header, fields):
    if len(fields) < len(header):
        fail(f"{name}: line {line}, column `{header[len(fields)]}`",
             f"missing: the row has {len(fields)} fields, the header {len(header)}")
    if len(fields) > len(header):
        fail(f"{name}: line {line}, column {len(header) + 1} (after `{header[-1]}`)",
             f"extra field: the row has {len(fields)} fields, the header {len(header)}")


# ---------------------------------------------------------------------------------------
# The grid code.


def parse_code(code):
    """`1-MV-rural--0-sw` -> (subnet, level, scenario, dataset)."""
    where = f"--code {code}"
    parts = code.split("-")
    if len(parts) != 6:
        fail(where, "not a SimBench code <version>-<levels>-<type>-<grid>-<scenario>-<sw|"
             "no_sw>, e.g. 1-MV-rural--0-sw")
    version, levels, kind, lv_grid, scenario, switches = parts
    if version != "1":
        fail(where, f"unknown SimBench version `{version}` (only 1 exists)")
    if levels == "complete_data" or levels not in VOLT_LEVEL:
        if levels == "complete_data" or re.fullmatch(r"(EHV|HV|MV|LV)+", levels):
            fail(where, f"`{levels}` spans several voltage levels; this importer makes one "
                 "radial feeder with its slack at the feeding transformer, so give a "
                 "single-level code such as 1-MV-rural--0-sw or 1-LV-rural1--0-sw")
        fail(where, f"unknown voltage level `{levels}` (known: {', '.join(VOLT_LEVEL)})")
    types = GRID_NUMBERS[levels]
    if kind not in types:
        fail(where, f"unknown {levels} grid type `{kind}` (known: {', '.join(types)})")
    if lv_grid != "":
        fail(where, f"a single-level code has no lower-grid part (`{lv_grid}`): "
             f"1-{levels}-{kind}--{scenario}-{switches}")
    if scenario not in ("0", "1", "2"):
        fail(where, f"unknown scenario `{scenario}` (known: 0, 1, 2)")
    if switches not in ("sw", "no_sw"):
        fail(where, f"unknown switch representation `{switches}` (sw or no_sw)")
    n = types[kind]
    subnet = f"{levels}{n}" + (".101" if levels in ("MV", "LV") else "")
    if subnet in ("LV5.101", "LV6.101"):
        subnet = subnet[:-3] + "201"
    return subnet, VOLT_LEVEL[levels], scenario, f"1-complete_data-mixed-all-{scenario}-sw"


def subnet_parts(row):
    parts = (row.text("subnet", null_ok=True) or "").split("_")
    return parts[0], (parts[1] if len(parts) > 1 else None)


def level_of(row):
    value = row.number("voltLvl")
    if value != int(value):
        fail(row.where("voltLvl"), f"{value} is not a whole number")
    return int(value)


# ---------------------------------------------------------------------------------------
# Union-find over nodes.


class Merge:
    def __init__(self, names):
        self.parent = {n: n for n in names}

    def find(self, n):
        root = n
        while self.parent[root] != root:
            root = self.parent[root]
        while self.parent[n] != root:
            self.parent[n], n = root, self.parent[n]
        return root

    def union(self, a, b):
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            self.parent[max(ra, rb, key=natural_key)] = min(ra, rb, key=natural_key)


# ---------------------------------------------------------------------------------------
# The grid.


class Grid:
    pass


def build_grid(source, code, level_want, subnet, pf_result_path, merge_feeding=False):
    """One grid. merge_feeding (stacking several --code): several separate feeding busbars
    are merged into the one slack instead of being an error, and then the grid's
    NodePFResult is not used (one slack voltage for busbars SimBench feeds separately)."""
    g = Grid()
    g.code = code
    g.subnet = subnet

    def ours(row, second_too=False):
        first, second = subnet_parts(row)
        return first == subnet or (second_too and second == subnet)

    # --- nodes
    nodes_t = Table(source, "Node", ["id", "type", "vmSetp", "vmR", "vmMin", "vmMax",
                                     "subnet", "voltLvl"])
    node_type = {}
    for r in nodes_t.rows:
        node_type[r.text("id")] = r.text("type")
    grid_nodes = {}
    for r in nodes_t.rows:
        if ours(r, second_too=True):
            name = r.text("id")
            if name in grid_nodes:
                fail(r.where("id"), f"node `{name}` appears twice (first on line "
                     f"{grid_nodes[name].line})")
            grid_nodes[name] = r
    if not grid_nodes:
        fail(f"{nodes_t.name}: column `subnet`", f"no row belongs to subnet {subnet} "
             f"(grid {code}); is it the right data set?")
    level_nodes = {n: r for n, r in grid_nodes.items() if level_of(r) == level_want}
    if not level_nodes:
        fail(f"{nodes_t.name}: column `voltLvl`", f"no node of subnet {subnet} has voltLvl "
             f"{level_want}")
    g.vn_kv = {n: r.number("vmR", positive=True) for n, r in level_nodes.items()}
    merge = Merge(level_nodes)

    # --- switches: closed ones merge their nodes
    sw_t = Table(source, "Switch", ["id", "nodeA", "nodeB", "cond", "subnet", "voltLvl"])
    g.n_switches = g.n_open_switches = 0
    open_switch_nodes = set()
    for r in sw_t.rows:
        first, second = subnet_parts(r)
        if subnet not in (first, second):
            continue
        a, b = r.text("nodeA"), r.text("nodeB")
        for col, n in (("nodeA", a), ("nodeB", b)):
            if n not in node_type:
                fail(r.where(col), f"node `{n}` is not in {nodes_t.name}")
        bus_bus = node_type[a] != "auxiliary" and node_type[b] != "auxiliary"
        if not (first == subnet or bus_bus):
            continue
        if a not in level_nodes or b not in level_nodes:
            continue  # the upper side of the feeding transformers
        cond = r.number("cond")
        if cond not in (0.0, 1.0):
            fail(r.where("cond"), f"`{r.text('cond')}` is neither 0 (open) nor 1 (closed)")
        g.n_switches += 1
        if cond == 1.0:
            merge.union(a, b)
        else:
            g.n_open_switches += 1
            open_switch_nodes.update((a, b))

    # --- feeding transformers: their low side is the slack
    tr_t = Table(source, "Transformer", ["id", "nodeHV", "nodeLV", "subnet", "voltLvl"])
    feeding = []
    for r in tr_t.rows:
        if not ours(r):
            continue
        hv, lv = r.text("nodeHV"), r.text("nodeLV")
        for col, n in (("nodeHV", hv), ("nodeLV", lv)):
            if n not in node_type:
                fail(r.where(col), f"node `{n}` is not in {nodes_t.name}")
        if hv in level_nodes and lv in level_nodes:
            fail(r.where("id"), f"transformer `{r.text('id')}` lies inside the grid's "
                 "voltage level; only feeding transformers (upper level to this one) are "
                 "supported")
        if lv in level_nodes:
            feeding.append((r, lv))
    if not feeding:
        fail(f"{tr_t.name}: column `nodeLV`", f"no transformer of subnet {subnet} feeds "
             f"its voltLvl-{level_want} nodes, so there is no slack")

    # --- shunts: not supported (none in SimBench's MV and LV grids)
    if source.exists("Shunt"):
        sh_t = Table(source, "Shunt", ["id", "node", "subnet", "voltLvl"])
        for r in sh_t.rows:
            if ours(r) and r.text("node") in level_nodes:
                fail(r.where("node"), "shunt elements are not supported by this importer")

    # --- elements at the nodes
    def element_rows(table, columns):
        t = Table(source, table, columns)
        out = []
        for r in t.rows:
            if not ours(r):
                continue
            n = r.text("node")
            if n not in node_type:
                fail(r.where("node"), f"node `{n}` is not in {nodes_t.name}")
            if n not in level_nodes:
                fail(r.where("node"), f"node `{n}` is not a voltLvl-{level_want} node of "
                     f"{subnet}; elements off the grid's level are not supported")
            out.append(r)
        return t, out

    load_t, loads = element_rows("Load", ["id", "node", "profile", "pLoad", "qLoad", "sR",
                                          "subnet", "voltLvl"])
    res_t, res = element_rows("RES", ["id", "node", "type", "profile", "pRES", "qRES", "sR",
                                      "subnet", "voltLvl"])
    stor = []
    if source.exists("Storage"):
        _, stor = element_rows("Storage", ["id", "node", "type", "profile", "pStor", "qStor",
                                           "sR", "eStore", "etaStore", "subnet", "voltLvl"])
    g.load_rows, g.res_rows, g.stor_rows = loads, res, stor

    # --- lines
    lt_t = Table(source, "LineType", ["id", "r", "x", "b", "iMax"])
    line_types = {r.text("id"): r for r in lt_t.rows}
    line_t = Table(source, "Line", ["id", "nodeA", "nodeB", "type", "length", "subnet",
                                    "voltLvl"])
    lines = []
    for r in line_t.rows:
        if not ours(r):
            continue
        a, b = r.text("nodeA"), r.text("nodeB")
        for col, n in (("nodeA", a), ("nodeB", b)):
            if n not in node_type:
                fail(r.where(col), f"node `{n}` is not in {nodes_t.name}")
        if a not in level_nodes or b not in level_nodes:
            fail(r.where("nodeA"), f"line `{r.text('id')}` leaves the grid's voltage level "
                 f"({a} - {b})")
        t = r.text("type")
        if t not in line_types:
            fail(r.where("type"), f"line type `{t}` is not in {lt_t.name}")
        lines.append(r)

    # --- classes (buses) and what hangs on them
    def index_classes():
        members = {}
        for n in level_nodes:
            members.setdefault(merge.find(n), []).append(n)
        has_element = set(merge.find(r.text("node")) for r in loads + res + stor)
        line_ends = {}
        for r in lines:
            for col in ("nodeA", "nodeB"):
                c = merge.find(r.text(col))
                line_ends[c] = line_ends.get(c, 0) + 1
        return members, has_element, line_ends

    members, has_element, line_ends = index_classes()

    def floating(c):
        """An end left open: auxiliary nodes only, nothing attached but this one line."""
        return (all(node_type[n] == "auxiliary" for n in members[c]) and c not in has_element
                and line_ends.get(c, 0) == 1 and any(n in open_switch_nodes for n in members[c]))

    slack_classes = []
    for r, lv in feeding:
        c = merge.find(lv)
        if all(node_type[n] == "auxiliary" for n in members[c]) and line_ends.get(c, 0) == 0:
            continue  # the transformer is switched off on its low side
        if c not in slack_classes:
            slack_classes.append(c)
    if not slack_classes:
        fail(f"{sw_t.name}: column `cond`", "every feeding transformer is switched off")
    g.merged_feeding = []
    if len(slack_classes) > 1 and merge_feeding:
        g.merged_feeding = [rep_name(members[c], node_type) for c in slack_classes]
        for c in slack_classes[1:]:
            merge.union(slack_classes[0], c)
        members, has_element, line_ends = index_classes()
        slack_classes = [merge.find(slack_classes[0])]
    if len(slack_classes) > 1:
        names = ", ".join(f"`{rep_name(members[c], node_type)}`" for c in slack_classes)
        fail(f"{tr_t.name}: column `nodeLV`", f"{len(slack_classes)} separate feeding busbars "
             f"({names}); rl2's feeder has one slack")
    slack = slack_classes[0]

    branches, open_lines = [], []
    for r in lines:
        ca, cb = merge.find(r.text("nodeA")), merge.find(r.text("nodeB"))
        fa, fb = floating(ca), floating(cb)
        lt = line_types[r.text("type")]
        length = r.number("length", positive=True)
        entry = {"row": r, "name": r.text("id"), "a": ca, "b": cb, "length": length,
                 "r_ohm": lt.number("r", non_negative=True) * length,
                 "x_ohm": lt.number("x", non_negative=True) * length,
                 "b_us": lt.number("b", non_negative=True) * length,
                 "i_max_a": lt.number("iMax", positive=True)}
        if entry["r_ohm"] == 0 and entry["x_ohm"] == 0:
            fail(lt.where("r"), f"line type `{lt.text('id')}` has zero impedance")
        if fa and fb:
            open_lines.append((entry, None))
        elif fa or fb:
            open_lines.append((entry, cb if fa else ca))
        else:
            if ca == cb:
                fail(r.where("nodeB"), f"line `{r.text('id')}` starts and ends at the same bus "
                     "once the closed switches are merged")
            branches.append(entry)

    # --- tree check and numbering (depth first from the slack, feeders consecutive)
    adjacency = {}
    for e in branches:
        adjacency.setdefault(e["a"], []).append(e)
        adjacency.setdefault(e["b"], []).append(e)
    for c in adjacency:
        adjacency[c].sort(key=lambda e: natural_key(e["row"].text("id")))
    order, parent_edge = [slack], {slack: None}
    stack = [(slack, iter(adjacency.get(slack, [])))]
    while stack:
        c, it = stack[-1]
        e = next(it, None)
        if e is None:
            stack.pop()
            continue
        if e is parent_edge[c]:
            continue
        other = e["b"] if e["a"] == c else e["a"]
        if other in parent_edge:
            fail(e["row"].where("id"), f"the grid is not radial once the switches are "
                 f"resolved: line `{e['row'].text('id')}` closes a loop (between "
                 f"`{rep_name(members[c], node_type)}` and "
                 f"`{rep_name(members[other], node_type)}`); check the switch states in "
                 f"{sw_t.name}")
        parent_edge[other] = e
        order.append(other)
        stack.append((other, iter(adjacency.get(other, []))))
    reached = set(order)
    for e in branches:
        if e["a"] not in reached:
            fail(e["row"].where("id"), f"line `{e['row'].text('id')}` is not connected to the "
                 f"slack busbar `{rep_name(members[slack], node_type)}`")
    for r in loads + res + stor:
        c = merge.find(r.text("node"))
        if c not in reached:
            fail(r.where("node"), f"node `{r.text('node')}` is not connected to the slack "
                 f"busbar `{rep_name(members[slack], node_type)}` (open switches?)")
    for entry, closed_end in open_lines:
        if closed_end is not None and closed_end not in reached:
            fail(entry["row"].where("id"), f"open line `{entry['row'].text('id')}` hangs on "
                 "a bus not connected to the slack")

    g.bus_of = {c: k + 1 for k, c in enumerate(order)}
    g.order = order
    g.members = {c: sorted(members[c], key=natural_key) for c in order}
    g.rep = {c: rep_name(members[c], node_type) for c in order}
    g.node_rows = level_nodes
    g.merge = merge
    g.parent = {}
    for c in order[1:]:
        e = parent_edge[c]
        g.parent[c] = e["a"] if e["b"] == c else e["b"]
    g.branch_of = {c: parent_edge[c] for c in order[1:]}
    g.open_lines = open_lines
    g.slack = slack
    g.feeding = feeding
    g.n_lines_total = len(lines)
    g.nodes_table = nodes_t.name
    g.line_table = line_t.name
    # What stack_grids generalises: the bus of each element row, the copy (--code) of each
    # bus and row, the names written out.
    g.node_row = {c: level_nodes[g.rep[c]] for c in order}
    g.element_bus = {r: g.bus_of[merge.find(r.text("node"))] for r in loads + res + stor}
    g.element_copy = {r: 0 for r in loads + res + stor}
    g.copy_of = {c: 0 for c in order}
    g.codes = [code]
    g.namers = [lambda x: x]
    g.feeding_names = [r.text("id") for r, _ in feeding]

    # --- per-unit data
    for c in order:
        kv = {g.vn_kv[n] for n in members[c]}
        if len(kv) > 1:
            fail(f"{nodes_t.name}: column `vmR`", f"nodes merged into one bus have different "
                 f"rated voltages {sorted(kv)} ({', '.join(g.members[c])})")
    g.kv = {c: g.vn_kv[members[c][0]] for c in order}
    g.shunt = {c: 0j for c in order}  # MW + j MVAr consumed at 1 pu
    for entry, closed_end in open_lines:
        if closed_end is None:
            continue
        zb = g.kv[closed_end] ** 2 / BASE_MVA
        z = complex(entry["r_ohm"], entry["x_ohm"]) / zb
        ysh = 1j * entry["b_us"] * 1e-6 * zb
        y = ysh / 2 + (1 / (z + 2 / ysh) if ysh != 0 else 0)
        g.shunt[closed_end] += y.conjugate() * BASE_MVA
    for c in order[1:]:
        e = g.branch_of[c]
        if g.kv[e["a"]] != g.kv[e["b"]]:
            fail(e["row"].where("id"), "the line joins nodes of different rated voltage")
        zb = g.kv[c] ** 2 / BASE_MVA
        e["r_pu"], e["x_pu"] = e["r_ohm"] / zb, e["x_ohm"] / zb
        e["b_pu"] = e["b_us"] * 1e-6 * zb
        e["rate_mva"] = math.sqrt(3) * g.kv[c] * e["i_max_a"] / 1e3

    # --- static state: Pd, Qd
    g.pd = {c: 0.0 for c in order}
    g.qd = {c: 0.0 for c in order}
    for r in loads:
        c = merge.find(r.text("node"))
        g.pd[c] += r.number("pLoad")
        g.qd[c] += r.number("qLoad")
    for r in res:
        c = merge.find(r.text("node"))
        g.pd[c] -= r.number("pRES")
        g.qd[c] -= r.number("qRES")
    for r in stor:
        c = merge.find(r.text("node"))
        g.pd[c] += r.number("pStor")
        g.qd[c] += r.number("qStor")

    # --- NodePFResult: the slack voltage and the reference
    g.reference = None
    pf_name = None
    if pf_result_path:
        pf_t = Table(FileSource(pf_result_path), "NodePFResult", ["node", "vm", "va"])
        pf_name = pf_t.name
        g.pf_source = f"from {os.path.basename(pf_result_path)}, given by --pf-result" + (
            " in place of the source's NodePFResult.csv" if source.exists("NodePFResult")
            else " because the source has no NodePFResult.csv")
    elif source.exists("NodePFResult") and not g.merged_feeding:
        pf_t = Table(source, "NodePFResult", ["node", "vm", "va"])
        pf_name = pf_t.name
        g.pf_source = (f"NodePFResult.csv of the source ({pf_t.name}), SimBench's power flow "
                       "of the static element values")
    if pf_name is not None:
        vm_va = {}
        for r in pf_t.rows:
            vm_va[r.text("node")] = (r.number("vm", positive=True), r.number("va"), r)
        g.reference = {}
        for c in order:
            known = [vm_va[n] for n in g.members[c] if n in vm_va]
            if not known:
                fail(f"{pf_name}: column `node`", f"no row for bus {g.bus_of[c]} "
                     f"(`{g.rep[c]}`, nodes {', '.join(g.members[c])})")
            vm, va, r = known[0]
            for vm2, va2, r2 in known[1:]:
                if abs(vm2 - vm) > 1e-4:
                    fail(r2.where("vm"), f"{vm2} differs from {vm} (line {r.line}) although "
                         "the nodes are merged by closed switches")
            g.reference[c] = (vm, va)
        g.slack_vm = g.reference[slack][0]
        va0 = g.reference[slack][1]
        g.reference = {c: (vm, va - va0) for c, (vm, va) in g.reference.items()}
        g.slack_vm_source = f"NodePFResult's vm at `{g.rep[slack]}`"
    else:
        g.pf_source = None
        setp = [level_nodes[n].number("vmSetp", null_ok=True) for n in g.members[slack]]
        setp = [v for v in setp if v is not None]
        if not setp:
            fail(f"{nodes_t.name}: column `vmSetp`", f"the slack busbar `{g.rep[slack]}` has no "
                 "voltage set point, and there is no NodePFResult (give --pf-result)")
        g.slack_vm = setp[0]
        g.slack_vm_source = f"Node.vmSetp of `{g.rep[slack]}` (no NodePFResult at hand)"
    g.no_reference_note = (None if g.reference is not None else
                           "no NodePFResult: slack voltage from Node.vmSetp, no reference-pf.csv")
    return g


def stack_grids(grids, codes):
    """Several grids behind one slack: each grid's slack busbar is merged into bus 1, its
    other buses follow the previous grids' (in --code order, each numbered depth first as
    alone). Class keys become (copy, class), the slack ("slack",). The names of a grid
    whose code is given more than once get ` #<copy>` (1-based position of its --code)."""
    s = Grid()
    slack = ("slack",)
    s.slack = slack
    s.codes = list(codes)
    s.code = " + ".join(codes)
    s.subnet = ", ".join(g.subnet for g in grids)
    s.namers = []
    s.order = [slack]
    s.parent, s.branch_of, s.rep, s.kv, s.node_row = {}, {}, {}, {}, {}
    s.members = {slack: []}
    s.shunt, s.pd, s.qd = {slack: 0j}, {slack: 0.0}, {slack: 0.0}
    s.copy_of = {}
    s.open_lines, s.load_rows, s.res_rows, s.stor_rows, s.feeding_names = [], [], [], [], []
    s.element_copy, s.element_bus = {}, {}
    s.n_switches = sum(g.n_switches for g in grids)
    s.n_open_switches = sum(g.n_open_switches for g in grids)
    s.n_lines_total = sum(g.n_lines_total for g in grids)
    s.merged_feeding = []
    keys = []
    for k, g in enumerate(grids):
        if codes.count(codes[k]) > 1:
            nm = (lambda suffix: lambda x: x + suffix)(f" #{k + 1}")
        else:
            nm = (lambda x: x)
        s.namers.append(nm)
        key = (lambda k, g: lambda c: slack if c == g.slack else (k, c))(k, g)
        keys.append(key)
        for c in g.order[1:]:
            kc = (k, c)
            s.order.append(kc)
            s.parent[kc] = key(g.parent[c])
            s.branch_of[kc] = g.branch_of[c]
            s.members[kc] = [nm(x) for x in g.members[c]]
            s.rep[kc] = nm(g.rep[c])
            s.kv[kc] = g.kv[c]
            s.node_row[kc] = g.node_row[c]
            s.shunt[kc], s.pd[kc], s.qd[kc] = g.shunt[c], g.pd[c], g.qd[c]
            s.copy_of[kc] = k
        s.members[slack] += [nm(x) for x in g.members[g.slack]]
        s.shunt[slack] += g.shunt[g.slack]
        s.pd[slack] += g.pd[g.slack]
        s.qd[slack] += g.qd[g.slack]
        for e in [g.branch_of[c] for c in g.order[1:]] + [e for e, _ in g.open_lines]:
            e["name"] = nm(e["row"].text("id"))
        s.open_lines += [(e, None if c is None else key(c)) for e, c in g.open_lines]
        s.load_rows += g.load_rows
        s.res_rows += g.res_rows
        s.stor_rows += g.stor_rows
        for r in g.load_rows + g.res_rows + g.stor_rows:
            s.element_copy[r] = k
        s.feeding_names += [nm(x) for x in g.feeding_names]
        s.merged_feeding += [nm(x) for x in g.merged_feeding]
    g0 = grids[0]
    s.rep[slack] = s.namers[0](g0.rep[g0.slack])
    s.kv[slack] = g0.kv[g0.slack]
    s.node_row[slack] = g0.node_row[g0.slack]
    s.bus_of = {c: i + 1 for i, c in enumerate(s.order)}
    for k, g in enumerate(grids):
        for r in g.load_rows + g.res_rows + g.stor_rows:
            s.element_bus[r] = s.bus_of[keys[k](g.merge.find(r.text("node")))]

    # Names written out (bus-names.csv, case.m) must be unique across the copies.
    for what, names in (("node", [n for c in s.order for n in s.members[c]]),
                        ("line", [e["name"] for e in s.branch_of.values()]
                         + [e["name"] for e, _ in s.open_lines]),
                        ("transformer", s.feeding_names)):
        seen = set()
        for n in names:
            if n in seen:
                fail("--code", f"{what} name `{n}` occurs in two of the stacked grids")
            seen.add(n)

    # The slack voltage: the first grid's (as its one-code import takes it); the reference
    # only when every grid has one at that same slack voltage (an ideal slack decouples the
    # grids, so each grid's own NodePFResult is then the stacked grid's).
    s.slack_vm = g0.slack_vm
    first = g0.slack_vm_source.replace(f"`{g0.rep[g0.slack]}`", f"`{s.rep[slack]}`")
    differ = [(codes[k], g.slack_vm) for k, g in enumerate(grids) if g.slack_vm != s.slack_vm]
    if differ:
        s.slack_vm_source = (f"{first}, grid 1's; it replaces the other grids' own ("
                             + ", ".join(f"{c}: {fmt(v)}" for c, v in differ) + ")")
    else:
        s.slack_vm_source = f"{first}, grid 1's, the same in every grid"
    if all(g.reference is not None for g in grids) and not differ:
        s.reference = {slack: g0.reference[g0.slack]}
        for k, g in enumerate(grids):
            for c in g.order[1:]:
                s.reference[(k, c)] = g.reference[c]
        s.pf_source = "; ".join(sorted({g.pf_source for g in grids})) + ", grid by grid"
        s.no_reference_note = None
    else:
        s.reference = None
        s.pf_source = None
        s.no_reference_note = (
            "no NodePFResult: slack voltage from Node.vmSetp, no reference-pf.csv"
            if all(g.reference is None for g in grids) else
            "no reference-pf.csv: " + ("the grids' slack voltages differ" if differ else
                                       "not every stacked grid has a usable NodePFResult"))
    return s


class FileSource:
    """A single CSV file given on the command line, read like a table of a Source."""

    def __init__(self, path):
        self.path = path

    def display(self, table):
        return self.path

    def exists(self, table):
        return os.path.isfile(self.path)

    def open_text(self, table):
        if not os.path.isfile(self.path):
            fail(self.path, "no such file (--pf-result)")
        try:
            return open(self.path, encoding="utf-8-sig", newline="")
        except OSError as e:
            fail(self.path, f"cannot be read: {e}")


def rep_name(names, node_type):
    rank = {"busbar": 0, "node": 1, "auxiliary": 3}
    return min(names, key=lambda n: (rank.get(node_type[n], 2), natural_key(n)))


# ---------------------------------------------------------------------------------------
# A radial power flow (backward/forward sweep with line charging and bus shunts), for the
# default device placement and the self-check against NodePFResult.


def radial_pf_exact(g, s_mw):
    """Voltages (complex pu) of the buses for each bus's consumption S = P + jQ (MW, MVAr):
    a backward/forward sweep on the π model (both halves of each line's charging) with the
    bus shunts, from the slack at g.slack_vm."""
    order = g.order
    v = {c: complex(g.slack_vm, 0.0) for c in order}
    children = {c: [] for c in order}
    for c in order[1:]:
        children[g.parent[c]].append(c)
    for _ in range(200):
        i_in = {}
        for c in reversed(order):
            s = (s_mw.get(c, 0j) + g.shunt[c] * abs(v[c]) ** 2) / BASE_MVA
            i = (s / v[c]).conjugate()
            for k in children[c]:
                e = g.branch_of[k]
                # the child branch: its series current plus its charging at this end
                i += i_in[k] + 1j * e["b_pu"] / 2 * v[c]
            if c != g.slack:
                i += 1j * g.branch_of[c]["b_pu"] / 2 * v[c]  # far-end charging of own line
            i_in[c] = i
        worst = 0.0
        for c in order[1:]:
            e = g.branch_of[c]
            new = v[g.parent[c]] - complex(e["r_pu"], e["x_pu"]) * i_in[c]
            worst = max(worst, abs(new - v[c]))
            v[c] = new
        if worst < 1e-13:
            return v
    raise Failure(f"{g.code}: the radial power flow did not converge")


# ---------------------------------------------------------------------------------------
# Profiles.


def last_sunday(year, month):
    import datetime
    d = datetime.date(year, month, 31)
    return d - datetime.timedelta(days=(d.weekday() + 1) % 7)


def expected_labels(year):
    """rl2's Clock::EuSummerTime labels of the rows of `year` (src/env/profiles.rs)."""
    import datetime
    jan1 = datetime.datetime(year, 1, 1)
    start = datetime.datetime.combine(last_sunday(year, 3), datetime.time(2))
    end = datetime.datetime.combine(last_sunday(year, 10), datetime.time(2))
    out = []
    n = (366 if year % 4 == 0 and (year % 100 != 0 or year % 400 == 0) else 365) * 96
    for k in range(n):
        t = jan1 + datetime.timedelta(minutes=15 * k)  # CET
        if start <= t < end:
            t += datetime.timedelta(hours=1)
        out.append(t.strftime("%Y-%m-%dT%H:%M"))
    return out


def simbench_time(s):
    """`01.01.2016 00:15` -> `2016-01-01T00:15`, or None."""
    m = re.fullmatch(r"(\d\d)\.(\d\d)\.(\d{4}) (\d\d):(\d\d)(?::00)?", s.strip())
    if not m:
        return None
    d, mo, y, h, mi = m.groups()
    return f"{y}-{mo}-{d}T{h}:{mi}"


def read_profiles(source, table, columns, labels):
    """Streams a profile table, keeping `columns` (as the text SimBench gives) and checking
    every row's fields and time stamp."""
    name = source.display(table)
    kept = {c: [] for c in columns}
    with source.open_text(table) as f:
        reader = csv.reader(f, delimiter=";")
        try:
            header = [h.strip() for h in next(reader, [])]
            if not header or header[0] != "time":
                fail(f"{name}: line 1, column 1", "the header must start with `time`")
            index = {h: i for i, h in enumerate(header)}
            for c in columns:
                if c not in index:
                    fail(f"{name}: line 1, column `{c}`", "the profile the grid uses is not in "
                         "the header")
            wanted = [(c, index[c]) for c in columns]
            k = 0
            for fields in reader:
                line = reader.line_num
                if not fields or all(not x.strip() for x in fields):
                    continue
                check_field_count(name, line, header, fields)
                iso = simbench_time(fields[0])
                if iso is None:
                    fail(f"{name}: line {line}, column `time`", f"`{fields[0]}` is not "
                         "DD.MM.YYYY HH:MM")
                if k >= len(labels):
                    fail(f"{name}: line {line}, column `time`", f"more than {len(labels)} rows "
                         "(one year at 15 minutes)")
                if iso != labels[k]:
                    fail(f"{name}: line {line}, column `time`", f"`{fields[0]}` out of sequence: "
                         f"expected {labels[k]} (15-minute steps, CET/CEST labels)")
                for c, i in wanted:
                    cell = fields[i].strip()
                    try:
                        x = float(cell)
                    except ValueError:
                        x = math.nan
                    if not math.isfinite(x):
                        fail(f"{name}: line {line}, column `{c}`", f"`{cell}` is not a finite "
                             "number")
                    kept[c].append(cell)
                k += 1
        except csv.Error as e:
            fail(f"{name}: line {reader.line_num}", f"malformed CSV: {e}")
        except UnicodeDecodeError as e:
            fail(name, f"not UTF-8 text: {e}")
    if k != len(labels):
        fail(f"{name}: line {k + 1}", f"{k} data rows, expected {len(labels)} (2016 at 15 min)")
    return kept


# ---------------------------------------------------------------------------------------
# Writing.


def fmt(x, digits=12):
    if x == 0:
        return "0"
    s = f"{x:.{digits}g}"
    return s


def write_case(path, g, name, code, dataset, source_desc, level):
    bus_lines, branch_lines = [], []
    for c in g.order:
        k = g.bus_of[c]
        r = g.node_row[c]
        vmax = r.number("vmMax", null_ok=True) or 1.1
        vmin = r.number("vmMin", null_ok=True) or 0.9
        kind = 3 if c == g.slack else 1
        vm = g.slack_vm if c == g.slack else 1.0
        gs, bs = g.shunt[c].real, -g.shunt[c].imag
        bus_lines.append(f"\t{k}\t{kind}\t{fmt(g.pd[c])}\t{fmt(g.qd[c])}\t{fmt(gs)}\t{fmt(bs)}"
                         f"\t1\t{fmt(vm)}\t0\t{fmt(g.kv[c])}\t1\t{fmt(vmax)}\t{fmt(vmin)};")
    for c in g.order[1:]:
        e = g.branch_of[c]
        f, t = g.bus_of[g.parent[c]], g.bus_of[c]
        branch_lines.append(f"\t{f}\t{t}\t{fmt(e['r_pu'])}\t{fmt(e['x_pu'])}\t{fmt(e['b_pu'])}"
                            f"\t{fmt(round(e['rate_mva'], 4))}\t0\t0\t0\t0\t1\t-360\t360;"
                            f"\t% {e['name']}")
    dropped = [f"%     {e['name']}" + (
        f" (open end; charging as a shunt at bus {g.bus_of[c]})" if c is not None else
        " (open at both ends)") for e, c in g.open_lines]
    func = re.sub(r"\W", "_", name)
    if len(g.codes) == 1:
        head = f"""%{func.upper()}  SimBench grid {code} ({g.subnet}) as a radial MATPOWER case for rl2
%
%   Source: SimBench (https://simbench.de), data set {dataset}, {source_desc};
%   ODbL 1.0, see NOTICE. Converted by rl2's tools/simbench_import.py:
%     buses: the grid's voltLvl-{level} nodes, merged by closed switches ({g.n_switches}
%            switches, {g.n_open_switches} open); bus names in bus-names.csv; numbered depth
%            first from the slack
%     slack: bus 1 = `{g.rep[g.slack]}`, the low-side busbar of the feeding transformer(s)
%            {', '.join(g.feeding_names)}; Vm = {fmt(g.slack_vm)} =
%            {g.slack_vm_source}
"""
    else:
        import textwrap

        def wrapped(text, indent):
            return ("\n%" + indent).join(textwrap.wrap(text, 88 - len(indent),
                                                       break_on_hyphens=False))
        kvs = sorted({g.kv[c] for c in g.order})
        head = f"""%{func.upper()}  {len(g.codes)} SimBench grids stacked behind one slack bus as a radial
%   MATPOWER case for rl2: {wrapped(', '.join(g.codes) + f' ({g.subnet})', '   ')}
%
%   Source: SimBench (https://simbench.de), data set {dataset}, {source_desc};
%   ODbL 1.0, see NOTICE. Converted by rl2's tools/simbench_import.py:
%     buses: the grids' voltLvl-{level} nodes, merged by closed switches ({g.n_switches}
%            switches, {g.n_open_switches} open); bus names in bus-names.csv (` #k`: grid k of
%            a code given more than once); bus 1 the common slack, then grid by grid in
%            --code order, each numbered depth first from its slack busbar
%     slack: bus 1 = `{g.rep[g.slack]}` and every other grid's feeding busbar, merged: the
%            {wrapped("low sides of the feeding transformers " + ', '.join(g.feeding_names)
                      + " (as if one substation busbar fed them all); Vm = "
                      + fmt(g.slack_vm) + " = " + g.slack_vm_source, '            ')}
%     rated voltages: {', '.join(fmt(v) + ' kV' for v in kvs)}; each grid in per unit on its own
%            Node.vmR, so a grid of another rated voltage than bus 1's hangs on it as through
%            an ideal transformer of ratio 1 pu
"""
    text = f"""function mpc = {func}
{head}%     Pd, Qd: the static state of SimBench (NodePFResult's): sum of Load pLoad/qLoad and
%            Storage pStor/qStor minus sum of RES pRES/qRES at the bus, MW and MVAr
%     branches: Line.csv with LineType r, x (ohm/km), b (uS/km) times length, per unit on
%            baseMVA and the bus's Node.vmR (z_base = vmR^2 / baseMVA); rateA = sqrt(3)
%            vmR iMax (MVA)
%     Gs, Bs: the charging of lines left open by an open switch (MW, MVAr at 1 pu)
%   {len(g.open_lines)} of the {g.n_lines_total} lines are dropped (an open switch at one end):
{chr(10).join(dropped) if dropped else '%     none'}
%   So every value below is MW, MVAr and per unit on baseMVA; no code follows the data.

%% MATPOWER Case Format : Version 2
mpc.version = '2';

%%-----  Power Flow Data  -----%%
%% system MVA base
mpc.baseMVA = {fmt(BASE_MVA)};

%% bus data
%	bus_i	type	Pd	Qd	Gs	Bs	area	Vm	Va	baseKV	zone	Vmax	Vmin
mpc.bus = [
{chr(10).join(bus_lines)}
];

%% generator data
%	bus	Pg	Qg	Qmax	Qmin	Vg	mBase	status	Pmax	Pmin	Pc1	Pc2	Qc1min	Qc1max	Qc2min	Qc2max	ramp_agc	ramp_10	ramp_30	ramp_q	apf
mpc.gen = [
	1	0	0	100	-100	{fmt(g.slack_vm)}	{fmt(BASE_MVA)}	1	100	-100	0	0	0	0	0	0	0	0	0	0	0;
];

%% branch data
%	fbus	tbus	r	x	b	rateA	rateB	rateC	ratio	angle	status	angmin	angmax
mpc.branch = [
{chr(10).join(branch_lines)}
];

%%-----  OPF Data  -----%%
%% generator cost data
%	1	startup	shutdown	n	x1	y1	...	xn	yn
%	2	startup	shutdown	n	c(n-1)	...	c0
mpc.gencost = [
	2	0	0	3	0	20	0;
];
"""
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)



def write_csv(path, header, rows):
    with open(path, "w", encoding="utf-8", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(header)
        w.writerows(rows)


def main(argv=None):
    ap = argparse.ArgumentParser(
        prog="tools/simbench_import.py",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=__doc__.split("Which rows (mirroring")[0].rstrip(),
        epilog="Which rows are the grid's, how switches, lines, the reference state, the "
        "profiles,\nthe PVs, RES and devices are converted and placed, and how several "
        "--code are\nstacked: the docstring at the top of tools/simbench_import.py.")
    ap.add_argument("--from", dest="source", required=True, metavar="WHEEL|DIR",
                    help="the simbench wheel (or a zip) or a folder of SimBench CSV files")
    ap.add_argument("--code", required=True, action="append", metavar="CODE",
                    help="SimBench code of a single-level grid, e.g. 1-MV-rural--0-sw; "
                    "repeatable (repeats allowed): the grids are stacked behind one slack "
                    "bus, their feeding busbars merged into bus 1")
    ap.add_argument("--out", required=True, metavar="DIR", help="scenario directory to write")
    ap.add_argument("--dg", type=int, action="append", default=[], metavar="BUS",
                    help="put a DG (ieee33's ratings scaled to the peak load of the grid the "
                    "bus is in) at this case bus; repeatable; default: two per grid, at the "
                    "lowest-voltage buses")
    ap.add_argument("--battery", type=int, action="append", default=[], metavar="BUS",
                    help="put a battery (ieee33's ratings scaled likewise) at this case bus; "
                    "repeatable; default: two per grid, at the highest-voltage buses")
    ap.add_argument("--pf-result", metavar="FILE", help="NodePFResult.csv-format file "
                    "(node;vm;va) for when the source has no NodePFResult.csv (the wheel); "
                    "one --code only")
    ap.add_argument("--pf-result-note", metavar="TEXT", help="where the --pf-result file "
                    "comes from, for NOTICE")
    ap.add_argument("--name", help="scenario name (default: the --out folder's name)")
    ap.add_argument("--force", action="store_true", help="replace an existing --out")
    ap.add_argument("--split-profiles-above", type=float, default=8.0, metavar="MIB",
                    help="write the load columns to profiles-loads.csv and the others to "
                         "profiles-generation.csv (the scenario lists both) when one "
                         "profiles.csv would be larger than this many MiB (default 8: a "
                         "repository's file limit)")
    args = ap.parse_args(argv)

    codes = args.code
    stacked = len(codes) > 1
    if stacked and args.pf_result:
        fail("--pf-result", f"only with one --code ({len(codes)} given): its NodePFResult "
             "is one grid's power flow at that grid's own slack voltage")
    out = os.path.normpath(args.out)
    if os.path.exists(out) and not args.force:
        fail(out, "exists; pass --force to replace it")
    if os.path.exists(out) and not os.path.isdir(out):
        fail(out, "exists and is not a directory")
    if args.pf_result and not os.path.isfile(args.pf_result):
        fail(args.pf_result, "no such file (--pf-result)")
    parent = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(parent):
        fail(out, f"the parent folder {parent} does not exist")
    name = args.name or os.path.basename(out)
    parsed = [parse_code(c) for c in codes]
    subnet, level, scenario, dataset = parsed[0]
    for c, (_, lv, _, ds) in zip(codes[1:], parsed[1:]):
        if ds != dataset:
            fail(f"--code {c}", f"is of the data set {ds}, --code {codes[0]} of {dataset}; "
                 "stacked grids must share one data set (one scenario 0, 1 or 2)")
        if lv != level:
            fail(f"--code {c}", f"is of another voltage level than --code {codes[0]}; "
                 "stacked grids must share one level")
    code_label = codes[0] if not stacked else " + ".join(codes)
    source = Source(args.source, dataset)
    if stacked:
        grids = [build_grid(source, c, lv, sn, None, merge_feeding=True)
                 for c, (sn, lv, _, _) in zip(codes, parsed)]
        g = stack_grids(grids, codes)
    else:
        g = build_grid(source, args.code[0], level, subnet, args.pf_result)
    n_copy = len(codes)

    # --- profiles
    load_cols, res_cols, stor_cols = [], [], []
    for r in g.load_rows:
        p = r.text("profile")
        for c in (p + "_pload", p + "_qload"):
            if c not in load_cols:
                load_cols.append(c)
    for r in g.res_rows:
        if r.text("profile") not in res_cols:
            res_cols.append(r.text("profile"))
    for r in g.stor_rows:
        if r.text("profile") not in stor_cols:
            stor_cols.append(r.text("profile"))
    load_cols.sort(key=natural_key)
    res_cols.sort(key=natural_key)
    stor_cols.sort(key=natural_key)
    if set(load_cols) & set(res_cols):
        fail(code_label, f"profile names in both LoadProfile and RESProfile: "
             f"{sorted(set(load_cols) & set(res_cols))}")
    # StorageProfile reuses RESProfile's names (lv_rural1, ...) for other series.
    stor_name = {c: (c + "_storage" if c in load_cols or c in res_cols else c)
                 for c in stor_cols}
    labels = expected_labels(2016)
    columns = {}
    columns.update(read_profiles(source, "LoadProfile", load_cols, labels))
    columns.update(read_profiles(source, "RESProfile", res_cols, labels))
    if stor_cols:
        for c, v in read_profiles(source, "StorageProfile", stor_cols, labels).items():
            columns[stor_name[c]] = v
    profile_order = load_cols + res_cols + [stor_name[c] for c in stor_cols]
    values = {c: [float(x) for x in columns[c]] for c in profile_order}
    # One file, or the loads' columns and the others' in two (each row: the time label,
    # a comma and each cell with its comma).
    profile_bytes = sum(len(labels[t]) + 1 + sum(len(columns[c][t]) + 1 for c in profile_order)
                        for t in range(len(labels)))
    load_col_names = [c for c in profile_order if c in load_cols]
    if profile_bytes > args.split_profiles_above * 2**20 and 0 < len(load_col_names) < len(
            profile_order):
        profile_groups = {"profiles-loads.csv": load_col_names,
                          "profiles-generation.csv": [c for c in profile_order
                                                      if c not in load_cols]}
    else:
        profile_groups = {"profiles.csv": profile_order}
    profile_files = list(profile_groups)

    # --- loads, injections, PVs, scheduled storage; *_copy: the grid (--code) of each entry
    bus = lambda r: g.element_bus[r]
    copy = lambda r: g.element_copy[r]
    loads = [{"bus": bus(r), "p_mw": r.number("pLoad"), "q_mvar": r.number("qLoad"),
              "p_column": r.text("profile") + "_pload", "q_column": r.text("profile") + "_qload"}
             for r in g.load_rows]
    load_copy = [copy(r) for r in g.load_rows]
    n_simbench_loads = len(loads)
    injections, inj_copy, pv_groups = [], [], {}
    for r in g.res_rows:
        if r.text("type").upper().startswith("PV"):
            key = (bus(r), r.text("profile"))
            pv_groups.setdefault(key, []).append(r)
        else:
            injections.append({"bus": bus(r), "p_mw": r.number("pRES"),
                               "q_mvar": r.number("qRES"), "column": r.text("profile")})
            inj_copy.append(copy(r))
    n_res_injections = len(injections)
    pvs = [{"bus": b, "s_max_mva": round(sum(r.number("pRES") for r in rows), 6),
            "profile_column": p} for (b, p), rows in sorted(pv_groups.items())]
    # Each PV's plants by grid (plants of two grids meet only at the common slack bus 1).
    pv_parts = [{kk: round(sum(r.number("pRES") for r in rows if copy(r) == kk), 6)
                 for kk in sorted({copy(r) for r in rows})}
                for _, rows in sorted(pv_groups.items())]
    n_pv_plants = sum(len(v) for v in pv_groups.values())
    storage_batteries, n_scheduled = [], 0
    for r in g.stor_rows:
        if r.text("type", null_ok=True) == "PV_Storage":
            # Home batteries behind the LV equivalents, run by SimBench's schedule: P(t) =
            # pStor * profile (consumption, as simbench's converter reads pStor).
            col = stor_name[r.text("profile")]
            p, q = r.number("pStor"), r.number("qStor")
            n_scheduled += 1
            if p <= 0:
                injections.append({"bus": bus(r), "p_mw": 0.0 - p, "q_mvar": 0.0 - q,
                                   "column": col})
                inj_copy.append(copy(r))
            else:
                loads.append({"bus": bus(r), "p_mw": p, "q_mvar": q, "p_column": col,
                              "q_column": col})
                load_copy.append(copy(r))
        else:
            storage_batteries.append(r)

    # --- peak load, the placement steps, each grid (copy) by itself: with an ideal slack
    # the grids do not see each other, so a grid's step and voltages are those it has alone.
    n = STEPS_2016

    def load_series(kk):
        total_load = [0.0] * n
        for e, ec in zip(loads[:n_simbench_loads], load_copy):
            if ec != kk:
                continue
            col = values[e["p_column"]]
            for t in range(n):
                total_load[t] += e["p_mw"] * col[t]
        net_load = list(total_load)
        for e, ec in zip(loads[n_simbench_loads:], load_copy[n_simbench_loads:]):
            if ec != kk:
                continue
            col = values[e["p_column"]]
            for t in range(n):
                net_load[t] += e["p_mw"] * col[t]
        for e, ec in zip(injections, inj_copy):
            if ec != kk:
                continue
            col = values[e["column"]]
            for t in range(n):
                net_load[t] -= e["p_mw"] * col[t]
        for e, parts in zip(pvs, pv_parts):
            if kk not in parts:
                continue
            col = values[e["profile_column"]]
            s_kk = parts[kk]
            for t in range(n):
                net_load[t] -= s_kk * col[t]
        return total_load, net_load

    series = [load_series(kk) for kk in range(n_copy)]
    peak_steps = [max(range(n), key=lambda t: tl[t]) for tl, _ in series]
    peaks = [tl[t] for (tl, _), t in zip(series, peak_steps)]
    surplus_steps = [min(range(n), key=lambda t: nl[t]) for _, nl in series]
    factors = [p / IEEE33_PEAK_MW for p in peaks]
    if stacked:
        total_all = [sum(tl[t] for tl, _ in series) for t in range(n)]
        peak_step = max(range(n), key=lambda t: total_all[t])
        peak_mw = total_all[peak_step]
    else:
        peak_step, peak_mw, k = peak_steps[0], peaks[0], factors[0]

    def consumption(kk, t):
        """Grid kk's demand at step t by bus (MW + j MVAr), the PVs at their availability."""
        s = {}

        def add(b, z):
            c = g.order[b - 1]
            s[c] = s.get(c, 0j) + z
        for e, ec in zip(loads, load_copy):
            if ec == kk:
                add(e["bus"], complex(e["p_mw"] * values[e["p_column"]][t],
                                      e["q_mvar"] * values[e["q_column"]][t]))
        for e, ec in zip(injections, inj_copy):
            if ec == kk:
                f = values[e["column"]][t]
                add(e["bus"], -complex(e["p_mw"] * f, e["q_mvar"] * f))
        for e, parts in zip(pvs, pv_parts):
            if kk in parts:
                add(e["bus"], -parts[kk] * values[e["profile_column"]][t])
        return s

    n_bus = len(g.order)
    feeder = {}
    for c in g.order[1:]:
        top = c
        while g.parent[top] != g.slack:
            top = g.parent[top]
        feeder[c] = top

    def pick(volts, lowest, exclude, kk):
        ranked = sorted((c for c in g.order[1:] if g.copy_of[c] == kk),
                        key=lambda c: (abs(volts[c]) if lowest else -abs(volts[c]),
                                       g.bus_of[c]))
        ranked = [c for c in ranked if g.bus_of[c] not in exclude]
        if not ranked:
            return []
        first = ranked[0]
        second = next((c for c in ranked[1:] if feeder[c] != feeder[first]), None)
        if second is None:
            second = ranked[1] if len(ranked) > 1 else None
        return [g.bus_of[c] for c in (first, second) if c is not None]

    for flag, buses in (("--dg", args.dg), ("--battery", args.battery)):
        for b in buses:
            if not 1 <= b <= n_bus:
                fail(f"{flag} {b}", f"not a bus of case.m (buses 1-{n_bus})")
            if b == 1:
                fail(f"{flag} {b}", "bus 1 is the slack")
        if len(set(buses)) != len(buses):
            fail(flag, f"a bus is given twice ({buses})")

    def grid_label(kk):
        return f"grid {kk + 1} ({codes[kk]}): " if stacked else ""

    placement = []
    if args.dg:
        dg_buses = list(args.dg)
        placement.append(f"DGs at buses {dg_buses} (--dg)")
    else:
        dg_buses = []
        for kk in range(n_copy):
            v_peak = radial_pf_exact(g, consumption(kk, peak_steps[kk]))
            chosen = pick(v_peak, True, set(), kk)
            dg_buses += chosen
            placement.append(
                grid_label(kk) + f"DGs at buses {chosen}: the lowest voltages ("
                + ", ".join(f"{abs(v_peak[g.order[b - 1]]):.4f}" for b in chosen)
                + f" pu) at the peak-load step {labels[peak_steps[kk]]} ({peaks[kk]:.3f} MW)"
                ", in two feeders")
    if args.battery:
        bat_buses = list(args.battery)
        placement.append(f"batteries at buses {bat_buses} (--battery)")
    else:
        bat_buses = []
        for kk in range(n_copy):
            v_surplus = radial_pf_exact(g, consumption(kk, surplus_steps[kk]))
            chosen = pick(v_surplus, False, set(dg_buses), kk)
            bat_buses += chosen
            placement.append(
                grid_label(kk) + f"batteries at buses {chosen}: the highest voltages ("
                + ", ".join(f"{abs(v_surplus[g.order[b - 1]]):.4f}" for b in chosen)
                + f" pu) at the step of largest generation surplus "
                f"{labels[surplus_steps[kk]]} ({-series[kk][1][surplus_steps[kk]]:.3f} MW), "
                "in two feeders")

    def scaled(base, keys, b):
        kb = factors[g.copy_of[g.order[b - 1]]]
        return {key: (float(f"{val * kb:.4g}") if key in keys else val)
                for key, val in base.items()}

    dgs = [{"bus": b, **scaled(IEEE33_DG, SCALED_DG_KEYS, b)} for b in dg_buses]
    batteries = [{"bus": b, **scaled(IEEE33_BATTERY, SCALED_BATTERY_KEYS, b)}
                 for b in bat_buses]
    for r in storage_batteries:
        s = r.number("sR", positive=True)
        e = r.number("eStore", non_negative=True)
        eta = r.number("etaStore", positive=True)
        if e == 0:
            placement.append(f"storage `{g.namers[copy(r)](r.text('id'))}` skipped: eStore 0")
            continue
        batteries.append({"bus": bus(r), "p_min_mw": -s, "p_max_mw": s, "energy_mwh": e,
                          "soc_min_frac": 0.1, "soc_max_frac": 0.9, "soc_initial_frac": 0.5,
                          "efficiency": min(eta, 1.0), "cost_charge_per_kwh": 0.02,
                          "cost_discharge_per_kwh": 0.02})

    s_max = min(g.branch_of[c]["rate_mva"] for c in g.order[1:])
    weakest = min(g.order[1:], key=lambda c: g.branch_of[c]["rate_mva"])
    counts = (
        f"{n_bus} buses, {n_simbench_loads} loads, "
        f"{n_res_injections} non-dispatchable RES, {n_pv_plants} PV plants as {len(pvs)} "
        f"controlled PVs"
        + (f", {n_scheduled} scheduled home storage units on their profiles" if n_scheduled
           else "")
        + (f", {len(storage_batteries)} storage units as batteries" if storage_batteries
           else ""))
    weakest_text = (
        f"s_max_mva = the weakest line's thermal rating ({g.branch_of[weakest]['row'].text('type')}"
        f", sqrt(3) x {fmt(g.kv[weakest])} kV x {fmt(g.branch_of[weakest]['i_max_a'])} A)")
    if not stacked:
        description = (
            f"SimBench {args.code[0]} ({g.subnet}, {counts}) from simbench "
            f"{source_version(source) or ''}'s {dataset}, imported by "
            f"tools/simbench_import.py; devices placed by the importer: "
            + "; ".join(placement)
            + f"; ratings ieee33's x {k:.3f} (coincident peak load {peak_mw:.3f} MW / 3.715 MW); "
            + weakest_text)
    else:
        description = (
            f"{n_copy} SimBench grids stacked behind one slack bus, their feeding busbars "
            f"merged into bus 1 and their other buses following grid by grid: "
            + ", ".join(f"{c} ({sn})" for c, (sn, _, _, _) in zip(codes, parsed))
            + f" ({counts}; coincident peak load {peak_mw:.3f} MW at {labels[peak_step]}) "
            f"from simbench {source_version(source) or ''}'s {dataset}, imported by "
            f"tools/simbench_import.py; devices placed by the importer: "
            + "; ".join(placement)
            + "; ratings ieee33's x the coincident peak load of the grid the device is in / "
            "3.715 MW (" + ", ".join(f"grid {kk + 1} x {f:.3f} ({p:.3f} MW)"
                                     for kk, (f, p) in enumerate(zip(factors, peaks)))
            + "); " + weakest_text)
    scenario = {
        "name": name,
        "description": description,
        "case_file": "case.m",
        "v_min_pu": 0.95,
        "v_max_pu": 1.05,
        "s_max_mva": round(s_max, 3),
        "dt_h": 0.25,
        "steps": 96,
        "beta_r": 1.0,
        "pf_failure_penalty_per_step": 10.0,
        "profiles": {"file": profile_files if len(profile_files) > 1 else profile_files[0],
                     "scaling": "none", "clock": "eu_summer_time"},
        "loads": loads,
        "injections": injections,
        "tariff": IEEE33_TARIFF,
        "test_day": "2016-02-04",
        "validation_days": {"every": {"first": "2016-01-10", "every_days": 12, "count": 30}},
        "training_noise": {"sigma": 0.03, "clip_min": 0.91, "clip_max": 1.09},
        "dgs": dgs,
        "pvs": pvs,
        "batteries": batteries,
    }

    # --- self-check of the static state against the reference
    check = None
    if g.reference is not None:
        v0 = radial_pf_exact(g, {c: complex(g.pd[c], g.qd[c]) for c in g.order})
        check = max(abs(abs(v0[c]) - g.reference[c][0]) for c in g.order)

    # --- write everything into a temporary directory, then rename it into place
    tmp = tempfile.mkdtemp(prefix=f".{os.path.basename(out)}.import-", dir=parent)
    try:
        umask = os.umask(0o022)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)  # mkdtemp's 0700 is not what a scenario folder wants
        version = source_version(source)
        source_desc = (f"simbench {version} ({os.path.basename(source.path)})" if version
                       else f"as in {os.path.basename(source.path)}")
        write_case(os.path.join(tmp, "case.m"), g, name, code_label, dataset, source_desc,
                   level)
        for file_name, group in profile_groups.items():
            with open(os.path.join(tmp, file_name), "w", encoding="utf-8", newline="") as f:
                f.write("time," + ",".join(group) + "\n")
                cols = [columns[c] for c in group]
                for t in range(n):
                    f.write(labels[t] + "," + ",".join(col[t] for col in cols) + "\n")
        with open(os.path.join(tmp, "scenario.json"), "w", encoding="utf-8") as f:
            f.write(dump_scenario(scenario))
        write_csv(os.path.join(tmp, "bus-names.csv"), ["bus", "node", "vn_kv", "subnet",
                                                       "merged_nodes"],
                  [[g.bus_of[c], g.rep[c], fmt(g.kv[c]),
                    g.node_row[c].text("subnet", null_ok=True) or "",
                    "|".join(g.members[c])] for c in g.order])
        if g.reference is not None:
            write_csv(os.path.join(tmp, "reference-pf.csv"), ["bus", "node", "vm_pu", "va_deg"],
                      [[g.bus_of[c], g.rep[c], fmt(g.reference[c][0], 10),
                        fmt(round(g.reference[c][1], 10), 10)] for c in g.order])
        with open(os.path.join(tmp, "NOTICE"), "w", encoding="utf-8") as f:
            f.write(wrap_paragraphs(NOTICE_TEXT.format(
                grids=(f"grid {codes[0]}" if not stacked else
                       f"grids {', '.join(codes)} (stacked behind one slack bus)"),
                dataset=dataset, source=source_desc,
                pf_source=(g.pf_source + (f" ({args.pf_result_note})" if args.pf_result_note
                                          and args.pf_result else "")
                           + "; vm in pu, va in degrees relative to the slack busbar, by "
                           "case bus number") if g.pf_source else
                "not written (no NodePFResult at hand)")))
        if os.path.exists(out):
            if not args.force:
                fail(out, "appeared while importing; pass --force to replace it")
            old = tempfile.mkdtemp(prefix=f".{os.path.basename(out)}.old-", dir=parent)
            os.rmdir(old)
            os.rename(out, old)
            try:
                os.rename(tmp, out)
            except OSError:
                os.rename(old, out)
                raise
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, out)
    finally:
        if os.path.exists(tmp):
            shutil.rmtree(tmp, ignore_errors=True)

    print(f"{out}: {code_label}: {n_bus} buses, {len(g.order) - 1} lines "
          f"({len(g.open_lines)} open lines dropped), {len(loads)} loads, {len(injections)} "
          f"injections, {len(pvs)} PVs ({n_pv_plants} plants), {len(batteries)} batteries, "
          f"{len(dgs)} DGs, {len(profile_order)} profile columns; peak load {peak_mw:.3f} MW "
          f"at {labels[peak_step]}; slack {fmt(g.slack_vm)} pu")
    if g.merged_feeding:
        print(f"  feeding busbars merged into bus 1: {', '.join(g.merged_feeding)}")
    for p in placement:
        print("  " + p)
    if check is not None:
        print(f"  static state vs NodePFResult (this script's radial power flow): max |dV| = "
              f"{check:.2e} pu")
    else:
        print("  " + g.no_reference_note, file=sys.stderr)
    return 0


def wrap_paragraphs(text):
    import textwrap
    paras = [" ".join(p.split()) for p in text.split("\n\n")]
    return "\n\n".join(textwrap.fill(p, 90, break_on_hyphens=False, break_long_words=False)
                       for p in paras if p) + "\n"


def source_version(source):
    m = re.search(r"simbench-(\d+(?:\.\d+)*)", os.path.basename(source.path))
    return m.group(1) if m else None


def dump_scenario(s):
    """JSON with one line per load, injection and device, as cases/ieee33/scenario.json."""
    lines = ["{"]
    items = list(s.items())
    for i, (key, val) in enumerate(items):
        comma = "," if i + 1 < len(items) else ""
        if isinstance(val, list) and val and isinstance(val[0], dict) and key != "tariff":
            inner = ",\n".join("    " + json.dumps(x) for x in val)
            lines.append(f'  {json.dumps(key)}: [\n{inner}\n  ]{comma}')
        elif key == "tariff":
            buy = ",\n".join("      " + json.dumps(x) for x in val["buy"])
            lines.append(f'  "tariff": {{\n    "buy": [\n{buy}\n    ],\n    '
                         f'"sell_fraction_of_buy": {json.dumps(val["sell_fraction_of_buy"])}\n'
                         f'  }}{comma}')
        else:
            lines.append(f"  {json.dumps(key)}: {json.dumps(val)}{comma}")
    lines.append("}")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    try:
        sys.exit(main())
    except Failure as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        sys.exit(1)
    except OSError as e:
        print(f"{PROG}: error: {e.filename or ''}: {e.strerror or e}", file=sys.stderr)
        sys.exit(1)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        sys.exit(130)
    except Exception as e:  # never a traceback: an internal error is still one line
        if os.environ.get("SIMBENCH_IMPORT_DEBUG"):
            raise
        print(f"{PROG}: internal error: {type(e).__name__}: {e}", file=sys.stderr)
        sys.exit(3)
