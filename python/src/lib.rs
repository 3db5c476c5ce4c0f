//! `rl2._rl2`: the engine's environment behind a Python interface. The gymnasium classes
//! in `rl2/__init__.py` wrap these; everything with physics in it (mapping, power flow,
//! cost, penalties, metrics, the reference policies, the shield) is the engine's, called
//! as `rl2 simulate` and `rl2 train` call it.
//!
//! Conversions happen only at this boundary: actions come in as float64 arrays (any
//! other dtype is converted by the Python side) and are checked for shape and NaN here;
//! observations go out as float32 (what neural-network libraries take), the step's
//! figures as Python floats (f64, exact). Engine errors become `ValueError` with the
//! engine's message; a design that fails verification raises `PenaltyVerificationError`
//! (a `ValueError`) whose message is the verification report.
//!
//! [`VecEngine`] steps n copies in one call: the copies share one scenario and one compiled
//! design, the actions come in as one `(n, action_dim)` array, and the step runs with the
//! GIL released, split over the rayon pool for larger n.

mod bundled;
mod engine;
mod vec_engine;

use engine::Engine;
use vec_engine::VecEngine;

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use numpy::ndarray::{Array1, Array2, Axis};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArrayDyn};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rand::rngs::StdRng;
use rand::SeedableRng;
use rayon::prelude::*;

use rl2::env::{
    policy_by_name, run_day, AdnEnv, Day, DayChoice, NoPenalty, ObservationSet, Policy,
    SafetyPenalty, Scenario, Shield, ShieldConfig, ShieldDecision, ShieldedPolicy, StepResult,
    StepState,
};
use rl2::mpc::{MpcConfig, MpcPolicy};
use rl2::penalty::{
    compile_verified, default_design, extract_design, read_design_file, PenaltyDesign,
    RejectedDesign,
};

pyo3::create_exception!(
    _rl2,
    PenaltyVerificationError,
    PyValueError,
    "A penalty design failed the verification of `rl2 penalty check`; the message is its report."
);

/// Any engine error as a `ValueError` with the engine's message.
fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn load_scenario(case: &Path) -> PyResult<Arc<Scenario>> {
    Scenario::load(case).map(Arc::new).map_err(value_error)
}

fn observation_set(name: &str) -> PyResult<ObservationSet> {
    ObservationSet::ALL
        .into_iter()
        .find(|s| s.name() == name)
        .ok_or_else(|| {
            value_error(format!(
                "unknown observation set `{name}`: use \"tariff\" (rl2's default), \"calendar\" or \"paper\""
            ))
        })
}

/// The penalty of eq. (24): rl2's default L2 design unless a design is given (as JSON
/// text, or a design file as `rl2 train --penalty` takes it), verified on the scenario's
/// limits exactly as `rl2 penalty check --case` verifies it.
fn penalty_for(
    scenario: &Scenario,
    design_json: Option<&str>,
    design_file: Option<PathBuf>,
) -> PyResult<Arc<dyn SafetyPenalty>> {
    let design = design_from(design_json, design_file)?;
    match compile_verified(&design, &scenario.limits()) {
        Ok(c) => Ok(Arc::new(c)),
        Err(RejectedDesign::Failed(report)) => Err(PenaltyVerificationError::new_err(format!(
            "the penalty design failed verification on the limits of {}:\n{report}",
            scenario.name
        ))),
        Err(e @ RejectedDesign::Compile(_)) => Err(value_error(e)),
    }
}

/// A design from JSON text, else from a design file, else rl2's default.
fn design_from(json: Option<&str>, file: Option<PathBuf>) -> PyResult<PenaltyDesign> {
    match (json, file) {
        (Some(text), _) => extract_design(text).map_err(value_error),
        (None, Some(path)) => read_design_file(&path).map_err(value_error),
        (None, None) => Ok(default_design()),
    }
}

fn parse_day(scenario: &Scenario, day: Option<&str>) -> PyResult<Option<Day>> {
    day.map(|d| scenario.day(d).map_err(value_error))
        .transpose()
}

/// Checks an action's length and values (NaN or ±inf is rejected: the engine would clip
/// an infinity but carry a NaN into the power flow).
fn check_action(a: &[f64], dim: usize, what: &str) -> PyResult<()> {
    if a.len() != dim {
        return Err(value_error(format!(
            "{what} must have {dim} entries (the action space's shape ({dim},)), got {}",
            a.len()
        )));
    }
    if let Some(k) = a.iter().position(|x| !x.is_finite()) {
        return Err(value_error(format!(
            "{what}[{k}] is {}: actions must be finite numbers in [-1, 1]",
            a[k]
        )));
    }
    Ok(())
}

