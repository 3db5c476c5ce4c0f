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
                "unknown observation set `{name}`: use \"tariff\" (rl2's default) or \"paper\""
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

/// One environment (wrapped by `rl2.AdnEnv`).
#[pyclass(module = "rl2._rl2")]
struct Engine {
    slot: Slot,
    /// The reference policies by name, created on first use.
    policies: Vec<(String, Mutex<Box<dyn Policy + Send>>)>,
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

#[pymethods]
impl Engine {
    #[new]
    #[pyo3(signature = (case, penalty_json=None, penalty_file=None, observation="tariff", day=None, shield=false))]
    fn new(
        case: PathBuf,
        penalty_json: Option<&str>,
        penalty_file: Option<PathBuf>,
        observation: &str,
        day: Option<&str>,
        shield: bool,
    ) -> PyResult<Engine> {
        let slot = slots(
            case,
            1,
            penalty_json,
            penalty_file,
            observation,
            day,
            shield,
        )?
        .pop()
        .ok_or_else(|| value_error("no environment"))?;
        Ok(Engine {
            slot,
            policies: Vec::new(),
        })
    }

    /// Starts an episode: on `day` if given, else on the day fixed at construction, else
    /// on a training day drawn with the scenario's noise from the generator (reseeded
    /// with `seed` if given).
    #[pyo3(signature = (seed=None, day=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
        day: Option<&str>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let day = parse_day(self.slot.env.scenario(), day)?;
        self.slot.reset(seed, day);
        Ok(obs_array(py, self.slot.env.observation()))
    }

    /// One step: `(obs, r', terminated, truncated, info)`.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArrayDyn<'py, f64>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f64,
        bool,
        bool,
        Bound<'py, PyDict>,
    )> {
        let dim = self.slot.action.len();
        let view = action.as_array();
        if view.shape() != [dim] {
            return Err(value_error(format!(
                "action must have shape ({dim},), got {:?}",
                view.shape()
            )));
        }
        for (x, &y) in self.slot.action.iter_mut().zip(view.iter()) {
            *x = y;
        }
        check_action(&self.slot.action, dim, "action")?;
        self.slot.step();
        let r = self.slot.env.last_result();
        let (reward, term, trunc) = (r.final_reward, r.terminated, r.truncated);
        let info = info_dict(py, r, self.slot.guard.as_ref())?;
        Ok((
            obs_array(py, self.slot.env.observation()),
            reward,
            term,
            trunc,
            info,
        ))
    }

    /// The action the reference policy `name` (`idle`, `rule`, `constant:X`) takes in the
    /// current state.
    fn policy_action<'py>(
        &mut self,
        py: Python<'py>,
        name: &str,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let k = match self.policies.iter().position(|(n, _)| n == name) {
            Some(k) => k,
            None => {
                let p = policy_by_name(name).ok_or_else(|| {
                    value_error(format!(
                        "unknown policy `{name}`: use idle, rule or constant:X with X in [-1, 1]"
                    ))
                })?;
                self.policies.push((name.to_string(), Mutex::new(p)));
                self.policies.len() - 1
            }
        };
        let mut a = vec![0.0; self.slot.env.action_dim()];
        let mut policy = self.policies[k].1.lock().map_err(value_error)?;
        policy.act(&self.slot.env, &mut a);
        Ok(Array1::from_vec(a).into_pyarray(py))
    }

    /// The summary of the episode so far (the keys of `rl2 simulate --json`).
    fn day_summary(&self, policy: &str) -> PyResult<String> {
        let env = &self.slot.env;
        let v = env
            .day_metrics()
            .summary_json(&env.scenario().name, policy)
            .map_err(value_error)?;
        Ok(v.to_string())
    }

    #[getter]
    fn observation_names(&self) -> Vec<String> {
        self.slot.env.observation_names()
    }

    #[getter]
    fn action_dim(&self) -> usize {
        self.slot.env.action_dim()
    }

    #[getter]
    fn observation_dim(&self) -> usize {
        self.slot.env.observation_dim()
    }

    #[getter]
    fn steps(&self) -> usize {
        self.slot.env.scenario().steps
    }

    #[getter]
    fn scenario_name(&self) -> String {
        self.slot.env.scenario().name.clone()
    }

    #[getter]
    fn test_day(&self) -> String {
        self.slot.env.scenario().test_day().to_string()
    }

    #[getter]
    fn validation_days(&self) -> Vec<String> {
        let s = self.slot.env.scenario();
        s.validation_days().iter().map(Day::to_string).collect()
    }

    /// The day of the current episode.
    #[getter]
    fn day(&self) -> String {
        self.slot.env.day().to_string()
    }
}

