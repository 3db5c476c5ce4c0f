//! Integration tests of the env module on the shipped scenarios: a hand-checked step,
//! clipping inside the environment, penalties, seeds, the idle policy's violations,
//! power-flow failure, bad scenario files, no allocation per step, and the CLI.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use rand::rngs::StdRng;
use rand::SeedableRng;
use rl2::env::{
    run_day, AdnEnv, ConstantPolicy, DayChoice, DayProfile, FnPenalty, IdlePolicy, NoPenalty,
    ObservationSet, Policy, RulePolicy, SafetyPenalty, Scenario, Setpoints, TraceRow,
};
use rl2::penalty::{CompiledDesign, PenaltyDesign, PenaltySpec};

// ---- an allocation counter for this thread (tests run on several threads) ----

struct Counting;
thread_local! {
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(p, l, n) }
    }
}
#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    ALLOCS.with(|c| c.get())
}

// ---- shared fixtures ----

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn ieee33() -> Arc<Scenario> {
    static S: OnceLock<Arc<Scenario>> = OnceLock::new();
    S.get_or_init(|| Arc::new(Scenario::load(&root().join("cases/ieee33")).unwrap()))
        .clone()
}

fn ieee69() -> Arc<Scenario> {
    static S: OnceLock<Arc<Scenario>> = OnceLock::new();
    S.get_or_init(|| Arc::new(Scenario::load(&root().join("cases/ieee69")).unwrap()))
        .clone()
}

