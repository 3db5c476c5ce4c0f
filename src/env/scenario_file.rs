//! The on-disk shape of `scenario.json` and the checks that need no network or profile
//! data. See `cases/scenario-format.md` for a field-by-field description; every field is required
//! except `description`, `beta_r` (1.0), `pf_failure_penalty_per_step` (10.0) and
//! `profiles.clock` (`fixed`).
//! Unknown fields are rejected, so that a misspelt key is an error and not a silent
//! default.

use std::path::Path;

use serde::Deserialize;

use super::error::EnvError;
use super::profiles::Clock;

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct ScenarioFile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// MATPOWER case, relative to the scenario directory.
    pub case_file: String,
    pub v_min_pu: f64,
    pub v_max_pu: f64,
    pub s_max_mva: f64,
    pub dt_h: f64,
    pub steps: usize,
    #[serde(default = "default_beta_r")]
    pub beta_r: f64,
    #[serde(default = "default_pf_failure_penalty")]
    pub pf_failure_penalty_per_step: f64,
    pub profiles: ProfilesFile,
    pub tariff: TariffFile,
    pub test_day: String,
    pub validation_days: ValidationFile,
    pub training_noise: NoiseFile,
    /// Loads on their own profile columns; without it every load of the case file
    /// follows `profiles.load_column`.
    #[serde(default)]
    pub loads: Option<Vec<LoadFile>>,
    #[serde(default)]
    pub injections: Vec<InjectionFile>,
    pub dgs: Vec<DgFile>,
    pub pvs: Vec<PvFile>,
    pub batteries: Vec<BessFile>,
}

fn default_beta_r() -> f64 {
    1.0
}

fn default_pf_failure_penalty() -> f64 {
    10.0
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct ProfilesFile {
    /// CSV file, relative to the scenario directory, or several files with the same time
    /// column whose other columns are read as one table (a year at 15 min of many
    /// columns, split so that no file is too large for a repository).
    pub file: ProfileFiles,
    /// The one column every load of the case file follows (the IEEE scenarios); absent
    /// when the scenario lists its `loads`.
    #[serde(default)]
    pub load_column: Option<String>,
    pub scaling: Scaling,
    /// How the time stamps are written (default `fixed`).
    #[serde(default = "default_clock")]
    pub clock: Clock,
}

/// `"file": "profiles.csv"` or `"file": ["loads.csv", "res.csv"]`.
#[derive(Deserialize, Debug)]
#[serde(
    untagged,
    expecting = "a profile file name or a list of profile file names"
)]
pub(crate) enum ProfileFiles {
    One(String),
    Several(Vec<String>),
}

impl ProfileFiles {
    pub fn names(&self) -> Vec<&str> {
        match self {
            ProfileFiles::One(f) => vec![f.as_str()],
            ProfileFiles::Several(fs) => fs.iter().map(String::as_str).collect(),
        }
    }
}

fn default_clock() -> Clock {
    Clock::Fixed
}