/// What one copy's step returns to the batch.
#[derive(Clone, Copy, Default)]
struct Out {
    reward: f64,
    terminated: bool,
    truncated: bool,
    cost_k: f64,
    voltage_penalty: f64,
    branch_penalty: f64,
    vvr: f64,
    bvr: f64,
    pf_failed: bool,
}

impl Out {
    fn of(r: &StepResult) -> Out {
        Out {
            reward: r.final_reward,
            terminated: r.terminated,
            truncated: r.truncated,
            cost_k: r.cost_k,
            voltage_penalty: r.voltage_penalty,
            branch_penalty: r.branch_penalty,
            vvr: r.vvr,
            bvr: r.bvr,
            pf_failed: r.pf_failed,
        }
    }
}

/// Below this many copies a batch steps on the calling thread (the pool's hand-off costs
/// more than it saves on a few 5 µs steps).
const PARALLEL_FROM: usize = 16;

/// n environment copies stepped in one call (wrapped by `rl2.AdnVecEnv`). A copy whose
/// episode ended at the previous call is reset at this call instead of stepped
/// (gymnasium's next-step autoreset): its row holds the first observation of the new
/// episode, reward 0 and both flags false.
#[pyclass(module = "rl2._rl2")]
struct VecEngine {
    slots: Vec<Slot>,
    ended: Vec<bool>,
    outs: Vec<Out>,
    obs: Vec<f32>,
}

impl VecEngine {
    fn obs_dim(&self) -> usize {
        self.slots.first().map_or(0, |s| s.env.observation_dim())
    }

    fn obs_batch<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let shape = (self.slots.len(), self.obs_dim());
        let a = Array2::from_shape_vec(shape, self.obs.clone()).map_err(value_error)?;
        Ok(a.into_pyarray(py))
    }
}

#[pymethods]
impl VecEngine {
    #[new]
    #[pyo3(signature = (case, n, penalty_json=None, penalty_file=None, observation="tariff", day=None, shield=false))]
    fn new(
        case: PathBuf,
        n: usize,
        penalty_json: Option<&str>,
        penalty_file: Option<PathBuf>,
        observation: &str,
        day: Option<&str>,
        shield: bool,
    ) -> PyResult<VecEngine> {
        if n == 0 {
            return Err(value_error("n must be at least 1"));
        }
        let slots = slots(
            case,
            n,
            penalty_json,
            penalty_file,
            observation,
            day,
            shield,
        )?;
        let d = slots[0].env.observation_dim();
        Ok(VecEngine {
            ended: vec![false; n],
            outs: vec![Out::default(); n],
            obs: vec![0.0; n * d],
            slots,
        })
    }

