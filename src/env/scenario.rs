//! A loaded scenario: the network, its devices, the limits, the tariff, the profiles and
//! the split of the profile year into test, validation and training days.
//!
//! Demand at bus i, step t of day d: its loads and injections on their profile columns
//! ([`BusDemand`]); on the IEEE scenarios `P = P_base,i · f_{d,t}`, `Q = Q_base,i · f_{d,t}`
//! (one factor keeps each bus's power factor), `f = load_column / max` under
//! `scaling: annual_max`. PV site k: `P_av = S_max,k · g_{k,d,t}` likewise.

use std::path::{Path, PathBuf};

use crate::grid::Network;
use crate::penalty::Limits;

use super::days::Day;
use super::demand::{demand_terms, BusDemand};
use super::devices::{BessSpec, DgSpec, PvSpec};
use super::error::EnvError;
use super::mapping::Devices;
use super::profiles::{normalise_by_max, read_profile_files, ColumnRequest};
use super::scenario_file::{compile_tariff, Checker, Scaling, ScenarioFile, ValidationFile};

/// The training-day load noise: each bus's load factor times an independent
/// `N(1, sigma²)` draw per step, clipped to `[clip_min, clip_max]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoadNoise {
    pub sigma: f64,
    pub clip_min: f64,
    pub clip_max: f64,
}

/// The noise-free profile of one day, `steps` values per vector.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DayProfile {
    /// Net demand `[step][bus]` (bus in case order), MW and MVAr.
    pub load_p_mw: Vec<Vec<f64>>,
    pub load_q_mvar: Vec<Vec<f64>>,
    /// `[pv site][step]`, per unit of the site's `s_max_mva`.
    pub pv_available_frac: Vec<Vec<f64>>,
    pub buy_price_per_kwh: Vec<f64>,
    pub sell_price_per_kwh: Vec<f64>,
}

/// Everything the environment needs about one feeder. Immutable once loaded.
#[derive(Debug)]
pub struct Scenario {
    pub name: String,
    pub description: String,
    /// The scenario file it was loaded from.
    pub path: PathBuf,
    pub network: Network,
    /// Warnings of the case reader (statements it did not execute, ...).
    pub case_warnings: Vec<String>,
    pub devices: Devices,
    pub v_min_pu: f64,
    pub v_max_pu: f64,
    pub s_max_mva: f64,
    pub dt_h: f64,
    pub steps: usize,
    pub beta_r: f64,
    /// Penalty per remaining step when the power flow fails (see `AdnEnv::step`).
    pub pf_failure_penalty_per_step: f64,
    pub training_noise: LoadNoise,
    /// Buy and sell price of each step of a day (the same every day).
    pub buy_price_per_kwh: Vec<f64>,
    pub sell_price_per_kwh: Vec<f64>,
    /// The loads and injections of every bus, on their profile columns.
    pub demand: BusDemand,
    first_day: Day,
    n_days: usize,
    /// PV per-unit availability of every step of the year, per site.
    pv_frac: Vec<Vec<f64>>,
    test_day: Day,
    validation: Vec<Day>,
    training: Vec<Day>,
}