/// How profile columns become per-unit factors.
#[derive(Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Scaling {
    /// Divide each column by its maximum over the file's year (the spec's rule).
    AnnualMax,
    /// Use the values as they are (already per unit).
    None,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct TariffFile {
    pub buy: Vec<WindowFile>,
    pub sell_fraction_of_buy: f64,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct WindowFile {
    /// `HH:MM`, inclusive.
    pub from: String,
    /// `HH:MM` (`24:00` allowed), exclusive.
    pub to: String,
    pub price_per_kwh: f64,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
pub(crate) enum ValidationFile {
    /// `count` days: `first`, then every `every_days`-th day, skipping the test day.
    Every {
        first: String,
        every_days: u32,
        count: usize,
    },
    /// An explicit list of dates.
    List(Vec<String>),
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct NoiseFile {
    pub sigma: f64,
    pub clip_min: f64,
    pub clip_max: f64,
}

// ---- the devices and loads of the file ----

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct DgFile {
    pub bus: u32,
    pub p_min_mw: f64,
    pub p_max_mw: f64,
    pub q_min_mvar: f64,
    pub q_max_mvar: f64,
    pub ramp_mw_per_step: f64,
    pub p_initial_mw: f64,
    pub cost_per_kwh: f64,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct PvFile {
    pub bus: u32,
    pub s_max_mva: f64,
    pub profile_column: String,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct BessFile {
    pub bus: u32,
    pub p_min_mw: f64,
    pub p_max_mw: f64,
    pub energy_mwh: f64,
    pub soc_min_frac: f64,
    pub soc_max_frac: f64,
    pub soc_initial_frac: f64,
    pub efficiency: f64,
    pub cost_charge_per_kwh: f64,
    pub cost_discharge_per_kwh: f64,
}

/// A load on its own profile columns (`loads`): `P_t = p_mw · p_column[t]`,
/// `Q_t = q_mvar · q_column[t]` (`q_column` defaults to `p_column`).
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct LoadFile {
    pub bus: u32,
    pub p_mw: f64,
    pub q_mvar: f64,
    pub p_column: String,
    #[serde(default)]
    pub q_column: Option<String>,
}

/// Non-dispatchable generation (`injections`: wind, hydro, PV the agent does not
/// control): `P_t = p_mw · column[t]`, `Q_t = q_mvar · column[t]`.
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct InjectionFile {
    pub bus: u32,
    pub p_mw: f64,
    #[serde(default)]
    pub q_mvar: f64,
    pub column: String,
}

/// Checks of single values and of their order, each naming its field.
pub(crate) struct Checker<'a> {
    pub path: &'a Path,
}

impl Checker<'_> {
    fn err(&self, field: &str, message: String) -> EnvError {
        EnvError::field(self.path, field, message)
    }

    pub fn finite(&self, field: &str, v: f64) -> Result<(), EnvError> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(self.err(field, format!("{v} is not a finite number")))
        }
    }

    pub fn non_negative(&self, field: &str, v: f64) -> Result<(), EnvError> {
        self.finite(field, v)?;
        if v >= 0.0 {
            Ok(())
        } else {
            Err(self.err(field, format!("{v} is negative; it must be ≥ 0")))
        }
    }

    pub fn positive(&self, field: &str, v: f64) -> Result<(), EnvError> {
        self.finite(field, v)?;
        if v > 0.0 {
            Ok(())
        } else {
            Err(self.err(field, format!("{v} must be positive (> 0)")))
        }
    }

    pub fn non_positive(&self, field: &str, v: f64) -> Result<(), EnvError> {
        self.finite(field, v)?;
        if v <= 0.0 {
            Ok(())
        } else {
            Err(self.err(field, format!("{v} must be ≤ 0")))
        }
    }

    /// `lo ≤ hi`, the error naming the `hi` field.
    pub fn ordered(
        &self,
        lo_field: &str,
        lo: f64,
        hi_field: &str,
        hi: f64,
    ) -> Result<(), EnvError> {
        self.finite(lo_field, lo)?;
        self.finite(hi_field, hi)?;
        if lo <= hi {
            Ok(())
        } else {
            Err(self.err(
                hi_field,
                format!("{hi} is below `{lo_field}` = {lo}; ratings must be in order"),
            ))
        }
    }

    /// `lo ≤ v ≤ hi`.
    pub fn within(&self, field: &str, v: f64, lo: f64, hi: f64) -> Result<(), EnvError> {
        self.finite(field, v)?;
        if (lo..=hi).contains(&v) {
            Ok(())
        } else {
            Err(self.err(field, format!("{v} is outside [{lo}, {hi}]")))
        }
    }
}

/// `HH:MM` → minutes after midnight (`24:00` → 1440).
fn parse_hhmm(s: &str) -> Option<u32> {
    let (h, m) = s.split_once(':')?;
    if h.len() != 2 || m.len() != 2 {
        return None;
    }
    let (h, m): (u32, u32) = (h.parse().ok()?, m.parse().ok()?);
    (m < 60 && (h < 24 || (h == 24 && m == 0))).then_some(h * 60 + m)
}

/// Buy and sell price of each step of a day: each step's start must fall in exactly one
/// window `[from, to)`.
pub(crate) fn compile_tariff(
    t: &TariffFile,
    steps: usize,
    chk: &Checker<'_>,
) -> Result<(Vec<f64>, Vec<f64>), EnvError> {
    chk.non_negative("tariff.sell_fraction_of_buy", t.sell_fraction_of_buy)?;
    if t.buy.is_empty() {
        return Err(chk.err("tariff.buy", "no price windows".into()));
    }
    let mut windows = Vec::with_capacity(t.buy.len());
    for (k, w) in t.buy.iter().enumerate() {
        let f = |name: &str| format!("tariff.buy[{k}].{name}");
        let bad = |name: &str, v: &str| {
            chk.err(
                &f(name),
                format!("`{v}` is not a time HH:MM between 00:00 and 24:00"),
            )
        };
        let from = parse_hhmm(&w.from).ok_or_else(|| bad("from", &w.from))?;
        let to = parse_hhmm(&w.to).ok_or_else(|| bad("to", &w.to))?;
        if to <= from {
            return Err(chk.err(
                &f("to"),
                format!("`{}` is not after `from` = `{}`", w.to, w.from),
            ));
        }
        chk.non_negative(&f("price_per_kwh"), w.price_per_kwh)?;
        windows.push((from, to, w.price_per_kwh));
    }
    let step_min = 1440.0 / steps as f64;
    let mut buy = Vec::with_capacity(steps);
    for s in 0..steps {
        let minute = s as f64 * step_min;
        let hits: Vec<usize> = (0..windows.len())
            .filter(|&k| f64::from(windows[k].0) <= minute && minute < f64::from(windows[k].1))
            .collect();
        let hhmm = format!("{:02}:{:02}", minute as u32 / 60, minute as u32 % 60);
        match hits.as_slice() {
            [k] => buy.push(windows[*k].2),
            [] => {
                return Err(chk.err(
                    "tariff.buy",
                    format!("no window covers the step starting at {hhmm}"),
                ))
            }
            [a, b, ..] => {
                return Err(chk.err(
                    "tariff.buy",
                    format!("windows [{a}] and [{b}] overlap at {hhmm}"),
                ));
            }
        }
    }
    let sell = buy.iter().map(|p| p * t.sell_fraction_of_buy).collect();
    Ok((buy, sell))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tariff(json: &str) -> Result<(Vec<f64>, Vec<f64>), EnvError> {
        let t: TariffFile = serde_json::from_str(json).unwrap();
        compile_tariff(
            &t,
            96,
            &Checker {
                path: Path::new("s.json"),
            },
        )
    }

    #[test]
    fn the_spec_tariff() {
        let (buy, sell) = tariff(
            r#"{"buy": [
              {"from": "00:00", "to": "08:00", "price_per_kwh": 0.30},
              {"from": "08:00", "to": "10:00", "price_per_kwh": 0.60},
              {"from": "10:00", "to": "15:00", "price_per_kwh": 1.00},
              {"from": "15:00", "to": "18:00", "price_per_kwh": 0.60},
              {"from": "18:00", "to": "21:00", "price_per_kwh": 1.00},
              {"from": "21:00", "to": "22:00", "price_per_kwh": 0.60},
              {"from": "22:00", "to": "24:00", "price_per_kwh": 0.30}],
              "sell_fraction_of_buy": 0.5}"#,
        )
        .unwrap();
        assert_eq!(buy.len(), 96);
        assert_eq!(
            (buy[0], buy[31], buy[32], buy[39], buy[40], buy[59], buy[60]),
            (0.3, 0.3, 0.6, 0.6, 1.0, 1.0, 0.6)
        );
        assert_eq!(
            (buy[72], buy[84], buy[87], buy[88], buy[95]),
            (1.0, 0.6, 0.6, 0.3, 0.3)
        );
        assert_eq!(sell[40], 0.5);
    }

    #[test]
    fn tariff_errors_name_the_field() {
        let gap = r#"{"buy": [{"from": "00:00", "to": "08:00", "price_per_kwh": 0.3},
                               {"from": "09:00", "to": "24:00", "price_per_kwh": 0.3}], "sell_fraction_of_buy": 0.5}"#;
        let e = tariff(gap).unwrap_err().to_string();
        assert!(e.contains("`tariff.buy`") && e.contains("08:00"), "{e}");
        let overlap = r#"{"buy": [{"from": "00:00", "to": "12:00", "price_per_kwh": 0.3},
                               {"from": "11:00", "to": "24:00", "price_per_kwh": 0.3}], "sell_fraction_of_buy": 0.5}"#;
        let e = tariff(overlap).unwrap_err().to_string();
        assert!(e.contains("overlap at 11:00"), "{e}");
        let bad = r#"{"buy": [{"from": "00:00", "to": "25:00", "price_per_kwh": 0.3}], "sell_fraction_of_buy": 0.5}"#;
        assert!(tariff(bad)
            .unwrap_err()
            .to_string()
            .contains("`tariff.buy[0].to`"));
        let neg = r#"{"buy": [{"from": "00:00", "to": "24:00", "price_per_kwh": -1}], "sell_fraction_of_buy": 0.5}"#;
        assert!(tariff(neg)
            .unwrap_err()
            .to_string()
            .contains("`tariff.buy[0].price_per_kwh`"));
    }
}
