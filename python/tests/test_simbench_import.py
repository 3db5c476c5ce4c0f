"""tools/simbench_import.py on a small real SimBench grid: 1-LV-rural1--0-sw.

The fixture tests/fixtures/simbench/lv-rural1.zip holds the rows of that grid (and of its
neighbour LV1.102, which the import must leave out) cut from the simbench 1.6.3 wheel and
laid out as in the wheel, with two load profiles and one PV profile over the whole year,
and SimBench's real NodePFResult.csv of the grid (see the fixture's NOTICE and
make_fixture.py). The tests need Python's standard library only (and pytest), no rl2
build: tests/simbench.rs runs `rl2 pf` on the committed MV case.

Run: python3 -m pytest -q python/tests/test_simbench_import.py
"""

import csv
import io
import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
TOOL = REPO / "tools" / "simbench_import.py"
FIXTURE = REPO / "tests" / "fixtures" / "simbench" / "lv-rural1.zip"
CODE = "1-LV-rural1--0-sw"
DATA = "simbench/networks/1-complete_data-mixed-all-0-sw"
PROFILE_COLUMNS = ["H0-A_pload", "H0-A_qload", "L2-A_pload", "L2-A_qload", "PV5"]
SCENARIO_KEYS = {
    "name", "description", "case_file", "v_min_pu", "v_max_pu", "s_max_mva", "dt_h",
    "steps", "beta_r", "pf_failure_penalty_per_step", "profiles", "loads", "injections",
    "tariff", "test_day", "validation_days", "training_noise", "dgs", "pvs", "batteries",
}


def run(*args):
    return subprocess.run([sys.executable, str(TOOL), *map(str, args)], cwd=REPO,
                          capture_output=True, text=True, timeout=300)


def import_to(out, *extra, source=FIXTURE, code=CODE):
    return run("--from", source, "--code", code, "--out", out, *extra)


def fixture_table(name):
    with zipfile.ZipFile(FIXTURE) as z:
        text = z.read(f"{DATA}/{name}.csv").decode("utf-8")
    return list(csv.DictReader(io.StringIO(text), delimiter=";"))


def one_line_error(result):
    assert result.returncode != 0, result.stdout
    err = result.stderr.strip()
    assert "Traceback" not in err, err
    assert len(err.splitlines()) == 1, err
    assert result.returncode == 1, err
    return err


def case_buses(case_m):
    text = Path(case_m).read_text()
    block = text.split("mpc.bus = [")[1].split("];")[0]
    return [[float(x) for x in line.strip().rstrip(";").split()]
            for line in block.strip().splitlines()]


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    out = tmp_path_factory.mktemp("imp") / "lv-rural1"
    result = import_to(out)
    assert result.returncode == 0, result.stderr
    return out, result


@pytest.fixture
def unpacked(tmp_path):
    """The fixture as a folder (an unpacked wheel), to break."""
    root = tmp_path / "src"
    with zipfile.ZipFile(FIXTURE) as z:
        z.extractall(root)
    return root


def node_to_bus(out):
    rows = list(csv.DictReader(open(out / "bus-names.csv")))
    return {n: int(r["bus"]) for r in rows for n in r["merged_nodes"].split("|")}


def test_writes_case_profiles_scenario_and_notes(imported):
    out, result = imported
    assert sorted(p.name for p in out.iterdir()) == [
        "NOTICE", "bus-names.csv", "case.m", "profiles.csv", "reference-pf.csv",
        "scenario.json"]
    buses = case_buses(out / "case.m")
    assert len(buses) == 14
    assert [b[0] for b in buses] == list(range(1, 15))
    assert [b[1] for b in buses].count(3) == 1 and buses[0][1] == 3
    assert all(b[9] == 0.4 for b in buses)
    text = (out / "case.m").read_text()
    assert "mpc.version = '2';" in text and "mpc.baseMVA = 10;" in text
    assert len(text.split("mpc.branch = [")[1].split("];")[0].strip().splitlines()) == 13
    notice = (out / "NOTICE").read_text()
    assert "Open Database License 1.0" in notice and "University of Kassel" in notice
    names = list(csv.DictReader(open(out / "bus-names.csv")))
    assert names[0]["node"] == "LV1.101 Bus 4" and names[0]["vn_kv"] == "0.4"
    # Nothing of the neighbour grid LV1.102.
    assert not any("LV1.102" in r["merged_nodes"] for r in names)


