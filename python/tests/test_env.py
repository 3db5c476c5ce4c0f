"""The Python package against the engine: gymnasium's checker, the reference policies'
figures against `rl2 simulate --json`, the vectorised env against the single one, the
penalty verification and the documented exceptions.

Run from anywhere after `pip install ./python`: `python3 -m pytest python/tests`.
"""

import json
import math
import os
import subprocess
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rl2

REPO = Path(__file__).resolve().parents[2]
FEEDERS = ["ieee33", "ieee69"]
TEST_DAY = "2016-02-04"


def rl2_command() -> list:
    """The rl2 command line of this repository: `$RL2_CLI` if set (`.ci/run` points it at
    the binary `cargo test` has just built), else through cargo (built if needed; a plain
    build compiles the dependencies again, without the tests' features)."""
    if os.environ.get("RL2_CLI"):
        return [os.environ["RL2_CLI"]]
    return ["cargo", "run", "--quiet", "--bin", "rl2", "--"]


def rl2_cli(*args: str) -> str:
    """Runs the rl2 command line and returns what it printed."""
    out = subprocess.run(
        [*rl2_command(), *args],
        cwd=REPO,
        check=True,
        capture_output=True,
        text=True,
    )
    return out.stdout


@pytest.mark.parametrize("feeder", FEEDERS)
def test_check_env_passes(feeder):
    env = rl2.AdnEnv(case=f"cases/{feeder}")
    check_env(env, skip_render_check=True)
    made = gym.make(f"rl2/{feeder}-v0")
    check_env(made.unwrapped, skip_render_check=True)
    assert made.unwrapped.observation_names == env.observation_names


def test_spaces_and_names():
    env = rl2.AdnEnv(case="cases/ieee33")
    assert env.action_space.shape == (8,)
    assert len(env.observation_names) == env.observation_space.shape[0]
    assert env.observation_names[0] == "p_load_bus1"
    assert "time_of_day" in env.observation_names
    obs, info = env.reset(seed=3, options={"day": TEST_DAY})
    assert info["day"] == TEST_DAY and obs.dtype == np.float32
    assert env.observation_space.contains(obs)


def run_policy(env, policy):
    """A whole day through `step`, summed in Python."""
    cost, vvr, steps = 0.0, 0.0, 0
    env.reset(seed=0, options={"day": TEST_DAY})
    while True:
        obs, r, terminated, truncated, info = env.step(policy.act(env))
        cost += info["cost_k"]
        vvr += info["vvr"]
        steps += 1
        if terminated or truncated:
            return cost, vvr / steps, steps, env.day_summary(policy.name)


@pytest.mark.parametrize("feeder", FEEDERS)
@pytest.mark.parametrize("policy", [rl2.IdlePolicy(), rl2.RulePolicy()], ids=["idle", "rule"])
def test_reference_policies_match_cli(feeder, policy):
    cli = json.loads(rl2_cli("simulate", "--case", f"cases/{feeder}", "--policy", policy.name, "--json"))
    env = rl2.AdnEnv(case=f"cases/{feeder}")
    cost, vvr, steps, summary = run_policy(env, policy)
    assert steps == cli["steps"] == 96
    assert abs(cost - cli["cost_k"]) <= 1e-9, (cost, cli["cost_k"])
    assert abs(vvr - cli["vvr_mean"]) <= 1e-9, (vvr, cli["vvr_mean"])
    assert abs(summary["cost_k"] - cli["cost_k"]) <= 1e-9
    sim = rl2.simulate(case=f"cases/{feeder}", day=TEST_DAY, policy=policy.name)
    assert sim.keys() == cli.keys()
    for k, v in cli.items():
        if isinstance(v, float):
            assert abs(sim[k] - v) <= 1e-9, k
        else:
            assert sim[k] == v, k


def test_simulate_with_shield_reports_the_shield():
    sim = rl2.simulate(case="cases/ieee33", policy="rule", shield=True)
    cli = json.loads(rl2_cli("simulate", "--case", "cases/ieee33", "--policy", "rule", "--shield", "--json"))
    assert sim["policy"] == "rule+shield"
    assert abs(sim["cost_k"] - cli["cost_k"]) <= 1e-9
    assert sim["shield"] == cli["shield"]