impl Scenario {
    /// Loads `dir/scenario.json` (or `dir` itself if it is a file), its case file and its
    /// profile file (both relative to the scenario's directory).
    pub fn load(dir: &Path) -> Result<Scenario, EnvError> {
        let path = if dir.is_file() {
            dir.to_path_buf()
        } else {
            dir.join("scenario.json")
        };
        let text = std::fs::read_to_string(&path).map_err(|source| EnvError::Io {
            path: path.clone(),
            source,
        })?;
        let file: ScenarioFile = serde_json::from_str(&text).map_err(|e| EnvError::Json {
            path: path.clone(),
            message: e.to_string(),
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        let case_path = base.join(&file.case_file);
        let case = Network::from_case_file(&case_path).map_err(|source| EnvError::Case {
            path: case_path,
            source,
        })?;
        Scenario::build(file, path.clone(), case.network, case.warnings, base)
    }

    fn build(
        f: ScenarioFile,
        path: PathBuf,
        network: Network,
        case_warnings: Vec<String>,
        base: &Path,
    ) -> Result<Scenario, EnvError> {
        let chk = Checker { path: &path };
        chk.positive("v_min_pu", f.v_min_pu)?;
        chk.ordered("v_min_pu", f.v_min_pu, "v_max_pu", f.v_max_pu)?;
        chk.positive("s_max_mva", f.s_max_mva)?;
        chk.positive("dt_h", f.dt_h)?;
        chk.non_negative("beta_r", f.beta_r)?;
        chk.non_negative("pf_failure_penalty_per_step", f.pf_failure_penalty_per_step)?;
        if f.steps == 0 || (f.steps as f64 * f.dt_h - 24.0).abs() > 1e-9 {
            return Err(EnvError::field(
                &path,
                "steps",
                format!(
                    "{} steps of {} h do not make a 24-hour day",
                    f.steps, f.dt_h
                ),
            ));
        }
        let n = &f.training_noise;
        chk.non_negative("training_noise.sigma", n.sigma)?;
        chk.within("training_noise.clip_min", n.clip_min, 0.0, 1.0)?;
        chk.ordered(
            "training_noise.clip_min",
            n.clip_min,
            "training_noise.clip_max",
            n.clip_max,
        )?;
        chk.within("training_noise.clip_max", n.clip_max, 1.0, f64::MAX)?;
        let (buy, sell) = compile_tariff(&f.tariff, f.steps, &chk)?;
        let devices = Devices::from_file(&f, &network, &chk)?;
        let terms = demand_terms(&f, &network, &chk)?;

        // Profiles: the loads' and injections' columns and each PV site's column.
        let pv_fields: Vec<String> = (0..f.pvs.len())
            .map(|k| format!("pvs[{k}].profile_column"))
            .collect();
        let mut requests: Vec<ColumnRequest<'_>> = Vec::new();
        let pv_columns = f
            .pvs
            .iter()
            .zip(&pv_fields)
            .map(|(pv, field)| (field.as_str(), pv.profile_column.as_str()));
        for (field, column) in terms.iter().flat_map(|t| t.columns()).chain(pv_columns) {
            if !requests.iter().any(|r| r.column == column) {
                requests.push(ColumnRequest { field, column });
            }
        }
        let files: Vec<PathBuf> = f
            .profiles
            .file
            .names()
            .iter()
            .map(|n| base.join(n))
            .collect();
        if files.is_empty() {
            return Err(EnvError::field(
                &path,
                "profiles.file",
                "an empty list: name the profile file (or files)",
            ));
        }
        let table = read_profile_files(&files, &path, &requests, f.steps, f.profiles.clock)?;
        let scale = |field: &str, col: &str| -> Result<Vec<f64>, EnvError> {
            let raw = table.column(col).unwrap_or(&[]);
            match f.profiles.scaling {
                Scaling::None => Ok(raw.to_vec()),
                Scaling::AnnualMax => normalise_by_max(raw).ok_or_else(|| {
                    EnvError::field(
                        &path,
                        field,
                        format!("column `{col}` has no positive value to scale by"),
                    )
                }),
            }
        };
        let demand = BusDemand::new(network.buses.len(), f.steps, &terms, scale)?;
        let pv_frac = f
            .pvs
            .iter()
            .enumerate()
            .map(|(k, pv)| scale(&pv_fields[k], &pv.profile_column))
            .collect::<Result<Vec<_>, _>>()?;

        // Days.
        let (first_day, n_days) = (table.first_day, table.n_days);
        let in_data = |d: Day| (0..n_days as i64).contains(&d.days_since(first_day));
        let last = first_day.offset(n_days as i32 - 1);
        let day_field = |field: &str, text: &str| -> Result<Day, EnvError> {
            let d = Day::parse(text).map_err(|e| EnvError::field(&path, field, e.to_string()))?;
            if in_data(d) {
                Ok(d)
            } else {
                Err(EnvError::field(
                    &path,
                    field,
                    format!("{d} is not in the profile data ({first_day} … {last})"),
                ))
            }
        };
        let test_day = day_field("test_day", &f.test_day)?;
        let validation = match &f.validation_days {
            ValidationFile::Every {
                first,
                every_days,
                count,
            } => {
                let mut d = day_field("validation_days.every.first", first)?;
                if *every_days == 0 {
                    return Err(EnvError::field(
                        &path,
                        "validation_days.every.every_days",
                        "must be ≥ 1",
                    ));
                }
                let mut days = Vec::with_capacity(*count);
                while days.len() < *count {
                    if !in_data(d) {
                        return Err(EnvError::field(
                            &path,
                            "validation_days.every.count",
                            format!("{count} days do not fit in the profile data (reached {d})"),
                        ));
                    }
                    if d != test_day {
                        days.push(d);
                    }
                    d = d.offset(*every_days as i32);
                }
                days
            }
            ValidationFile::List(list) => {
                let mut days = Vec::with_capacity(list.len());
                for (k, text) in list.iter().enumerate() {
                    let field = format!("validation_days.list[{k}]");
                    let d = day_field(&field, text)?;
                    if d == test_day || days.contains(&d) {
                        return Err(EnvError::field(
                            &path,
                            field,
                            format!("{d} is the test day or listed twice"),
                        ));
                    }
                    days.push(d);
                }
                days
            }
        };
        let training: Vec<Day> = (0..n_days as i32)
            .map(|k| first_day.offset(k))
            .filter(|d| *d != test_day && !validation.contains(d))
            .collect();
        if training.is_empty() {
            return Err(EnvError::field(
                &path,
                "validation_days",
                "no training day is left",
            ));
        }

        Ok(Scenario {
            name: f.name,
            description: f.description,
            path,
            network,
            case_warnings,
            devices,
            v_min_pu: f.v_min_pu,
            v_max_pu: f.v_max_pu,
            s_max_mva: f.s_max_mva,
            dt_h: f.dt_h,
            steps: f.steps,
            beta_r: f.beta_r,
            pf_failure_penalty_per_step: f.pf_failure_penalty_per_step,
            training_noise: LoadNoise {
                sigma: n.sigma,
                clip_min: n.clip_min,
                clip_max: n.clip_max,
            },
            buy_price_per_kwh: buy,
            sell_price_per_kwh: sell,
            demand,
            first_day,
            n_days,
            pv_frac,
            test_day,
            validation,
            training,
        })
    }

    /// The limits the penalty formulas see (`v_min`, `v_max`, `s_max`).
    pub fn limits(&self) -> Limits {
        Limits {
            v_min_pu: self.v_min_pu,
            v_max_pu: self.v_max_pu,
            s_max_mva: self.s_max_mva,
            extra: Vec::new(),
        }
    }

    pub fn test_day(&self) -> Day {
        self.test_day
    }

    pub fn validation_days(&self) -> &[Day] {
        &self.validation
    }

    /// All days of the data except the test and validation days.
    pub fn training_days(&self) -> &[Day] {
        &self.training
    }

    /// A day of the profile data, from `YYYY-MM-DD`.
    pub fn day(&self, date: &str) -> Result<Day, EnvError> {
        let d = Day::parse(date)?;
        self.check_day(d)?;
        Ok(d)
    }

    /// `Ok` if the profile data covers `day`.
    pub fn check_day(&self, day: Day) -> Result<(), EnvError> {
        if self.day_index(day).is_some() {
            Ok(())
        } else {
            let last = self.first_day.offset(self.n_days as i32 - 1);
            Err(EnvError::Day {
                date: day.to_string(),
                message: format!("not in the profile data ({} … {last})", self.first_day),
            })
        }
    }

    /// 0-based index of `day` in the profile year.
    pub(crate) fn day_index(&self, day: Day) -> Option<usize> {
        let k = day.days_since(self.first_day);
        (0..self.n_days as i64).contains(&k).then_some(k as usize)
    }

    pub fn dgs(&self) -> &[DgSpec] {
        &self.devices.dgs
    }

    pub fn pvs(&self) -> &[PvSpec] {
        &self.devices.pvs
    }

    pub fn batteries(&self) -> &[BessSpec] {
        &self.devices.batteries
    }

    /// The noise-free profile of `day` (an empty profile for a day outside the data).
    pub fn day_profile(&self, day: Day) -> DayProfile {
        let mut p = DayProfile::default();
        self.fill_day_profile(day, &mut p);
        p
    }

    /// As [`day_profile`](Self::day_profile), into `out` (no allocation once sized).
    pub fn fill_day_profile(&self, day: Day, out: &mut DayProfile) {
        let Some(k) = self.day_index(day) else {
            *out = DayProfile::default();
            return;
        };
        let range = k * self.steps..(k + 1) * self.steps;
        self.demand
            .fill_day(k, &mut out.load_p_mw, &mut out.load_q_mvar);
        out.pv_available_frac.resize(self.pv_frac.len(), Vec::new());
        for (dst, src) in out.pv_available_frac.iter_mut().zip(&self.pv_frac) {
            dst.clear();
            dst.extend_from_slice(&src[range.clone()]);
        }
        out.buy_price_per_kwh.clone_from(&self.buy_price_per_kwh);
        out.sell_price_per_kwh.clone_from(&self.sell_price_per_kwh);
    }
}