def test_profiles_are_rl2s_format_with_the_grids_columns_only(imported):
    out, _ = imported
    lines = (out / "profiles.csv").read_text().splitlines()
    assert lines[0] == "time," + ",".join(PROFILE_COLUMNS)
    assert len(lines) == 1 + 35136
    times = [line.split(",", 1)[0] for line in lines[1:]]
    assert times[0] == "2016-01-01T00:00" and times[-1] == "2016-12-31T23:45"
    # EU summer time, as rl2's reader expects with "clock": "eu_summer_time".
    k = times.index("2016-03-27T01:45")
    assert times[k + 1] == "2016-03-27T03:00"
    assert times.count("2016-10-30T02:00") == 2 and times.count("2016-03-27T02:00") == 0
    assert len(set(times)) == 35136 - 4
    # The values exactly as SimBench gives them (the fixture's text).
    with zipfile.ZipFile(FIXTURE) as z:
        load = z.read(f"{DATA}/LoadProfile.csv").decode().splitlines()
        res = z.read(f"{DATA}/RESProfile.csv").decode().splitlines()
    header = load[0].split(";")
    for t in (0, 8265, 29100, 35135):
        cells = dict(zip(header, load[t + 1].split(";")))
        pv = res[t + 1].split(";")[1]
        ours = lines[t + 1].split(",")[1:]
        assert ours == [cells[c] for c in PROFILE_COLUMNS[:4]] + [pv]


def test_scenario_has_the_fixtures_loads_and_pvs(imported):
    out, _ = imported
    s = json.loads((out / "scenario.json").read_text())
    assert set(s) == SCENARIO_KEYS
    assert s["case_file"] == "case.m"
    assert s["profiles"] == {"file": "profiles.csv", "scaling": "none",
                             "clock": "eu_summer_time"}
    assert (s["dt_h"], s["steps"], s["v_min_pu"], s["v_max_pu"]) == (0.25, 96, 0.95, 1.05)
    ieee33 = json.loads((REPO / "cases" / "ieee33" / "scenario.json").read_text())
    for key in ("tariff", "test_day", "validation_days", "training_noise"):
        assert s[key] == ieee33[key], key
    bus = node_to_bus(out)
    expected = sorted(
        (bus[r["node"]], float(r["pLoad"]), float(r["qLoad"]), r["profile"] + "_pload",
         r["profile"] + "_qload")
        for r in fixture_table("Load") if r["subnet"].split("_")[0] == "LV1.101")
    assert len(expected) == 13
    got = sorted((e["bus"], e["p_mw"], e["q_mvar"], e["p_column"], e["q_column"])
                 for e in s["loads"])
    assert got == expected
    res = [r for r in fixture_table("RES") if r["subnet"].split("_")[0] == "LV1.101"]
    assert all(r["type"] == "PV" for r in res)
    assert s["injections"] == []
    assert sorted((p["bus"], p["s_max_mva"], p["profile_column"]) for p in s["pvs"]) == \
        sorted((bus[r["node"]], float(r["pRES"]), "PV5") for r in res)
    # Default placement: two DGs and two batteries on distinct non-slack buses, ieee33's
    # ratings scaled by the peak load.
    places = [d["bus"] for d in s["dgs"]] + [b["bus"] for b in s["batteries"]]
    assert len(places) == 4 and len(set(places)) == 4 and 1 not in places
    k = s["dgs"][0]["p_max_mw"] / 0.8
    assert 0 < k < 1
    assert s["batteries"][0]["energy_mwh"] == pytest.approx(2.0 * k, rel=1e-3)
    header = (out / "profiles.csv").read_text().split("\n", 1)[0].split(",")
    for e in s["loads"]:
        assert e["p_column"] in header and e["q_column"] in header


def test_case_is_simbenchs_static_state_and_matches_node_pf_result(imported):
    out, result = imported
    bus = node_to_bus(out)
    pd = {b: 0.0 for b in range(1, 15)}
    qd = dict(pd)
    for r in fixture_table("Load"):
        if r["subnet"].split("_")[0] == "LV1.101":
            pd[bus[r["node"]]] += float(r["pLoad"])
            qd[bus[r["node"]]] += float(r["qLoad"])
    for r in fixture_table("RES"):
        if r["subnet"].split("_")[0] == "LV1.101":
            pd[bus[r["node"]]] -= float(r["pRES"])
            qd[bus[r["node"]]] -= float(r["qRES"])
    for b in case_buses(out / "case.m"):
        assert b[2] == pytest.approx(pd[int(b[0])], abs=1e-12)
        assert b[3] == pytest.approx(qd[int(b[0])], abs=1e-12)
    # The slack is NodePFResult's vm at the transformer's low-side busbar; the importer's
    # own radial power flow of the case reproduces the real NodePFResult to its rounding.
    real = {r["node"]: float(r["vm"]) for r in fixture_table("NodePFResult")}
    assert case_buses(out / "case.m")[0][7] == real["LV1.101 Bus 4"]
    ref = list(csv.DictReader(open(out / "reference-pf.csv")))
    assert len(ref) == 14
    for r in ref:
        assert float(r["vm_pu"]) == real[r["node"]]
    m = re.search(r"max \|dV\| = (\S+) pu", result.stdout)
    assert m and float(m.group(1)) < 1e-5, result.stdout