/// The shield in front of one environment, and its last decision.
struct Guard {
    shield: Shield,
    last: Option<ShieldDecision>,
}

impl Guard {
    fn new(scenario: &Arc<Scenario>, on: bool) -> PyResult<Option<Guard>> {
        if !on {
            return Ok(None);
        }
        let shield =
            Shield::new(Arc::clone(scenario), ShieldConfig::default()).map_err(value_error)?;
        Ok(Some(Guard { shield, last: None }))
    }

    /// Corrects `action` in place from the environment's state before the step (as
    /// `ShieldedPolicy` does).
    fn apply(&mut self, env: &AdnEnv, action: &mut [f64]) {
        self.last = Some(self.shield.apply(&StepState::of(env), action));
    }
}

/// One environment copy with its generator, the day it runs (None: training days) and
/// its action buffer.
struct Slot {
    env: AdnEnv,
    rng: StdRng,
    day: Option<Day>,
    action: Vec<f64>,
    guard: Option<Guard>,
}

impl Slot {
    fn reset(&mut self, seed: Option<u64>, day: Option<Day>) {
        if let Some(s) = seed {
            self.rng = StdRng::seed_from_u64(s);
        }
        let choice = match day.or(self.day) {
            Some(d) => DayChoice::Named(d),
            None => DayChoice::Training,
        };
        self.env.reset(choice, &mut self.rng);
        if let Some(g) = &mut self.guard {
            g.last = None;
        }
    }

    /// The step with `self.action` (checked), through the shield if there is one.
    fn step(&mut self) -> &StepResult {
        if let Some(g) = &mut self.guard {
            if !self.env.is_done() {
                g.apply(&self.env, &mut self.action);
            }
        }
        self.env.step(&self.action)
    }
}

fn write_obs(obs: &[f64], out: &mut [f32]) {
    for (o, &x) in out.iter_mut().zip(obs) {
        *o = x as f32;
    }
}

fn obs_array<'py>(py: Python<'py>, obs: &[f64]) -> Bound<'py, PyArray1<f32>> {
    let mut v = vec![0.0f32; obs.len()];
    write_obs(obs, &mut v);
    Array1::from_vec(v).into_pyarray(py)
}

/// The step's figures for `info` (keys documented on `rl2.AdnEnv.step`).
fn info_dict<'py>(
    py: Python<'py>,
    r: &StepResult,
    guard: Option<&Guard>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("step", r.step)?;
    d.set_item("cost_k", r.cost_k)?;
    d.set_item("reward", r.reward)?;
    d.set_item("voltage_penalty", r.voltage_penalty)?;
    d.set_item("branch_penalty", r.branch_penalty)?;
    d.set_item("vvr", r.vvr)?;
    d.set_item("bvr", r.bvr)?;
    d.set_item("voltage_violations", r.voltage_violations)?;
    d.set_item("branch_violations", r.branch_violations)?;
    d.set_item("pf_failed", r.pf_failed)?;
    d.set_item("min_vm_pu", r.min_vm_pu)?;
    d.set_item("max_vm_pu", r.max_vm_pu)?;
    d.set_item("p0_mw", r.p0_mw)?;
    d.set_item("loss_mw", r.loss_mw)?;
    d.set_item("exogenous_cost_k", r.exogenous_cost_k)?;
    if let Some(dec) = guard.and_then(|g| g.last.as_ref()) {
        d.set_item("shield_intervened", dec.intervened)?;
        d.set_item("shield_safe", dec.safe)?;
        d.set_item("shield_action_distance", dec.action_distance)?;
        d.set_item("shield_cost_change_k", dec.cost_change_k)?;
    }
    Ok(d)
}

/// Builds `n` environment copies of one scenario and one design.
fn slots(
    case: PathBuf,
    n: usize,
    penalty_json: Option<&str>,
    penalty_file: Option<PathBuf>,
    observation: &str,
    day: Option<&str>,
    shield: bool,
) -> PyResult<Vec<Slot>> {
    let scenario = load_scenario(&case)?;
    let set = observation_set(observation)?;
    let day = parse_day(&scenario, day)?;
    let penalty = penalty_for(&scenario, penalty_json, penalty_file)?;
    (0..n)
        .map(|k| {
            let env = AdnEnv::with_observation(Arc::clone(&scenario), Arc::clone(&penalty), set)
                .map_err(value_error)?;
            Ok(Slot {
                action: vec![0.0; env.action_dim()],
                env,
                rng: StdRng::seed_from_u64(k as u64),
                day,
                guard: Guard::new(&scenario, shield)?,
            })
        })
        .collect()
}