/// The one load factor of an IEEE scenario at step `t` (bus 2 carries a load).
fn shared_factor(s: &Scenario, p: &DayProfile, t: usize) -> f64 {
    p.load_p_mw[t][1] / s.network.buses[1].pd_mw
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

// ---- scenario data ----

#[test]
fn scenario_days_and_limits() {
    let s = ieee33();
    assert_eq!(s.network.n_buses(), 33);
    assert_eq!(s.test_day().to_string(), "2016-02-04");
    let v = s.validation_days();
    assert_eq!(v.len(), 30);
    assert_eq!(v[0].to_string(), "2016-01-10");
    assert_eq!(v[1].to_string(), "2016-01-22");
    assert_eq!(v[2].to_string(), "2016-02-03");
    assert_eq!(v[29].to_string(), "2016-12-23");
    assert_eq!(s.training_days().len(), 366 - 31);
    assert!(!s.training_days().contains(&s.test_day()));
    let l = s.limits();
    assert_eq!((l.v_min_pu, l.v_max_pu, l.s_max_mva), (0.95, 1.05, 5.0));
    assert_eq!(ieee69().limits().s_max_mva, 4.7);
    let p = s.day_profile(s.test_day());
    assert_eq!((p.load_p_mw.len(), p.load_q_mvar.len()), (96, 96));
    // Every bus's load follows the one load column: P_t / P_base is the same at every bus.
    let factors: Vec<f64> = (0..96).map(|t| shared_factor(&s, &p, t)).collect();
    for (t, row) in p.load_p_mw.iter().enumerate() {
        for (b, p_mw) in s.network.buses.iter().zip(row) {
            assert!(close(*p_mw, b.pd_mw * factors[t], 1e-15), "{t} {p_mw}");
        }
    }
    // The spec: the test day peaks at 92 % of the annual load peak.
    let peak = factors.iter().copied().fold(0.0, f64::max);
    assert!(close(peak, 0.9225, 5e-4), "{peak}");
    assert_eq!(
        (
            p.buy_price_per_kwh[0],
            p.buy_price_per_kwh[40],
            p.sell_price_per_kwh[40]
        ),
        (0.3, 1.0, 0.5)
    );
    assert!(s.day("2017-01-01").is_err());
    let ids: Vec<u32> = s.dgs().iter().map(|d| d.bus_id.0).collect();
    assert_eq!(ids, [18, 33]);
    assert_eq!(s.pvs()[1].profile_column, "PV5");
    assert_eq!(s.batteries()[0].bus_id.0, 21);
}

// ---- a hand-checked step ----

#[test]
fn hand_computed_step_on_ieee33() {
    let s = ieee33();
    // Voltage penalty 10·|V − 1|, branch penalty S itself, so r' can be recomputed.
    let pen = Arc::new(FnPenalty(|v: f64| 10.0 * (v - 1.0).abs(), |x: f64| x));
    let mut env = AdnEnv::new(s.clone(), pen).unwrap();
    let day = s.day("2016-02-04").unwrap();
    env.reset(DayChoice::Named(day), &mut StdRng::seed_from_u64(1));
    // Go to 12:00 (step 48: buy 1.00, sell 0.50, sun up) with the idle policy.
    let mut a = vec![0.0; 8];
    while env.step_index() < 48 {
        IdlePolicy.act(&env, &mut a);
        env.step(&a);
    }
    let f = shared_factor(&s, env.profile(), 48);
    let pv_av = env.pv_available_mw().to_vec();
    assert!(pv_av[0] > 0.3 && pv_av[1] > 0.3, "{pv_av:?}");
    let soc0 = env.soc_frac().to_vec();
    assert_eq!(soc0, [0.5, 0.5]);
    let sp = Setpoints {
        dg_p_mw: vec![0.8, 0.1],    // DG1 asks 0.8 from 0: the ramp allows 0.2
        dg_q_mvar: vec![0.9, -0.9], // clipped to [−0.4, 0.6]
        bess_p_mw: vec![0.4, -0.3], // discharge and charge
        pv_p_mw: vec![0.0, 0.0],    // ignored: PV runs at its available power
        pv_q_mvar: vec![1.0, 0.1],  // PV1 clipped to the inverter circle
    };
    let r = env.step_setpoints(&sp).clone();
    let a = &r.setpoints;
    assert_eq!(a.dg_p_mw, [0.2, 0.1]);
    assert_eq!(a.dg_q_mvar, [0.6, -0.4]);
    assert_eq!(a.bess_p_mw, [0.4, -0.3]);
    assert_eq!(a.pv_p_mw, pv_av);
    assert!(close(
        a.pv_q_mvar[0],
        (1.0 - pv_av[0] * pv_av[0]).sqrt(),
        1e-12
    ));
    assert_eq!(a.pv_q_mvar[1], 0.1);

    // Physics: P0 = loads − injections + losses.
    let load_mw: f64 = s.network.buses.iter().map(|b| b.pd_mw * f).sum();
    let inj_mw = 0.3 + 0.1 + pv_av[0] + pv_av[1];
    assert!(
        close(r.p0_mw, load_mw - inj_mw + r.loss_mw, 1e-6),
        "{} vs {}",
        r.p0_mw,
        load_mw - inj_mw + r.loss_mw
    );
    assert!(r.loss_mw > 0.0 && r.p0_mw > 0.0);
    // Costs by hand, Δt = 0.25 h, k = price · MW · Δt.
    let dg = (0.2 + 0.1) * 0.55 * 0.25;
    let bess = (0.4 + 0.3) * 0.02 * 0.25;
    let grid = r.p0_mw * 1.00 * 0.25;
    assert!(
        close(r.cost.dg_k, dg, 1e-12)
            && close(r.cost.bess_k, bess, 1e-12)
            && close(r.cost.grid_k, grid, 1e-12)
    );
    assert!(close(r.cost_k, dg + bess + grid, 1e-12));
    assert_eq!(r.reward, -r.cost_k);
    // SOC (eq. 15): discharge 0.4 MW → −0.4·0.25/(0.95·2); charge 0.3 MW → +0.95·0.3·0.25/2.
    assert!(close(r.soc_frac[0], 0.5 - 0.4 * 0.25 / (0.95 * 2.0), 1e-15));
    assert!(close(r.soc_frac[1], 0.5 + 0.95 * 0.3 * 0.25 / 2.0, 1e-15));
    // eq. (24) with the constructed penalties.
    let vm = env.vm_pu();
    let vpen = vm.iter().map(|v| 10.0 * (v - 1.0).abs()).sum::<f64>() / 33.0;
    let bpen = env.branch_s_mva().iter().sum::<f64>() / 32.0;
    assert_eq!(env.branch_s_mva().len(), 32);
    assert!(close(r.voltage_penalty, vpen, 1e-12) && close(r.branch_penalty, bpen, 1e-12));
    assert!(close(r.final_reward, r.reward - vpen - bpen, 1e-12));
    // VVR from the voltages.
    let nv = vm.iter().filter(|&&v| !(0.95..=1.05).contains(&v)).count();
    assert_eq!(r.voltage_violations as usize, nv);
    assert!(close(r.vvr, nv as f64 / 33.0, 1e-15));
    assert_eq!(
        (r.step, r.terminated, r.truncated, r.pf_failed),
        (48, false, false, false)
    );

    // Next step: DG1 may climb another 0.2 from 0.2; ask for a 0 from 0.2 on DG1 → 0.0.
    let sp2 = Setpoints {
        dg_p_mw: vec![0.8, 0.0],
        ..sp
    };
    let r2 = env.step_setpoints(&sp2);
    assert!(close(r2.setpoints.dg_p_mw[0], 0.4, 1e-15));
    assert_eq!(r2.setpoints.dg_p_mw[1], 0.0);
}

#[test]
fn battery_soc_stays_in_band_and_reaches_its_bounds() {
    let s = ieee33();
    let mut env = AdnEnv::new(s.clone(), Arc::new(NoPenalty)).unwrap();
    env.reset(
        DayChoice::Named(s.test_day()),
        &mut StdRng::seed_from_u64(0),
    );
    // Battery 1 discharges, battery 2 charges at full power all day.
    let mut a = [0.0; 8];
    a[4] = 1.0;
    a[5] = -1.0;
    let mut hit_floor = false;
    let mut hit_ceiling = false;
    while !env.is_done() {
        let r = env.step(&a);
        let (s1, s2) = (r.soc_frac[0], r.soc_frac[1]);
        assert!(
            (0.1..=0.9).contains(&s1) && (0.1..=0.9).contains(&s2),
            "{s1} {s2}"
        );
        hit_floor |= s1 == 0.1;
        hit_ceiling |= s2 == 0.9;
        assert!(r.setpoints.bess_p_mw[0] >= 0.0 && r.setpoints.bess_p_mw[1] <= 0.0);
    }
    assert!(hit_floor && hit_ceiling);
    // At the bounds the clipped power is 0.
    let r = env.last_result();
    assert!(r.setpoints.bess_p_mw[0].abs() < 1e-12 && r.setpoints.bess_p_mw[1].abs() < 1e-12);
}

// ---- days, seeds, noise ----

fn training_trace(seed: u64) -> (String, Vec<TraceRow>, Vec<f64>) {
    let s = ieee33();
    let mut env = AdnEnv::new(s.clone(), Arc::new(NoPenalty)).unwrap();
    let mut rng = StdRng::seed_from_u64(seed);
    let obs0 = env.reset(DayChoice::Training, &mut rng).to_vec();
    let mut rows = Vec::new();
    let mut p = ConstantPolicy(0.3);
    let mut a = vec![0.0; 8];
    while !env.is_done() {
        p.act(&env, &mut a);
        env.step(&a);
        rows.push(TraceRow::from_step(env.last_result(), &s));
    }
    (env.day().to_string(), rows, obs0)
}

#[test]
fn same_seed_same_day_and_trace() {
    let (d1, t1, o1) = training_trace(7);
    let (d2, t2, o2) = training_trace(7);
    assert_eq!(d1, d2);
    assert_eq!(o1, o2);
    assert_eq!(t1, t2);
    let (d3, t3, _) = training_trace(8);
    assert!(d3 != d1 || t3 != t1);
}

#[test]
fn training_days_and_noise() {
    let s = ieee33();
    let mut env = AdnEnv::new(s.clone(), Arc::new(NoPenalty)).unwrap();
    let mut rng = StdRng::seed_from_u64(3);
    let mut seen = std::collections::HashSet::new();
    let mut ratios = Vec::new();
    for _ in 0..300 {
        env.reset(DayChoice::Training, &mut rng);
        let d = env.day();
        assert!(
            d != s.test_day() && !s.validation_days().contains(&d),
            "{d}"
        );
        seen.insert(d);
        for (i, b) in s.network.buses.iter().enumerate() {
            if b.pd_mw > 0.0 {
                let r = env.loads_mw().0[i] / env.profile().load_p_mw[0][i];
                assert!((0.91 - 1e-12..=1.09 + 1e-12).contains(&r), "{r}");
                ratios.push(r);
            }
        }
    }
    assert!(seen.len() > 150, "{}", seen.len()); // uniform over 335 days
    let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
    let sd = (ratios.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / ratios.len() as f64).sqrt();
    assert!(
        close(mean, 1.0, 0.003) && close(sd, 0.03, 0.003),
        "{mean} {sd}"
    );
    // A named day is noise-free.
    env.reset(DayChoice::Named(s.test_day()), &mut rng);
    assert_eq!(env.loads_mw().0[1], env.profile().load_p_mw[0][1]);
}

// ---- policies ----

#[test]
fn idle_policy_violates_on_the_ieee33_test_day() {
    let s = ieee33();
    let mut env = AdnEnv::new(s.clone(), Arc::new(NoPenalty)).unwrap();
    let (m, rows) = run_day(&mut env, &mut IdlePolicy, s.test_day()).unwrap();
    assert_eq!((m.steps, rows.len(), m.pf_failures), (96, 96, 0));
    assert!(m.voltage_violations > 100 && m.min_vm_pu < 0.93, "{m:?}");
    assert_eq!(m.min_vm_bus, 18);
    assert!(rows
        .iter()
        .all(|r| r.setpoints.dg_p_mw == [0.0, 0.0] && r.setpoints.bess_p_mw == [0.0, 0.0]));
    assert!(rows
        .iter()
        .all(|r| r.setpoints.pv_q_mvar == [0.0, 0.0] && r.setpoints.dg_q_mvar == [0.0, 0.0]));
    let total: f64 = rows.iter().map(|r| r.cost_k).sum();
    assert!(close(total, m.cost_k, 1e-9));
    assert!(close(
        rows.iter().map(|r| r.vvr).sum::<f64>() / 96.0,
        m.vvr_mean,
        1e-12
    ));
    assert_eq!(rows.last().unwrap().time, "23:45");
}

#[test]
fn rule_policy_is_cheaper_and_safer_than_idle() {
    for s in [ieee33(), ieee69()] {
        let mut env = AdnEnv::new(s.clone(), Arc::new(NoPenalty)).unwrap();
        let (idle, _) = run_day(&mut env, &mut IdlePolicy, s.test_day()).unwrap();
        let (rule, rows) = run_day(&mut env, &mut RulePolicy::new(), s.test_day()).unwrap();
        assert!(
            rule.cost_k < idle.cost_k && rule.voltage_violations < idle.voltage_violations,
            "{}",
            s.name
        );
        // Batteries charge in the valley (00:00) and discharge at the peak (10:00).
        assert!(rows[0].setpoints.bess_p_mw.iter().all(|&p| p < 0.0));
        assert!(rows[40].setpoints.bess_p_mw.iter().all(|&p| p > 0.0));
        // DGs off at 0.30, on at 1.00.
        assert_eq!(rows[0].setpoints.dg_p_mw, [0.0, 0.0]);
        assert!(rows[44].setpoints.dg_p_mw.iter().all(|&p| p > 0.7));
    }
}

// ---- observation ----

#[test]
fn observation_layout_is_named_and_finite() {
    let s = ieee69();
    let mut env =
        AdnEnv::with_observation(s.clone(), Arc::new(NoPenalty), ObservationSet::Paper).unwrap();
    let names = env.observation_names();
    assert_eq!(names.len(), env.observation_dim());
    assert_eq!(env.observation_dim(), 3 * 69 + 12 + 2);
    assert_eq!(names[0], "p_load_bus1");
    assert_eq!(names[2 * 69 + 64], "vm_bus65");
    assert_eq!(names[3 * 69], "dg1_p_bus18");
    assert_eq!(names.last().unwrap(), "price_buy");
    let obs = env
        .reset(
            DayChoice::Named(s.test_day()),
            &mut StdRng::seed_from_u64(0),
        )
        .to_vec();
    assert_eq!(
        obs[names.iter().position(|n| n == "bess1_soc_bus34").unwrap()],
        0.5
    );
    assert_eq!(obs[names.len() - 2], 0.0); // time of day at 00:00
    assert_eq!(obs[names.len() - 1], 0.3); // 0.30 / 1.00
    let mut a = [0.0; 8];
    while !env.is_done() {
        RulePolicy::new().act(&env, &mut a);
        env.step(&a);
        assert!(env
            .observation()
            .iter()
            .all(|x| x.is_finite() && x.abs() < 10.0));
    }
    assert_eq!(env.observation()[names.len() - 2], 1.0);
}

/// The tariff entries of the default observation, against the spec's three-level tariff
/// (0.30 in 00–08 and 22–24, 0.60 in 08–10, 15–18, 21–22, 1.00 in 10–15 and 18–21).
#[test]
fn tariff_observation_reads_the_prices_ahead() {
    let s = ieee33();
    let mut env = AdnEnv::new(s.clone(), Arc::new(NoPenalty)).unwrap();
    assert_eq!(env.observation_set(), ObservationSet::Tariff);
    let names = env.observation_names();
    assert_eq!(names.len(), env.observation_dim());
    assert_eq!(env.observation_dim(), 3 * 33 + 12 + 2 + 8);
    assert_eq!(
        AdnEnv::observation_dim_of(&s, ObservationSet::Paper),
        3 * 33 + 12 + 2
    );
    let at =
        |env: &AdnEnv, name: &str| env.observation()[names.iter().position(|n| n == name).unwrap()];
    env.reset(
        DayChoice::Named(s.test_day()),
        &mut StdRng::seed_from_u64(0),
    );
    assert_eq!(at(&env, "time_sin"), 0.0);
    assert_eq!(at(&env, "time_cos"), 1.0);
    assert_eq!(at(&env, "price_buy_max_ahead"), 1.0);
    // 20 steps in 10–15 and 12 in 18–21 at 1.00.
    assert!(close(at(&env, "peak_steps_ahead"), 32.0 / 96.0, 1e-12));
    let idle = [0.0; 8];
    while env.step_index() < 28 {
        env.step(&idle);
    }
    // 07:00: in 1 h 0.60, in 2 h 0.60 (09:00), in 4 h 1.00 (11:00), in 8 h 0.60 (15:00).
    assert_eq!(at(&env, "price_buy_in_1h"), 0.6);
    assert_eq!(at(&env, "price_buy_in_2h"), 0.6);
    assert_eq!(at(&env, "price_buy_in_4h"), 1.0);
    assert_eq!(at(&env, "price_buy_in_8h"), 0.6);
    assert!(close(
        at(&env, "time_sin"),
        (std::f64::consts::TAU * 28.0 / 96.0).sin(),
        1e-12
    ));
    while env.step_index() < 84 {
        env.step(&idle);
    }
    // 21:00: the dearest price left is 0.60 (21–22), over 4 steps; nothing after 24:00.
    assert_eq!(at(&env, "price_buy_max_ahead"), 0.6);
    assert!(close(at(&env, "peak_steps_ahead"), 4.0 / 96.0, 1e-12));
    assert_eq!(at(&env, "price_buy_in_4h"), 0.0);
}

/// The calendar observation: the tariff set plus the season and the kind of day, from
/// the date alone (2016-02-04 was a Thursday, 2016-01-10 a Sunday; 2016 has 366 days).
#[test]
fn calendar_observation_reads_the_season_and_the_weekend() {
    let s = ieee33();
    let mut env =
        AdnEnv::with_observation(s.clone(), Arc::new(NoPenalty), ObservationSet::Calendar).unwrap();
    let names = env.observation_names();
    assert_eq!(names.len(), env.observation_dim());
    assert_eq!(env.observation_dim(), 3 * 33 + 12 + 2 + 8 + 3);
    assert_eq!(
        &names[names.len() - 3..],
        ["year_sin", "year_cos", "weekend"]
    );
    let tail = |env: &mut AdnEnv, day: &str| -> Vec<f64> {
        let day = rl2::env::Day::parse(day).unwrap();
        let obs = env.reset(DayChoice::Named(day), &mut StdRng::seed_from_u64(0));
        obs[obs.len() - 3..].to_vec()
    };
    let angle = std::f64::consts::TAU * 34.0 / 366.0; // February 4 is day 35
    let thu = tail(&mut env, "2016-02-04");
    assert!(close(thu[0], angle.sin(), 1e-12) && close(thu[1], angle.cos(), 1e-12));
    assert_eq!(thu[2], 0.0);
    assert_eq!(tail(&mut env, "2016-01-10")[2], 1.0);
    let jan1 = tail(&mut env, "2016-01-01");
    assert!(close(jan1[0], 0.0, 1e-12) && close(jan1[1], 1.0, 1e-12));
    // The tariff entries are the default set's, unchanged.
    let mut tariff = AdnEnv::new(s.clone(), Arc::new(NoPenalty)).unwrap();
    let day = s.test_day();
    let a = tariff
        .reset(DayChoice::Named(day), &mut StdRng::seed_from_u64(0))
        .to_vec();
    let b = env.reset(DayChoice::Named(day), &mut StdRng::seed_from_u64(0));
    assert_eq!(a[..], b[..a.len()]);
}

/// The storage observation: the tariff set plus each battery's spread powers, worked by
/// hand from the ieee33 scenario (2 MWh, SOC band 0.1–0.9, η 0.95, ±0.5 MW; the day's
/// cheapest price 0.30 from 00:00 to 08:00 and from 22:00, dearer from 08:00 to 22:00:
/// 56 steps).
#[test]
fn storage_observation_spreads_the_stored_energy_over_the_dear_steps() {
    let s = ieee33();
    let mut env =
        AdnEnv::with_observation(s.clone(), Arc::new(NoPenalty), ObservationSet::Storage).unwrap();
    let names = env.observation_names();
    assert_eq!(names.len(), env.observation_dim());
    assert_eq!(env.observation_dim(), 3 * 33 + 12 + 2 + 8 + 4);
    assert_eq!(
        &names[names.len() - 4..],
        [
            "bess1_discharge_spread",
            "bess1_charge_spread",
            "bess2_discharge_spread",
            "bess2_charge_spread"
        ]
    );
    let obs = env
        .reset(
            DayChoice::Named(s.test_day()),
            &mut StdRng::seed_from_u64(0),
        )
        .to_vec();
    let tail = &obs[obs.len() - 4..];
    // SOC 0.5 at 00:00: 0.4 · 0.95 · 2 MWh over 56 dear steps of 0.25 h, / 0.5 MW; the
    // room 0.4 · 2 / 0.95 MWh over the 32 cheap steps before 08:00, / 0.5 MW.
    let discharge = 0.4 * 0.95 * 2.0 / (56.0 * 0.25) / 0.5;
    let charge = 0.4 * 2.0 / 0.95 / (32.0 * 0.25) / 0.5;
    for k in 0..2 {
        assert!(close(tail[2 * k], discharge, 1e-12), "{tail:?}");
        assert!(close(tail[2 * k + 1], charge, 1e-12), "{tail:?}");
    }
    // At 12:00, idle all morning: 40 dear steps left; the next cheap run is 22:00–24:00.
    let mut idle = [0.0; 8];
    idle[0] = -1.0;
    idle[1] = -1.0;
    while env.step_index() < 48 {
        env.step(&idle);
    }
    let soc = env.soc_frac()[0];
    let obs = env.observation().to_vec();
    let tail = &obs[obs.len() - 4..];
    assert!(close(
        tail[0],
        (soc - 0.1) * 0.95 * 2.0 / (40.0 * 0.25) / 0.5,
        1e-12
    ));
    assert!(close(
        tail[1],
        (0.9 - soc) * 2.0 / 0.95 / (8.0 * 0.25) / 0.5,
        1e-12
    ));
    // The tariff entries are the default set's, unchanged.
    let mut tariff = AdnEnv::new(s.clone(), Arc::new(NoPenalty)).unwrap();
    let a = tariff
        .reset(
            DayChoice::Named(s.test_day()),
            &mut StdRng::seed_from_u64(0),
        )
        .to_vec();
    let b = env.reset(
        DayChoice::Named(s.test_day()),
        &mut StdRng::seed_from_u64(0),
    );
    assert_eq!(a[..], b[..a.len()]);
}

/// The exogenous cost is what the net load would cost at the step's price: under the
/// idle policy the substation buys exactly the net load plus the losses.
#[test]
fn exogenous_cost_is_the_net_load_at_the_price() {
    let s = ieee33();
    let mut env = AdnEnv::new(s.clone(), Arc::new(NoPenalty)).unwrap();
    env.reset(
        DayChoice::Named(s.test_day()),
        &mut StdRng::seed_from_u64(0),
    );
    let mut idle = [0.0; 8];
    while !env.is_done() {
        IdlePolicy.act(&env, &mut idle);
        let t = env.step_index();
        let buy = env.profile().buy_price_per_kwh[t];
        let r = env.step(&idle).clone();
        assert!(
            r.p0_mw > 0.0,
            "the feeder imports at every step of this day"
        );
        // P0 and the losses come from a converged power flow: equal up to its mismatch
        // tolerance (here a fraction of a watt: well below 1e-6 k).
        let want = buy * (r.p0_mw - r.loss_mw) * s.dt_h;
        assert!(
            close(r.exogenous_cost_k, want, 1e-6),
            "step {t}: {} vs {want}",
            r.exogenous_cost_k
        );
        assert!(close(
            r.cost_k - r.exogenous_cost_k,
            buy * r.loss_mw * s.dt_h,
            1e-6
        ));
    }
}

// ---- penalties from the formula language ----

fn design(v: &str, b: &str) -> PenaltyDesign {
    PenaltyDesign {
        voltage_penalty: PenaltySpec {
            formula: v.into(),
            rationale: String::new(),
        },
        branch_penalty: PenaltySpec {
            formula: b.into(),
            rationale: String::new(),
        },
    }
}

#[test]
fn compiled_design_is_a_safety_penalty() {
    let s = ieee33();
    let d = CompiledDesign::compile(
        &design("100 * max(0, v_min - v)", "2 * max(0, s - s_max)"),
        &s.limits(),
    )
    .unwrap();
    assert!(close(
        d.voltage_sum(&[0.94, 1.0, 0.93]),
        100.0 * 0.03,
        1e-12
    ));
    assert!(close(d.branch_sum(&[6.0, 1.0]), 2.0, 1e-12));
    let mut env = AdnEnv::new(s.clone(), Arc::new(d)).unwrap();
    let (m, rows) = run_day(&mut env, &mut IdlePolicy, s.test_day()).unwrap();
    assert!(m.voltage_violations > 0);
    for r in &rows {
        assert!(
            (r.voltage_penalty > 0.0) == (r.vvr > 0.0),
            "step {}",
            r.step
        );
        assert!(close(
            r.final_reward,
            r.reward - r.voltage_penalty - r.branch_penalty,
            1e-12
        ));
    }
}

// ---- no allocation per step ----

#[test]
fn steps_do_not_allocate() {
    let before = allocations();
    let probe = std::hint::black_box(vec![1u8; 10]);
    assert!(
        allocations() > before && probe.len() == 10,
        "the counter counts"
    );
    for s in [ieee33(), ieee69()] {
        let d = CompiledDesign::compile(
            &design(
                "50 * max(0, v_min - v)^2 + 50 * max(0, v - v_max)^2",
                "max(0, s - s_max)",
            ),
            &s.limits(),
        )
        .unwrap();
        let mut env = AdnEnv::new(s.clone(), Arc::new(d)).unwrap();
        let mut rng = StdRng::seed_from_u64(5);
        let mut policy = RulePolicy::new();
        let mut a = vec![0.0; env.action_dim()];
        let sp = s.devices.zero_setpoints();
        for _ in 0..2 {
            env.reset(DayChoice::Training, &mut rng);
            policy.act(&env, &mut a); // sizes the policy's buffer
            let before = allocations();
            while !env.is_done() {
                policy.act(&env, &mut a);
                env.step(&a);
                env.step_setpoints(&sp);
            }
            assert_eq!(
                allocations() - before,
                0,
                "{}: allocations during a day",
                s.name
            );
        }
        let before = allocations();
        env.reset(DayChoice::Training, &mut rng);
        assert_eq!(
            allocations() - before,
            0,
            "{}: allocations in reset",
            s.name
        );
    }
}

// ---- power-flow failure ----

const TINY_CASE: &str = "function mpc = tiny
mpc.version = '2';
mpc.baseMVA = 10;
mpc.bus = [
	1	3	0	0	0	0	1	1	0	12.66	1	1.1	0.9;
	2	1	0	0	0	0	1	1	0	12.66	1	1.1	0.9;
	3	1	60	30	0	0	1	1	0	12.66	1	1.1	0.9;
];
mpc.gen = [
	1	0	0	10	-10	1	100	1	10	0	0	0	0	0	0	0	0	0	0	0	0;
];
mpc.branch = [
	1	2	0.3	0.3	0	0	0	0	0	0	1	-360	360;
	2	3	0.3	0.3	0	0	0	0	0	0	1	-360	360;
];
";

fn tiny_scenario_json(profile: &Path) -> String {
    format!(
        r#"{{
  "name": "tiny", "case_file": "tiny.m",
  "v_min_pu": 0.95, "v_max_pu": 1.05, "s_max_mva": 5.0, "dt_h": 0.25, "steps": 96,
  "profiles": {{"file": "{}", "load_column": "mv_urban_pload", "scaling": "annual_max", "clock": "eu_summer_time"}},
  "tariff": {{"buy": [{{"from": "00:00", "to": "24:00", "price_per_kwh": 0.5}}], "sell_fraction_of_buy": 0.5}},
  "test_day": "2016-02-04",
  "validation_days": {{"list": ["2016-03-01"]}},
  "training_noise": {{"sigma": 0.03, "clip_min": 0.91, "clip_max": 1.09}},
  "dgs": [{{"bus": 2, "p_min_mw": 0.0, "p_max_mw": 0.8, "q_min_mvar": -0.4, "q_max_mvar": 0.6, "ramp_mw_per_step": 0.2, "p_initial_mw": 0.0, "cost_per_kwh": 0.55}}],
  "pvs": [{{"bus": 3, "s_max_mva": 1.0, "profile_column": "PV3"}}],
  "batteries": [{{"bus": 3, "p_min_mw": -0.5, "p_max_mw": 0.5, "energy_mwh": 2.0, "soc_min_frac": 0.1, "soc_max_frac": 0.9, "soc_initial_frac": 0.5, "efficiency": 0.95, "cost_charge_per_kwh": 0.02, "cost_discharge_per_kwh": 0.02}}]
}}"#,
        profile.display()
    )
}