def test_unknown_grid_code_is_one_line_error(tmp_path):
    err = one_line_error(import_to(tmp_path / "x", code="1-LV-rural9--0-sw"))
    assert "--code 1-LV-rural9--0-sw" in err and "`rural9`" in err and "rural1" in err
    err = one_line_error(import_to(tmp_path / "x", code="1-MVLV-rural-all-0-sw"))
    assert "single-level code" in err
    # A known code whose grid is not in the data: names the file and the column.
    err = one_line_error(import_to(tmp_path / "x", code="1-LV-rural2--0-sw"))
    assert f"[{DATA}/Node.csv]" in err and "column `subnet`" in err and "LV2.101" in err
    assert not (tmp_path / "x").exists()


def test_missing_file_is_one_line_error(tmp_path, unpacked):
    (unpacked / DATA / "RES.csv").unlink()
    err = one_line_error(import_to(tmp_path / "x", source=unpacked))
    assert str(Path(DATA) / "RES.csv") in err and "missing" in err
    # In an archive: the member is named.
    broken = tmp_path / "broken.zip"
    with zipfile.ZipFile(FIXTURE) as src, zipfile.ZipFile(broken, "w") as dst:
        for info in src.infolist():
            if not info.filename.endswith("RESProfile.csv"):
                dst.writestr(info, src.read(info))
    err = one_line_error(import_to(tmp_path / "x", source=broken))
    assert f"broken.zip[{DATA}/RESProfile.csv]" in err and "missing" in err
    err = one_line_error(import_to(tmp_path / "x", source=tmp_path / "nowhere.whl"))
    assert "nowhere.whl" in err
    assert not (tmp_path / "x").exists()


def break_row(path, match, column, value):
    """Sets `column` of the first row containing `match` to `value`; returns its line."""
    lines = path.read_text().splitlines()
    header = lines[0].split(";")
    for k, line in enumerate(lines[1:], start=2):
        if match in line:
            cells = line.split(";")
            cells[header.index(column)] = value
            lines[k - 1] = ";".join(cells)
            path.write_text("\n".join(lines) + "\n")
            return k
    raise AssertionError(match)


def test_malformed_row_names_file_line_and_column(tmp_path, unpacked):
    line_csv = unpacked / DATA / "Line.csv"
    k = break_row(line_csv, "LV1.101 Line 7;", "length", "0,07x")
    err = one_line_error(import_to(tmp_path / "x", source=unpacked))
    assert f"Line.csv: line {k}, column `length`" in err and "`0,07x`" in err, err


def test_short_row_and_bad_profile_cell(tmp_path, unpacked):
    load_csv = unpacked / DATA / "Load.csv"
    lines = load_csv.read_text().splitlines()
    k = next(i for i, line in enumerate(lines, start=1) if "LV1.101 Load 3;" in line)
    lines[k - 1] = ";".join(lines[k - 1].split(";")[:5])
    load_csv.write_text("\n".join(lines) + "\n")
    err = one_line_error(import_to(tmp_path / "x", source=unpacked))
    assert f"Load.csv: line {k}, column `sR`" in err and "missing" in err, err

    shutil.rmtree(unpacked)
    with zipfile.ZipFile(FIXTURE) as z:
        z.extractall(unpacked)
    prof = unpacked / DATA / "LoadProfile.csv"
    k = break_row(prof, "30.10.2016 02:15", "L2-A_qload", "NULL")
    err = one_line_error(import_to(tmp_path / "x", source=unpacked))
    assert f"LoadProfile.csv: line {k}, column `L2-A_qload`" in err and "NULL" in err, err