def test_info_and_reward():
    env = rl2.AdnEnv(case="cases/ieee33")
    env.reset(seed=1)
    obs, r, terminated, truncated, info = env.step(np.zeros(8, dtype=np.float32))
    for key in ["cost_k", "reward", "voltage_penalty", "branch_penalty", "vvr", "bvr", "pf_failed"]:
        assert key in info, key
    assert info["reward"] == -info["cost_k"]
    # eq. (24) with beta_r = 1 on ieee33.
    assert math.isclose(r, info["reward"] - info["voltage_penalty"] - info["branch_penalty"], rel_tol=0, abs_tol=1e-12)
    assert not terminated and not truncated and info["pf_failed"] is False


def test_seeds_reproduce_training_days():
    a, b = rl2.AdnEnv(case="cases/ieee33"), rl2.AdnEnv(case="cases/ieee33")
    oa, _ = a.reset(seed=7)
    ob, _ = b.reset(seed=7)
    assert np.array_equal(oa, ob) and a.day == b.day
    days = {a.reset()[1]["day"] for _ in range(20)}
    assert len(days) > 1, "training days should vary between resets"


def test_fixed_day_and_day_option():
    env = rl2.AdnEnv(case="cases/ieee33", day="2016-03-01")
    assert env.reset(seed=0)[1]["day"] == "2016-03-01"
    assert env.reset(options={"day": TEST_DAY})[1]["day"] == TEST_DAY


def test_vec_env_matches_single_envs():
    n = 4
    vec = rl2.AdnVecEnv(n, case="cases/ieee33", day=TEST_DAY)
    singles = [rl2.AdnEnv(case="cases/ieee33", day=TEST_DAY) for _ in range(n)]
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (n, vec.single_observation_space.shape[0])
    for k, env in enumerate(singles):
        o, _ = env.reset(seed=k)
        assert np.array_equal(obs[k], o)
    rng = np.random.default_rng(0)
    for t in range(96):
        actions = rng.uniform(-1, 1, size=(n, 8))
        obs, r, term, trunc, info = vec.step(actions)
        for k, env in enumerate(singles):
            o, rk, tk, uk, ik = env.step(actions[k])
            assert np.array_equal(obs[k], o)
            assert r[k] == rk and term[k] == tk and trunc[k] == uk
            assert info["cost_k"][k] == ik["cost_k"] and info["vvr"][k] == ik["vvr"]
    assert trunc.all()
    # Next-step autoreset: the call after the last step starts new days.
    obs, r, term, trunc, _ = vec.step(np.zeros((n, 8)))
    assert (r == 0).all() and not term.any() and not trunc.any()
    assert np.array_equal(obs[0], singles[0].reset(options={"day": TEST_DAY})[0])


def test_vec_env_parallel_path_is_deterministic():
    # n >= 16 steps on the thread pool; results must not depend on it.
    a = rl2.AdnVecEnv(32, case="cases/ieee69")
    b = rl2.AdnVecEnv(32, case="cases/ieee69")
    oa, _ = a.reset(seed=5)
    ob, _ = b.reset(seed=5)
    assert np.array_equal(oa, ob)
    acts = np.random.default_rng(1).uniform(-1, 1, size=(32, 8))
    for _ in range(10):
        ra, rb = a.step(acts), b.step(acts)
        assert np.array_equal(ra[0], rb[0]) and np.array_equal(ra[1], rb[1])


L2 = {
    "voltage_penalty": {"formula": "100*max(0, v_min - v, v - v_max)**2", "rationale": "L2"},
    "branch_penalty": {"formula": "10*max(0, s/s_max - 1)", "rationale": "L1"},
}
# Negative inside the band: `rl2 penalty check` rejects it.
BAD = {"voltage_penalty": {"formula": "v - 1"}, "branch_penalty": {"formula": "max(0, s - s_max)"}}


def test_penalty_designs_as_dict_text_and_file(tmp_path):
    f = tmp_path / "design.json"
    f.write_text(json.dumps({"round": 1, "design": L2}))
    rewards = []
    for penalty in [L2, json.dumps(L2), f, str(f)]:
        env = rl2.AdnEnv(case="cases/ieee33", penalty=penalty, day=TEST_DAY)
        env.reset(seed=0)
        rewards.append(env.step(np.full(8, -1.0))[1])
    assert len(set(rewards)) == 1
    assert "verdict: PASSED" in rl2.check_penalty(L2, case="cases/ieee33")


