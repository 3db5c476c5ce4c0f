//! Demonstrations for the agent: the in-process optimum of every training day (the
//! DistFlow relaxation through Clarabel, [`crate::baseline::solve_in_process`]), or a
//! preset's other demonstrator (MPC with a persistence forecast run through the day,
//! [`crate::mpc`]), its set-points handed to `sac` as [`Demonstration`]s. This module
//! owns both ends (the optimiser and the trainer's input) so that `sac` never imports
//! `baseline` or `mpc`.
//!
//! The optimum of a day uses that day's whole profile: a demonstration is perfect
//! foresight. MPC's uses only what the agent observes (its action at a step is a
//! function of the agent's observation), at 12–14 s a day on ieee33 with 8 fine
//! steps. The agent that learns from either still acts from its observation alone; a
//! preset with demonstrations says so in its name and doc.
//!
//! Each day is cached as `<cache>/<date>.json` with a fingerprint of the model's input
//! (the scenario's network, devices, tariff and that day's profile), so a cache made
//! for another scenario, or before a scenario file changed, is solved again rather than
//! read. Days whose relaxation is not exact, or that fail, are left out (and counted).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::baseline::{self, DayData};
use crate::env::{Day, Scenario, Setpoints};
use crate::nn::fnv1a;
use crate::refine::persist::{read_json, write_json};
use crate::refine::RefineError;
use crate::sac::adn::Demonstration;
use crate::sac::FarSteps;

/// One cached day.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct CachedDay {
    rl2_version: String,
    day: String,
    /// FNV-1a of the model's input (see the module doc), hex.
    input_fingerprint: String,
    exact: bool,
    objective_k: Option<f64>,
    solve_time_s: f64,
    /// Empty where the day has no usable optimum (`finding` says why).
    setpoints: Vec<Setpoints>,
    /// What the demonstrator chose at each step where that is not what was applied
    /// (MPC driven with action noise); empty: the set-points are the labels.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    labels: Vec<Setpoints>,
    /// The steps that followed an earlier solve's plan (an MPC solving every K-th step):
    /// they drive the day but are not demonstrations. Empty: every step is one.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    planned_steps: Vec<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    finding: Option<String>,
}

/// What [`training_day_optima`] made.
#[derive(Clone, Debug)]
pub struct DemonstrationSet {
    pub demonstrations: Arc<[Demonstration]>,
    /// Days solved now (the rest came from the cache).
    pub solved: usize,
    /// Days left out: not exact or no solution, with the first reason.
    pub left_out: usize,
    pub first_left_out: Option<String>,
    /// Wall time of the whole call, s.
    pub wall_s: f64,
}

/// The model's input of `day`, with the band tightened by `margin_pu`.
fn day_data(scenario: &Scenario, day: Day, margin_pu: f64) -> Result<DayData, RefineError> {
    scenario
        .check_day(day)
        .map_err(|e| bad_day(day, e.into()))?;
    let mut data = DayData::from_scenario(scenario, day).map_err(|e| bad_day(day, e))?;
    data.v_min_pu += margin_pu;
    data.v_max_pu -= margin_pu;
    Ok(data)
}

fn fingerprint(data: &DayData) -> Result<String, RefineError> {
    let text = serde_json::to_string(data).map_err(|e| RefineError::Campaign(e.to_string()))?;
    Ok(format!("{:016x}", fnv1a(text.as_bytes())))
}

fn bad_day(day: Day, e: baseline::BaselineError) -> RefineError {
    RefineError::Campaign(format!("the optimum of training day {day}: {e}"))
}