/// A reference policy by name: `idle`, `rule`, `constant:X`, or `mpc:FORECAST` (the
/// rolling-horizon MPC of `rl2 simulate --policy mpc:FORECAST`).
pub(crate) fn reference_policy(
    name: &str,
    scenario: &Arc<Scenario>,
) -> PyResult<Box<dyn Policy + Send>> {
    if name.starts_with("mpc:") {
        let config = MpcConfig::parse(name, None).map_err(value_error)?;
        return Ok(Box::new(MpcPolicy::new(Arc::clone(scenario), config)));
    }
    policy_by_name(name).ok_or_else(|| {
        value_error(format!(
            "unknown policy `{name}`: use idle, rule, constant:X with X in [-1, 1], or mpc:FORECAST"
        ))
    })
}

/// One whole day under a reference policy, as `rl2 simulate --json` runs it (no penalty:
/// the figures are physical): the summary as JSON text; for `mpc:FORECAST` with the
/// controller's solve times under `mpc`.
#[pyfunction]
#[pyo3(signature = (case, day=None, policy="idle", shield=false))]
fn simulate(case: PathBuf, day: Option<&str>, policy: &str, shield: bool) -> PyResult<String> {
    let scenario = load_scenario(&case)?;
    let day = parse_day(&scenario, day)?.unwrap_or_else(|| scenario.test_day());
    let mut env = AdnEnv::new(Arc::clone(&scenario), Arc::new(NoPenalty)).map_err(value_error)?;
    if policy.starts_with("mpc:") && !shield {
        let config = MpcConfig::parse(policy, None).map_err(value_error)?;
        let mut mpc = MpcPolicy::new(Arc::clone(&scenario), config);
        let (m, _) = run_day(&mut env, &mut mpc, day).map_err(value_error)?;
        let mut v = m
            .summary_json(&scenario.name, policy)
            .map_err(value_error)?;
        if let Some(obj) = v.as_object_mut() {
            let summary = serde_json::to_value(mpc.summary()).map_err(value_error)?;
            obj.insert("mpc".into(), summary);
        }
        return Ok(v.to_string());
    }
    let inner = reference_policy(policy, &scenario)?;
    let (metrics, summary) = if shield {
        let sh =
            Shield::new(Arc::clone(&scenario), ShieldConfig::default()).map_err(value_error)?;
        let mut p = ShieldedPolicy::new(inner, sh);
        let (m, _) = run_day(&mut env, &mut p, day).map_err(value_error)?;
        (m, Some(p.summary()))
    } else {
        let mut p = inner;
        let (m, _) = run_day(&mut env, p.as_mut(), day).map_err(value_error)?;
        (m, None)
    };
    let label = format!("{policy}{}", if shield { "+shield" } else { "" });
    let mut v = metrics
        .summary_json(&scenario.name, &label)
        .map_err(value_error)?;
    if let (Some(obj), Some(s)) = (v.as_object_mut(), summary) {
        obj.insert(
            "shield".into(),
            serde_json::to_value(s).map_err(value_error)?,
        );
    }
    Ok(v.to_string())
}

/// The verification report of a design on a scenario's limits (the text of
/// `rl2 penalty check --case`) and whether it passed.
#[pyfunction]
#[pyo3(signature = (case, penalty_json=None, penalty_file=None))]
fn check_penalty(
    case: PathBuf,
    penalty_json: Option<&str>,
    penalty_file: Option<PathBuf>,
) -> PyResult<(bool, String)> {
    let scenario = load_scenario(&case)?;
    let design = design_from(penalty_json, penalty_file)?;
    let report = rl2::penalty::verify(&design, &scenario.limits());
    Ok((report.passed, report.to_string()))
}

#[pymodule]
fn _rl2(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Engine>()?;
    m.add_class::<VecEngine>()?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(check_penalty, m)?)?;
    m.add_function(wrap_pyfunction!(bundled::unpack_bundled_cases, m)?)?;
    m.add(
        "PenaltyVerificationError",
        m.py().get_type::<PenaltyVerificationError>(),
    )?;
    m.add("VERSION", rl2::VERSION)?;
    // Where the repository's cases/ was when this extension was built (the case lookup
    // of rl2/__init__.py tries it before the cases bundled in the extension).
    m.add(
        "SOURCE_CASES",
        concat!(env!("CARGO_MANIFEST_DIR"), "/../cases"),
    )?;
    Ok(())
}