def test_failed_design_raises_the_report(tmp_path):
    with pytest.raises(rl2.PenaltyVerificationError) as e:
        rl2.AdnEnv(case="cases/ieee33", penalty=BAD)
    assert isinstance(e.value, ValueError)
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(BAD))
    # The same report as the command line prints.
    out = subprocess.run(
        [*rl2_command(), "penalty", "check", "--case", "cases/ieee33", str(f)],
        cwd=REPO, capture_output=True, text=True,
    )
    assert out.returncode != 0
    report = str(e.value).split("\n", 1)[1]
    assert report.strip() in out.stdout, (report, out.stdout)
    with pytest.raises(rl2.PenaltyVerificationError) as e2:
        rl2.check_penalty(BAD)
    assert str(e2.value).strip() == report.strip()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"case": "cases/no-such-feeder"}, "scenario.json"),
        ({"case": "cases/ieee33", "day": "2031-01-01"}, "not in the profile data"),
        ({"case": "cases/ieee33", "day": "Feb 4"}, "Feb 4"),
        ({"case": "cases/ieee33", "observation": "everything"}, "observation"),
        ({"case": "cases/ieee33", "penalty": {"voltage_penalty": {"formula": "v"}}}, "branch_penalty"),
        ({"case": "cases/ieee33", "penalty": "no/such/design.json"}, "no/such/design.json"),
        ({"case": "cases/ieee33", "penalty": {"voltage_penalty": {"formula": "v +* 2"}, "branch_penalty": {"formula": "s"}}}, "expected a number"),
        ({"case": "cases/ieee33", "penalty": 3}, "penalty"),
    ],
)
def test_bad_arguments_raise_value_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        rl2.AdnEnv(**kwargs)


def test_bad_actions_raise_value_error():
    env = rl2.AdnEnv(case="cases/ieee33")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(7))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((1, 8)))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([0, 0, 0, np.nan, 0, 0, 0, 0]))
    with pytest.raises(ValueError, match="inf"):
        env.step([0, 0, 0, 0, 0, 0, 0, np.inf])
    with pytest.raises(ValueError):
        env.step(["a"] * 8)
    with pytest.raises(ValueError, match="not in the profile data"):
        env.reset(options={"day": "2030-05-05"})
    # The env is still usable after every rejected call.
    assert env.step(np.zeros(8))[4]["step"] == 0
    vec = rl2.AdnVecEnv(2, case="cases/ieee33")
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((3, 8)))
    with pytest.raises(ValueError, match="NaN"):
        vec.step(np.array([[0.0] * 8, [np.nan] * 8]))
    with pytest.raises(ValueError):
        rl2.AdnVecEnv(0)
    with pytest.raises(ValueError, match="unknown policy"):
        rl2.simulate(policy="clever")