fn write_scenario(dir: &Path, json: &str) {
    std::fs::write(dir.join("tiny.m"), TINY_CASE).unwrap();
    std::fs::write(dir.join("scenario.json"), json).unwrap();
}

fn profile_path() -> PathBuf {
    root().join("cases/profiles/simbench-mv-profiles-2016.csv")
}

#[test]
fn power_flow_failure_terminates_with_the_documented_penalty() {
    let dir = tempfile::tempdir().unwrap();
    write_scenario(dir.path(), &tiny_scenario_json(&profile_path()));
    let s = Arc::new(Scenario::load(dir.path()).unwrap());
    let mut env = AdnEnv::new(s.clone(), Arc::new(NoPenalty)).unwrap();
    assert_eq!(env.action_dim(), 4);
    let obs = env
        .reset(
            DayChoice::Named(s.test_day()),
            &mut StdRng::seed_from_u64(0),
        )
        .to_vec();
    assert!(obs.iter().all(|x| x.is_finite()));
    let r = env.step(&[0.0; 4]).clone();
    assert!(r.pf_failed && r.terminated && !r.truncated);
    assert_eq!(r.step, 0);
    assert!(r.final_reward.is_finite() && r.cost_k.is_finite());
    assert!(close(r.final_reward, r.reward - 10.0 * 96.0, 1e-9));
    assert!(env.observation().iter().all(|x| x.is_finite()));
    assert!(env.is_done());
    // A step after the end is a no-op.
    let again = env.step(&[1.0; 4]);
    assert_eq!(again.step, 0);
    let m = env.day_metrics();
    assert_eq!((m.pf_failures, m.steps), (1, 1));
    assert!(serde_json::to_string(&m).is_ok());
}