def test_a_loop_is_refused(tmp_path, unpacked):
    line_csv = unpacked / DATA / "Line.csv"
    rows = line_csv.read_text().splitlines()
    first = next(r for r in rows if r.startswith("LV1.101 Line 1;")).split(";")
    # A second line between the two ends of the first: a loop of two parallel lines.
    rows.append(";".join(["LV1.101 Line 99"] + first[1:]))
    line_csv.write_text("\n".join(rows) + "\n")
    err = one_line_error(import_to(tmp_path / "x", source=unpacked))
    assert "not radial" in err and "closes a loop" in err and "Line.csv: line" in err, err


def test_a_failed_import_leaves_out_untouched(tmp_path, unpacked):
    out = tmp_path / "scenario"
    out.mkdir()
    (out / "scenario.json").write_text("good\n")
    (out / "case.m").write_text("also good\n")
    before = {p.name: p.read_text() for p in out.iterdir()}
    # Without --force a good import refuses to touch it.
    err = one_line_error(import_to(out))
    assert "exists" in err and "--force" in err
    # With --force, a failing one (late: in the profiles) leaves it as it was.
    break_row(unpacked / DATA / "RESProfile.csv", "31.12.2016 23:45", "PV5", "x")
    err = one_line_error(import_to(out, "--force", source=unpacked))
    assert "RESProfile.csv: line 35137, column `PV5`" in err, err
    assert {p.name: p.read_text() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scenario", "src"]
    # A good one with --force replaces it whole.
    result = import_to(out, "--force")
    assert result.returncode == 0, result.stderr
    assert "good" not in (out / "scenario.json").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scenario", "src"]


def test_dg_and_battery_flags(tmp_path):
    out = tmp_path / "x"
    result = import_to(out, "--dg", 5, "--dg", 9, "--battery", 12)
    assert result.returncode == 0, result.stderr
    s = json.loads((out / "scenario.json").read_text())
    assert [d["bus"] for d in s["dgs"]] == [5, 9]
    assert [b["bus"] for b in s["batteries"]] == [12]
    err = one_line_error(import_to(tmp_path / "y", "--dg", 99))
    assert "--dg 99" in err and "buses 1-14" in err


def test_help_documents_the_command():
    result = run("--help")
    assert result.returncode == 0
    assert "--code 1-MV-rural--0-sw --out cases/simbench-mv-rural" in result.stdout
    assert "pip download simbench==1.6.3" in result.stdout


def case_branches(case_m):
    """(from, to, name) of each branch row, the name from its trailing comment."""
    text = Path(case_m).read_text()
    block = text.split("mpc.branch = [")[1].split("];")[0]
    out = []
    for line in block.strip().splitlines():
        data, name = line.split("%", 1)
        cells = data.strip().rstrip(";").split()
        out.append((int(cells[0]), int(cells[1]), name.strip()))
    return out


def test_two_copies_stacked_behind_one_slack(tmp_path, imported):
    single, _ = imported
    out = tmp_path / "two"
    result = run("--from", FIXTURE, "--code", CODE, "--code", CODE, "--out", out)
    assert result.returncode == 0, result.stderr
    n = len(case_buses(single / "case.m"))
    buses = case_buses(out / "case.m")
    assert len(buses) == 2 * (n - 1) + 1
    assert [b[0] for b in buses] == list(range(1, 2 * (n - 1) + 2))
    assert [b[1] for b in buses].count(3) == 1 and buses[0][1] == 3
    # The per-copy buses carry the single grid's loads: copy k's bus b is b + k (n - 1).
    one = {int(b[0]): b for b in case_buses(single / "case.m")}
    two = {int(b[0]): b for b in buses}
    for k in (0, 1):
        for b in range(2, n + 1):
            assert two[b + k * (n - 1)][2:4] == one[b][2:4], (k, b)
    assert two[1][2:4] == [2 * one[1][2], 2 * one[1][3]]
    s1 = json.loads((single / "scenario.json").read_text())
    s2 = json.loads((out / "scenario.json").read_text())
    shift = lambda e, k: {**e, "bus": e["bus"] + k * (n - 1) if e["bus"] > 1 else 1}
    for key in ("loads", "injections"):
        assert sorted(map(json.dumps, s2[key])) == sorted(
            json.dumps(shift(e, k)) for k in (0, 1) for e in s1[key]), key
    assert sorted((p["bus"], p["s_max_mva"]) for p in s2["pvs"]) == sorted(
        (shift(p, k)["bus"], p["s_max_mva"]) for k in (0, 1) for p in s1["pvs"])
    # Default devices: the single grid's placement in each copy, its ratings.
    assert [d["bus"] for d in s2["dgs"]] == [d["bus"] + k * (n - 1) for k in (0, 1)
                                            for d in s1["dgs"]]
    assert s2["dgs"][0] == s1["dgs"][0] and s2["batteries"][0] == s1["batteries"][0]
    assert len(s2["batteries"]) == 2 * len(s1["batteries"])
    # One slack; every name written out unique; the profile columns once each.
    names = list(csv.DictReader(open(out / "bus-names.csv")))
    assert len(names) == len(buses)
    nodes = [m for r in names for m in r["merged_nodes"].split("|")]
    assert len(nodes) == len(set(nodes)) == 2 * sum(
        len(r["merged_nodes"].split("|")) for r in csv.DictReader(open(single / "bus-names.csv")))
    assert len({r["node"] for r in names}) == len(names)
    assert names[0]["node"] == "LV1.101 Bus 4 #1"
    assert "LV1.101 Bus 4 #2" in names[0]["merged_nodes"].split("|")
    branches = case_branches(out / "case.m")
    assert len(branches) == 2 * (n - 1)
    assert len({name for _, _, name in branches}) == len(branches)
    assert sum(1 for f, _, _ in branches if f == 1) == 2 * sum(
        1 for f, _, _ in case_branches(single / "case.m") if f == 1)
    header = (out / "profiles.csv").read_text().split("\n", 1)[0].split(",")
    assert header == ["time"] + PROFILE_COLUMNS
    # Both copies at the same slack voltage: each copy's NodePFResult is the stack's.
    ref = list(csv.DictReader(open(out / "reference-pf.csv")))
    assert len(ref) == len(buses)
    m = re.search(r"max \|dV\| = (\S+) pu", result.stdout)
    assert m and float(m.group(1)) < 1e-5, result.stdout
    # --dg takes the stacked numbers.
    result = run("--from", FIXTURE, "--code", CODE, "--code", CODE, "--out", tmp_path / "d",
                 "--dg", 2 * (n - 1) + 1)
    assert result.returncode == 0, result.stderr
    s3 = json.loads((tmp_path / "d" / "scenario.json").read_text())
    assert [d["bus"] for d in s3["dgs"]] == [2 * (n - 1) + 1]
    err = one_line_error(run("--from", FIXTURE, "--code", CODE, "--code", CODE, "--out",
                             tmp_path / "e", "--dg", 2 * (n - 1) + 2))
    assert f"buses 1-{2 * (n - 1) + 1}" in err


def test_pf_result_with_two_codes_is_an_error(tmp_path):
    out = tmp_path / "x"
    pf = REPO / "tests" / "fixtures" / "simbench" / "NodePFResult-1-MV-rural--0-sw.csv"
    err = one_line_error(run("--from", FIXTURE, "--code", CODE, "--code", CODE, "--out", out,
                             "--pf-result", pf))
    assert "--pf-result" in err and "one --code" in err, err
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_profiles_above_the_size_limit_are_split_into_loads_and_generation(imported, tmp_path):
    """--split-profiles-above MIB: a profile file larger than that is written as the load
    columns and the others, the same rows, both listed in scenario.json; together they
    hold exactly the one file's cells."""
    out = tmp_path / "split"
    result = import_to(out, "--split-profiles-above", "0")
    assert result.returncode == 0, result.stderr
    names = sorted(p.name for p in out.iterdir())
    assert "profiles.csv" not in names
    assert {"profiles-loads.csv", "profiles-generation.csv"} <= set(names)
    s = json.loads((out / "scenario.json").read_text())
    assert s["profiles"]["file"] == ["profiles-loads.csv", "profiles-generation.csv"]
    one = [line.split(",") for line in (imported[0] / "profiles.csv").read_text().splitlines()]
    loads = [line.split(",") for line in (out / "profiles-loads.csv").read_text().splitlines()]
    gen = [line.split(",") for line in (out / "profiles-generation.csv").read_text().splitlines()]
    assert loads[0] == ["time"] + [c for c in PROFILE_COLUMNS if c.endswith(("_pload", "_qload"))]
    assert gen[0] == ["time", "PV5"]
    assert len(loads) == len(gen) == len(one) == 1 + 35136
    for row, l_row, g_row in zip(one, loads, gen):
        assert l_row[0] == g_row[0] == row[0]
        assert dict(zip(one[0], row)) == {**dict(zip(loads[0], l_row)), **dict(zip(gen[0], g_row))}
    # Under the limit (the default, 8 MiB): one file, as before.
    assert imported[0].joinpath("profiles.csv").is_file()