def test_case_lookup(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    # Neither a name nor a repository path exists here: both resolve to the repository.
    assert Path(rl2.find_case("ieee33")) == (REPO / "cases/ieee33").resolve()
    assert Path(rl2.find_case("cases/ieee69")) == (REPO / "cases/ieee69").resolve()
    assert rl2.AdnEnv(case="ieee33").observation_space.shape[0] > 0
    absolute = str(REPO / "cases/ieee33")
    assert rl2.find_case(absolute) == absolute


def test_bundled_cases_without_the_clone(monkeypatch, tmp_path):
    # An installed package whose build clone is gone: the cases compiled into the
    # extension are unpacked into the cache and give the same environment.
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("RL2_CASES", raising=False)
    monkeypatch.setattr(rl2._rl2, "SOURCE_CASES", str(tmp_path / "no-clone" / "cases"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    found = Path(rl2.find_case("ieee69"))
    assert found == (tmp_path / "cache/rl2" / rl2.__version__ / "cases/ieee69").resolve()
    assert (found.parent / "profiles/NOTICE").is_file()
    assert (found.parent / "LICENSE-MATPOWER").is_file()
    for name in ("scenario.json", "case69.m"):
        assert (found / name).read_bytes() == (REPO / "cases/ieee69" / name).read_bytes()
    bundled = rl2.AdnEnv(case="cases/ieee69")
    repo = rl2.AdnEnv(case=str(REPO / "cases/ieee69"))
    a, _ = bundled.reset(seed=3)
    b, _ = repo.reset(seed=3)
    np.testing.assert_array_equal(a, b)
    # A name that is not shipped stays as given, for the engine's error.
    assert rl2.find_case("ieee118") == "ieee118"


def test_shielded_env_steps():
    env = rl2.AdnEnv(case="cases/ieee33", shield=True, day=TEST_DAY)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.ones(8))
    assert "shield_intervened" in info and "shield_safe" in info


THREE_BUS = """function mpc = three
mpc.version = '2';
mpc.baseMVA = 10;
mpc.bus = [
	1	3	0	0	0	0	1	1	0	12.66	1	1.1	0.9;
	2	1	1.0	0.4	0	0	1	1	0	12.66	1	1.1	0.9;
	3	1	2.5	1.0	0	0	1	1	0	12.66	1	1.1	0.9;
];
mpc.gen = [
	1	0	0	10	-10	1	100	1	10	0	0	0	0	0	0	0	0	0	0	0	0;
];
mpc.branch = [
	1	2	0.03	0.03	0	0	0	0	0	0	1	-360	360;
	2	3	0.05	0.04	0	0	0	0	0	0	1	-360	360;
];
"""


def three_bus(tmp_path):
    """A three-bus feeder with a DG, a PV and a battery: the MPC re-solves it in ms."""
    (tmp_path / "three.m").write_text(THREE_BUS)
    profile = REPO / "cases/profiles/simbench-mv-profiles-2016.csv"
    scenario = {
        "name": "three", "case_file": "three.m",
        "v_min_pu": 0.95, "v_max_pu": 1.05, "s_max_mva": 5.0, "dt_h": 0.25, "steps": 96,
        "profiles": {"file": str(profile), "load_column": "mv_urban_pload",
                     "scaling": "annual_max", "clock": "eu_summer_time"},
        "tariff": {"buy": [{"from": "00:00", "to": "08:00", "price_per_kwh": 0.3},
                           {"from": "08:00", "to": "18:00", "price_per_kwh": 1.0},
                           {"from": "18:00", "to": "24:00", "price_per_kwh": 0.6}],
                   "sell_fraction_of_buy": 0.5},
        "test_day": "2016-02-04",
        "validation_days": {"list": ["2016-03-01"]},
        "training_noise": {"sigma": 0.03, "clip_min": 0.91, "clip_max": 1.09},
        "dgs": [{"bus": 3, "p_min_mw": 0.0, "p_max_mw": 0.8, "q_min_mvar": -0.4, "q_max_mvar": 0.6,
                 "ramp_mw_per_step": 0.2, "p_initial_mw": 0.0, "cost_per_kwh": 0.55}],
        "pvs": [{"bus": 2, "s_max_mva": 1.0, "profile_column": "PV3"}],
        "batteries": [{"bus": 3, "p_min_mw": -0.5, "p_max_mw": 0.5, "energy_mwh": 2.0,
                       "soc_min_frac": 0.1, "soc_max_frac": 0.9, "soc_initial_frac": 0.5,
                       "efficiency": 0.95, "cost_charge_per_kwh": 0.02, "cost_discharge_per_kwh": 0.02}],
    }
    (tmp_path / "scenario.json").write_text(json.dumps(scenario))
    return str(tmp_path)


def test_mpc_from_python_matches_the_cli(tmp_path):
    # The oracle MPC lands on the day's optimum (to half a per cent), and Python's day
    # equals the command line's; the engine's policy_action reaches the same controller.
    case = three_bus(tmp_path)
    sim = rl2.simulate(case=case, policy="mpc:oracle")
    cli = json.loads(rl2_cli("simulate", "--case", case, "--policy", "mpc:oracle", "--json"))
    assert abs(sim["cost_k"] - cli["cost_k"]) <= 1e-9
    assert sim["mpc"]["steps"] == 96 and sim["mpc"]["fallback_steps"] == 0
    out = str(tmp_path / "optimum")
    opt = json.loads(rl2_cli("baseline", "--case", case, "--out", out, "--solve", "--json"))
    assert opt["relaxation_exact"] is True
    assert abs(sim["cost_k"] / opt["ac_cost_k"] - 1) < 5e-3
    cost, _, steps, _ = run_policy(rl2.AdnEnv(case=case), rl2.MpcPolicy("oracle"))
    assert steps == 96 and abs(cost - sim["cost_k"]) <= 1e-9, (cost, sim["cost_k"])
    with pytest.raises(ValueError, match="unknown MPC forecast"):
        rl2.simulate(case=case, policy="mpc:crystal-ball")