    /// Resets every copy; copy k is reseeded with `seeds[k]` when seeds are given.
    #[pyo3(signature = (seeds=None, day=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Option<Vec<u64>>,
        day: Option<&str>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let n = self.slots.len();
        if let Some(s) = &seeds {
            if s.len() != n {
                return Err(value_error(format!(
                    "seeds must have one entry per environment ({n}), got {}",
                    s.len()
                )));
            }
        }
        let day = parse_day(self.slots[0].env.scenario(), day)?;
        let d = self.obs_dim();
        for (k, slot) in self.slots.iter_mut().enumerate() {
            slot.reset(seeds.as_ref().map(|s| s[k]), day);
            write_obs(slot.env.observation(), &mut self.obs[k * d..(k + 1) * d]);
        }
        self.ended.fill(false);
        self.obs_batch(py)
    }

    /// One step of every copy with `actions` of shape `(n, action_dim)`:
    /// `(obs, r', terminated, truncated, info)` with `info` a dict of arrays.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArrayDyn<'py, f64>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyDict>,
    )> {
        let n = self.slots.len();
        let a_dim = self.slots[0].action.len();
        let view = actions.as_array();
        let shape = view.shape();
        if shape != [n, a_dim] {
            return Err(value_error(format!(
                "actions must have shape ({n}, {a_dim}), got {shape:?}"
            )));
        }
        for (k, slot) in self.slots.iter_mut().enumerate() {
            let row = view.index_axis(Axis(0), k);
            for (x, &y) in slot.action.iter_mut().zip(row.iter()) {
                *x = y;
            }
            check_action(&slot.action, a_dim, &format!("actions[{k}]"))?;
        }
        let d = self.obs_dim();
        let (slots, ended, outs, obs) = (
            &mut self.slots,
            &mut self.ended,
            &mut self.outs,
            &mut self.obs,
        );
        let one =
            |((slot, ended), (out, obs)): ((&mut Slot, &mut bool), (&mut Out, &mut [f32]))| {
                if *ended {
                    slot.reset(None, None);
                    *out = Out::default();
                    *ended = false;
                } else {
                    *out = Out::of(slot.step());
                    *ended = out.terminated || out.truncated;
                }
                write_obs(slot.env.observation(), obs);
            };
        py.detach(|| {
            if n >= PARALLEL_FROM {
                slots
                    .par_iter_mut()
                    .zip(ended.par_iter_mut())
                    .zip(outs.par_iter_mut().zip(obs.par_chunks_mut(d)))
                    .for_each(one);
            } else {
                slots
                    .iter_mut()
                    .zip(ended.iter_mut())
                    .zip(outs.iter_mut().zip(obs.chunks_mut(d)))
                    .for_each(one);
            }
        });
        let col = |f: fn(&Out) -> f64| -> Bound<'py, PyArray1<f64>> {
            Array1::from_iter(self.outs.iter().map(f)).into_pyarray(py)
        };
        let flag = |f: fn(&Out) -> bool| -> Bound<'py, PyArray1<bool>> {
            Array1::from_iter(self.outs.iter().map(f)).into_pyarray(py)
        };
        let info = PyDict::new(py);
        info.set_item("cost_k", col(|o| o.cost_k))?;
        info.set_item("voltage_penalty", col(|o| o.voltage_penalty))?;
        info.set_item("branch_penalty", col(|o| o.branch_penalty))?;
        info.set_item("vvr", col(|o| o.vvr))?;
        info.set_item("bvr", col(|o| o.bvr))?;
        info.set_item("pf_failed", flag(|o| o.pf_failed))?;
        Ok((
            self.obs_batch(py)?,
            col(|o| o.reward),
            flag(|o| o.terminated),
            flag(|o| o.truncated),
            info,
        ))
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.slots.len()
    }

    #[getter]
    fn action_dim(&self) -> usize {
        self.slots[0].action.len()
    }

    #[getter]
    fn observation_dim(&self) -> usize {
        self.obs_dim()
    }

    #[getter]
    fn observation_names(&self) -> Vec<String> {
        self.slots[0].env.observation_names()
    }
}

/// One whole day under a reference policy, as `rl2 simulate --json` runs it (no penalty:
/// the figures are physical): the summary as JSON text.
#[pyfunction]
#[pyo3(signature = (case, day=None, policy="idle", shield=false))]
fn simulate(case: PathBuf, day: Option<&str>, policy: &str, shield: bool) -> PyResult<String> {
    let scenario = load_scenario(&case)?;
    let day = parse_day(&scenario, day)?.unwrap_or_else(|| scenario.test_day());
    let inner = policy_by_name(policy).ok_or_else(|| {
        value_error(format!(
            "unknown policy `{policy}`: use idle, rule or constant:X with X in [-1, 1]"
        ))
    })?;
    let mut env = AdnEnv::new(Arc::clone(&scenario), Arc::new(NoPenalty)).map_err(value_error)?;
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