fn solve_day(day: Day, data: DayData, input: String) -> Result<CachedDay, RefineError> {
    let model = baseline::build_from_data(data).map_err(|e| bad_day(day, e))?;
    let solved = match baseline::solve_in_process(&model) {
        Ok(s) => s,
        // A solution the checks refuse (Clarabel's tolerance above the row tolerance
        // on some day) leaves the day out; it does not stop the others.
        Err(e) => {
            return Ok(CachedDay {
                rl2_version: crate::VERSION.into(),
                day: day.to_string(),
                input_fingerprint: input,
                exact: false,
                objective_k: None,
                solve_time_s: 0.0,
                setpoints: Vec::new(),
                labels: Vec::new(),
                planned_steps: Vec::new(),
                finding: Some(e.to_string()),
            })
        }
    };
    let exactness = solved.exactness.as_ref();
    let exact = exactness.is_some_and(|x| x.exact);
    let (setpoints, objective_k, finding) = match (&solved.schedule, exact) {
        (Some(s), true) => (s.setpoints.clone(), Some(s.objective_k), None),
        (Some(s), false) => (
            Vec::new(),
            Some(s.objective_k),
            exactness.and_then(|x| x.finding.clone()),
        ),
        (None, _) => (
            Vec::new(),
            None,
            Some(format!("Clarabel ended with status {}", solved.run.status)),
        ),
    };
    Ok(CachedDay {
        rl2_version: crate::VERSION.into(),
        day: day.to_string(),
        input_fingerprint: input,
        exact,
        objective_k,
        solve_time_s: solved.run.solve_time_s,
        setpoints,
        labels: Vec::new(),
        planned_steps: Vec::new(),
        finding,
    })
}

fn margin_dir(cache_dir: &Path, margin_pu: f64) -> PathBuf {
    if margin_pu > 0.0 {
        cache_dir.join(format!("margin-{margin_pu}"))
    } else {
        cache_dir.to_path_buf()
    }
}