// ---- bad scenario files ----

fn load_error(edit: impl Fn(String) -> String) -> String {
    let dir = tempfile::tempdir().unwrap();
    write_scenario(dir.path(), &edit(tiny_scenario_json(&profile_path())));
    match Scenario::load(dir.path()) {
        Ok(_) => panic!("the edited scenario loaded"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_scenario_files_name_the_field() {
    // (what, replace this, by this, the error must contain all of these)
    let cases: [(&str, &str, &str, &[&str]); 15] = [
        (
            "unknown bus",
            r#""dgs": [{"bus": 2"#,
            r#""dgs": [{"bus": 99"#,
            &["`dgs[0].bus`", "bus 99", "buses 1–3"],
        ),
        (
            "slack bus",
            r#""pvs": [{"bus": 3"#,
            r#""pvs": [{"bus": 1"#,
            &["`pvs[0].bus`", "slack"],
        ),
        (
            "negative rating",
            r#""energy_mwh": 2.0"#,
            r#""energy_mwh": -2.0"#,
            &["`batteries[0].energy_mwh`"],
        ),
        (
            "out of order",
            r#""p_max_mw": 0.8"#,
            r#""p_max_mw": -0.1"#,
            &["`dgs[0].p_max_mw`", "in order"],
        ),
        (
            "soc order",
            r#""soc_max_frac": 0.9"#,
            r#""soc_max_frac": 0.05"#,
            &["`batteries[0].soc_max_frac`"],
        ),
        (
            "missing column",
            r#""profile_column": "PV3""#,
            r#""profile_column": "PV9""#,
            &["`pvs[0].profile_column`", "PV9"],
        ),
        (
            "load column",
            "mv_urban_pload",
            "mv_city_pload",
            &["`profiles.load_column`"],
        ),
        (
            "test day",
            "2016-02-04",
            "2015-02-04",
            &["`test_day`", "not in the profile data"],
        ),
        ("bad date", "2016-02-04", "2016-02-30", &["`test_day`"]),
        (
            "validation day",
            "2016-03-01",
            "2016-02-04",
            &["`validation_days.list[0]`"],
        ),
        (
            "unknown field",
            r#""cost_per_kwh""#,
            r#""cost_per_kWh""#,
            &["cost_per_kWh", "line"],
        ),
        ("missing field", r#""s_max_mva": 5.0,"#, "", &["s_max_mva"]),
        ("steps", r#""steps": 96"#, r#""steps": 95"#, &["`steps`"]),
        (
            "tariff",
            r#""to": "24:00""#,
            r#""to": "23:00""#,
            &["`tariff.buy`", "23:00"],
        ),
        (
            "noise",
            r#""clip_min": 0.91"#,
            r#""clip_min": 1.2"#,
            &["`training_noise.clip_min`"],
        ),
    ];
    for (what, from, to, needles) in cases {
        let e = load_error(|s| {
            assert!(s.contains(from), "{what}: the fixture lacks {from}");
            s.replace(from, to)
        });
        eprintln!("{what}: {e}");
        assert!(e.contains("scenario.json"), "{what}: {e}");
        for n in needles {
            assert!(e.contains(n), "{what}: `{n}` not in: {e}");
        }
    }
}

#[test]
fn malformed_profile_names_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(profile_path()).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines[5000] = "2016-02-22T01:45,0.1,0.1";
    let bad = dir.path().join("p.csv");
    std::fs::write(&bad, lines.join("\n")).unwrap();
    write_scenario(dir.path(), &tiny_scenario_json(&bad));
    let e = Scenario::load(dir.path()).unwrap_err().to_string();
    assert!(
        e.contains("p.csv") && e.contains("line 5001") && e.contains("3 fields"),
        "{e}"
    );
}

// ---- the command line ----

#[test]
fn simulate_cli_json_and_csv() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("trace.csv");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rl2"))
        .args(["simulate", "--case"])
        .arg(root().join("cases/ieee33"))
        .args([
            "--day",
            "2016-02-04",
            "--policy",
            "constant:0",
            "--json",
            "--csv",
        ])
        .arg(&csv)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for k in [
        "cost_k",
        "vvr_mean",
        "bvr_mean",
        "voltage_violations",
        "branch_violations",
        "min_vm_pu",
        "max_vm_pu",
        "day",
        "policy",
    ] {
        assert!(v.get(k).is_some(), "missing {k} in {v}");
    }
    assert_eq!(v["day"], "2016-02-04");
    assert_eq!(v["policy"], "constant:0");
    let trace = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = trace.lines().collect();
    assert_eq!(lines.len(), 97);
    assert!(lines[0].starts_with("step,time,dg1_p_mw_bus18,dg2_p_mw_bus33,"));
    assert!(lines[0].contains("p0_mw") && lines[0].contains("bess2_soc_frac_bus24"));
    assert_eq!(lines[1].split(',').count(), lines[0].split(',').count());
    // constant:0 → DG P at mid-range 0.4 MW once ramped; first step ramps to 0.2.
    assert!(lines[1].starts_with("0,00:00,0.2,0.2,"));

    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_rl2"))
        .args(["simulate", "--case"])
        .arg(root().join("cases/ieee33"))
        .args(["--policy", "greedy"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("unknown policy"));
}