/// The default cache of a scenario's demonstrations: `$RL2_CACHE_DIR`, else
/// `$XDG_CACHE_HOME/rl2`, else `~/.cache/rl2`, then `demonstrations/<scenario name>`.
pub fn default_cache_dir(scenario: &Scenario) -> Option<PathBuf> {
    let env_dir = |k: &str| {
        std::env::var_os(k)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    let root = env_dir("RL2_CACHE_DIR")
        .or_else(|| env_dir("XDG_CACHE_HOME").map(|d| d.join("rl2")))
        .or_else(|| env_dir("HOME").map(|d| d.join(".cache").join("rl2")))?;
    Some(root.join("demonstrations").join(&scenario.name))
}

/// The optimum of every training day of `scenario` as demonstrations, the voltage band
/// tightened by `margin_pu`, from `cache_dir` (its subdirectory `margin-<pu>` for a
/// margin) where cached there for the same input, else solved (on rayon's pool, a day
/// per task) and cached; an error when no day has a usable optimum. A progress bar on
/// standard error when `progress`.
pub fn training_day_optima(
    scenario: &Arc<Scenario>,
    cache_dir: &Path,
    margin_pu: f64,
    progress: bool,
) -> Result<DemonstrationSet, RefineError> {
    day_optima(
        scenario,
        scenario.training_days(),
        cache_dir,
        margin_pu,
        progress,
    )
}

/// [`training_day_optima`] of the given `days` only (a test's few days, say).
pub fn day_optima(
    scenario: &Arc<Scenario>,
    days: &[Day],
    cache_dir: &Path,
    margin_pu: f64,
    progress: bool,
) -> Result<DemonstrationSet, RefineError> {
    cached_days(
        scenario,
        days,
        &margin_dir(cache_dir, margin_pu),
        margin_pu,
        ("training-day optima", "an exact optimum"),
        progress,
        solve_day,
    )
}

pub use crate::sac::MpcDemonstrator;

/// MPC (with `how.forecast`) run through each of `days` (noise-free, as named
/// days are), its set-points as demonstrations: a demonstrator with no foresight,
/// whose actions are a function of the agent's own observation. With action noise the
/// day is driven off the MPC's path and each step labelled with the MPC's choice there.
/// Solving every K-th step only (`replan_every`), the steps in between follow the plan
/// and are not demonstrations: every label is a solve's own choice, at a K-th of the
/// solves. The solves are staggered by day (day n since 1970 solves at the steps
/// ≡ n mod K, and at step 0), so that the days together label every step of the day:
/// solved at the same steps every day (the first quarter of each hour at K = 4), the
/// clone never saw the other quarters and cost 0.26 k a day more on ieee33's validation
/// days; staggered, still 0.15 k more than taught at every step (results/study,
/// `demo15`). Cached in `cache_dir/mpc-<forecast>[-fine<N>][-noise<σ>][-staggered<K>]`
/// like the optima (`-far<H>h` with the far horizon in blocks of H hours, `-refine<R>`
/// with at most R rounds of Clarabel's iterative refinement instead of its 10).
pub fn day_mpc_runs(
    scenario: &Arc<Scenario>,
    days: &[Day],
    cache_dir: &Path,
    how: MpcDemonstrator,
    progress: bool,
) -> Result<DemonstrationSet, RefineError> {
    let mut name = format!("mpc-{}", how.forecast);
    if let Some(n) = how.fine_steps {
        name.push_str(&format!("-fine{n}"));
    }
    if how.action_noise > 0.0 {
        name.push_str(&format!("-noise{}", how.action_noise));
    }
    if how.replan_every > 1 {
        name.push_str(&format!("-staggered{}", how.replan_every));
    }
    if how.far_block_hours > 1 {
        name.push_str(&format!("-far{}h", how.far_block_hours));
    }
    if how.kkt_refinement_rounds != crate::baseline::CLARABEL_REFINEMENT_ROUNDS {
        name.push_str(&format!("-refine{}", how.kkt_refinement_rounds));
    }
    if how.far_model == FarSteps::Balance {
        name.push_str("-farbalance");
    }
    let dir = cache_dir.join(name);
    let run = |day: Day, _data: DayData, input: String| mpc_day(scenario, day, how, input);
    cached_days(
        scenario,
        days,
        &dir,
        0.0,
        ("training-day MPC runs", "an MPC run"),
        progress,
        run,
    )
}

/// The controller's far model for a preset's choice of it.
fn far_model(choice: FarSteps) -> crate::mpc::FarModel {
    match choice {
        FarSteps::Network => crate::mpc::FarModel::Network,
        FarSteps::Balance => crate::mpc::FarModel::Balance,
    }
}

/// The controller `how` runs on `day` (its replanning offset is the day's, see
/// [`day_mpc_runs`]): the teacher of an MPC demonstrator, to run it on a day of one's
/// own.
pub fn teacher_config(
    how: MpcDemonstrator,
    day: Day,
) -> Result<crate::mpc::MpcConfig, crate::mpc::MpcError> {
    let every = how.replan_every.max(1);
    let offset = day.days_since(Day::EPOCH).rem_euclid(every as i64) as usize;
    crate::mpc::MpcConfig::parse_with(how.forecast, None, how.fine_steps)
        .and_then(|c| c.replanning_every(every))
        .and_then(|c| c.replanning_from(offset))
        .and_then(|c| c.merging_far_hours(how.far_block_hours.max(1)))
        .and_then(|c| c.modelling_far(far_model(how.far_model)))
        .map(|c| c.refining_kkt(how.kkt_refinement_rounds))
}

fn mpc_day(
    scenario: &Arc<Scenario>,
    day: Day,
    how: MpcDemonstrator,
    input: String,
) -> Result<CachedDay, RefineError> {
    use crate::env::{AdnEnv, DayChoice, NoPenalty, Policy};
    use crate::mpc::MpcPolicy;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    let started = std::time::Instant::now();
    let campaign = |e: String| RefineError::Campaign(format!("MPC on training day {day}: {e}"));
    let config = teacher_config(how, day).map_err(|e| campaign(e.to_string()))?;
    let noise = Normal::new(0.0, how.action_noise).map_err(|e| campaign(e.to_string()))?;
    let mut mpc = MpcPolicy::new(Arc::clone(scenario), config);
    let mut env = AdnEnv::new(Arc::clone(scenario), Arc::new(NoPenalty))
        .map_err(|e| campaign(e.to_string()))?;
    env.reset(
        DayChoice::Named(day),
        &mut rand::rngs::StdRng::seed_from_u64(0),
    );
    // The noise of a day is fixed by the day (and so is its cache file).
    let mut rng = rand::rngs::StdRng::seed_from_u64(fnv1a(day.to_string().as_bytes()));
    let dev = &scenario.devices;
    let mut action = vec![0.0; env.action_dim()];
    let mut setpoints = Vec::with_capacity(scenario.steps);
    let mut labels = Vec::new();
    while !env.is_done() {
        mpc.act(&env, &mut action);
        if how.action_noise > 0.0 {
            let mut label = dev.zero_setpoints();
            dev.action_to_setpoints(&action, &mut label);
            labels.push(label);
            for x in action.iter_mut() {
                *x = (*x + noise.sample(&mut rng)).clamp(-1.0, 1.0);
            }
        }
        env.step(&action);
        setpoints.push(env.last_setpoints().clone());
    }
    Ok(CachedDay {
        rl2_version: crate::VERSION.into(),
        day: day.to_string(),
        input_fingerprint: input,
        exact: true,
        objective_k: Some(env.day_metrics().cost_k),
        solve_time_s: started.elapsed().as_secs_f64(),
        planned_steps: mpc
            .log()
            .iter()
            .filter(|s| s.planned_at.is_some())
            .map(|s| s.step)
            .collect(),
        setpoints,
        labels,
        finding: None,
    })
}

/// Each of `days` from `cache_dir` where cached there for the same input, else made by
/// `make` (on rayon's pool, a day per task) and cached. `what` names the days in the
/// progress bar and in the error when none is usable.
fn cached_days(
    scenario: &Arc<Scenario>,
    days: &[Day],
    cache_dir: &Path,
    margin_pu: f64,
    what: (&str, &str),
    progress: bool,
    make: impl Fn(Day, DayData, String) -> Result<CachedDay, RefineError> + Sync,
) -> Result<DemonstrationSet, RefineError> {
    let started = std::time::Instant::now();
    let bar = if progress {
        let pb = ProgressBar::new(days.len() as u64);
        let style = ProgressStyle::with_template(&format!(
            "{{elapsed_precise}} [{{bar:25}}] {{pos}}/{{len}} {} (demonstrations)",
            what.0
        ))
        .unwrap_or_else(|_| ProgressStyle::default_bar());
        pb.set_style(style.progress_chars("=> "));
        pb
    } else {
        ProgressBar::hidden()
    };
    let solved = AtomicUsize::new(0);
    let results: Vec<Result<(Day, CachedDay), RefineError>> = days
        .par_iter()
        .map(|&day| {
            let data = day_data(scenario, day, margin_pu)?;
            let input = fingerprint(&data)?;
            let file = cache_dir.join(format!("{day}.json"));
            let cached = read_json::<CachedDay>(&file)
                .ok()
                .filter(|c| c.input_fingerprint == input && c.day == day.to_string());
            let entry = match cached {
                Some(c) => c,
                None => {
                    let c = make(day, data, input)?;
                    write_json(&file, &c)?;
                    solved.fetch_add(1, Ordering::Relaxed);
                    c
                }
            };
            bar.inc(1);
            Ok((day, entry))
        })
        .collect();
    bar.finish_and_clear();
    let mut demonstrations = Vec::with_capacity(days.len());
    let (mut left_out, mut first_left_out) = (0, None);
    for r in results {
        let (day, entry) = r?;
        if entry.setpoints.len() == scenario.steps {
            let labels = (entry.labels.len() == scenario.steps).then_some(entry.labels);
            let labelled = (!entry.planned_steps.is_empty()).then(|| {
                let mut shown = vec![true; scenario.steps];
                for &k in &entry.planned_steps {
                    if let Some(x) = shown.get_mut(k) {
                        *x = false;
                    }
                }
                shown
            });
            demonstrations.push(Demonstration {
                day,
                setpoints: entry.setpoints,
                labels,
                labelled,
            });
        } else {
            left_out += 1;
            if first_left_out.is_none() {
                let why = entry.finding.unwrap_or_else(|| "no schedule".into());
                first_left_out = Some(format!("{day}: {why}"));
            }
        }
    }
    if demonstrations.is_empty() {
        return Err(RefineError::Campaign(format!(
            "no training day of {} has {} to learn from ({})",
            scenario.name,
            what.1,
            first_left_out.unwrap_or_default()
        )));
    }
    Ok(DemonstrationSet {
        demonstrations: Arc::from(demonstrations),
        solved: solved.into_inner(),
        left_out,
        first_left_out,
        wall_s: started.elapsed().as_secs_f64(),
    })
}

/// The demonstrations `preset` asks for (its demonstrator, on every
/// `demo_day_stride`-th training day), from `cache_dir` or made and cached there.
pub fn preset_demonstrations(
    preset: &crate::sac::Preset,
    scenario: &Arc<Scenario>,
    cache_dir: &Path,
    progress: bool,
) -> Result<DemonstrationSet, RefineError> {
    let days: Vec<Day> = scenario
        .training_days()
        .iter()
        .step_by(preset.demo_day_stride.max(1))
        .copied()
        .collect();
    match preset.demonstrator.mpc() {
        None => day_optima(
            scenario,
            &days,
            cache_dir,
            preset.demo_voltage_margin_pu,
            progress,
        ),
        Some(how) => day_mpc_runs(scenario, &days, cache_dir, how, progress),
    }
}

/// The demonstrations a training with `preset` learns from: none unless its
/// `demo_fraction` is above 0, else the optimum of every training day from the default
/// cache ([`default_cache_dir`]). Made once per process and cache directory: the
/// trainings of a campaign running side by side share one set (the second waits for
/// the first instead of solving the same days again).
pub fn for_preset(
    preset: &crate::sac::Preset,
    scenario: &Arc<Scenario>,
    progress: bool,
) -> Result<Option<Arc<[Demonstration]>>, RefineError> {
    use std::collections::HashMap;
    use std::sync::{Mutex, OnceLock};
    static MADE: OnceLock<Mutex<HashMap<String, Arc<[Demonstration]>>>> = OnceLock::new();
    if preset.sac.demo_fraction <= 0.0 {
        return Ok(None);
    }
    let dir = default_cache_dir(scenario).ok_or_else(|| {
        RefineError::Campaign(format!(
            "preset `{}` learns from demonstrations, which are cached under $RL2_CACHE_DIR, \
             $XDG_CACHE_HOME or $HOME: none of them is set",
            preset.name
        ))
    })?;
    let mut made = MADE
        .get_or_init(|| Mutex::new(HashMap::new()))
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let key = format!(
        "{} {:?} {} {}",
        dir.display(),
        preset.demonstrator,
        preset.demo_voltage_margin_pu,
        preset.demo_day_stride
    );
    if let Some(d) = made.get(&key) {
        return Ok(Some(Arc::clone(d)));
    }
    let set = preset_demonstrations(preset, scenario, &dir, progress)?;
    made.insert(key, Arc::clone(&set.demonstrations));
    Ok(Some(set.demonstrations))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_margin_tightens_the_band_and_has_a_cache_of_its_own() {
        let scenario = Scenario::load(Path::new("cases/ieee33")).unwrap();
        let day = scenario.training_days()[0];
        let plain = day_data(&scenario, day, 0.0).unwrap();
        let tight = day_data(&scenario, day, 0.005).unwrap();
        assert_eq!(plain.v_min_pu, scenario.v_min_pu);
        assert!((tight.v_min_pu - (scenario.v_min_pu + 0.005)).abs() < 1e-12);
        assert!((tight.v_max_pu - (scenario.v_max_pu - 0.005)).abs() < 1e-12);
        // Another input, another fingerprint: a cache of one never passes for the other.
        assert_ne!(fingerprint(&plain).unwrap(), fingerprint(&tight).unwrap());
        assert_eq!(fingerprint(&plain).unwrap(), fingerprint(&plain).unwrap());
        let base = Path::new("/cache/ieee33");
        assert_eq!(margin_dir(base, 0.0), base);
        assert_eq!(margin_dir(base, 0.005), base.join("margin-0.005"));
        // A day outside the data is an error that names it, not a panic.
        let outside = Day::parse("2031-01-01").unwrap();
        let err = day_data(&scenario, outside, 0.0).unwrap_err().to_string();
        assert!(err.contains("2031-01-01"), "{err}");
    }

    /// The preset's default rounds are Clarabel's own (the preset keeps its own copy so
    /// that `sac` does not import the optimiser).
    #[test]
    fn the_presets_default_refinement_is_clarabels() {
        assert_eq!(
            crate::sac::DEFAULT_KKT_REFINEMENT_ROUNDS,
            baseline::CLARABEL_REFINEMENT_ROUNDS
        );
    }
}
