//! Forecasts of the steps ahead, each built only from what a controller may know at the
//! step it acts on: the step's measured loads and PV, the tariff (published), and for
//! `profile` the training days of the scenario (never the test or validation days).
//!
//! - `oracle`: the day's true profiles (a check: MPC on it lands on the day's optimum);
//! - `persistence`: the current step's measured bus loads and PV held constant;
//! - `profile`: the mean of the training days of the same month and the same kind of day
//!   (working day Monday–Friday, or weekend), step by step; where the training data has
//!   no such day, the same kind of day over all months, then every training day;
//! - `blend:H`: the profile plus the current step's measured deviation from it (each bus
//!   load, each PV site), the deviation halving every H hours ahead: persistence for the
//!   next steps, the profile for the far ones (a cloudy morning stays cloudy for a while,
//!   a day's weather is forgotten by the evening);
//! - `noisy:SIGMA`: the oracle with every value ahead multiplied by `1 + σ·ε`, `ε ~ N(0, 1)`
//!   (clipped at zero; one draw per step for all the bus loads, one per step and PV site),
//!   drawn once per day from a generator seeded by the date.

use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

use crate::env::{Day, DayProfile, Scenario};

use super::MpcError;

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Forecast {
    Oracle,
    Persistence,
    Profile,
    /// The profile plus the measured deviation, halving every `half_life_h` hours.
    Blend {
        half_life_h: f64,
    },
    Noisy {
        sigma: f64,
    },
}

impl Forecast {
    /// From its name in `mpc:FORECAST`.
    pub fn parse(text: &str) -> Result<Forecast, MpcError> {
        match text {
            "oracle" => Ok(Forecast::Oracle),
            "persistence" => Ok(Forecast::Persistence),
            "profile" => Ok(Forecast::Profile),
            _ => {
                if let Some(h) = text.strip_prefix("blend:") {
                    return match h.parse::<f64>() {
                        Ok(half_life_h) if half_life_h > 0.0 && half_life_h.is_finite() => {
                            Ok(Forecast::Blend { half_life_h })
                        }
                        _ => Err(MpcError::UnknownForecast(text.to_string())),
                    };
                }
                match text.strip_prefix("noisy:").map(str::parse::<f64>) {
                    Some(Ok(sigma)) if (0.0..=1.0).contains(&sigma) => {
                        Ok(Forecast::Noisy { sigma })
                    }
                    _ => Err(MpcError::UnknownForecast(text.to_string())),
                }
            }
        }
    }

    pub fn name(&self) -> String {
        match self {
            Forecast::Oracle => "oracle".into(),
            Forecast::Persistence => "persistence".into(),
            Forecast::Profile => "profile".into(),
            Forecast::Blend { half_life_h } => format!("blend:{half_life_h}"),
            Forecast::Noisy { sigma } => format!("noisy:{sigma}"),
        }
    }
}

/// The day-ahead series a forecast predicts for `day`, before the measurements of the
/// day come in: bus loads and PV availability (per site, per unit of its rating).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DayAhead {
    /// `[step][bus]`, MW and MVAr.
    pub load_p_mw: Vec<Vec<f64>>,
    pub load_q_mvar: Vec<Vec<f64>>,
    pub pv_frac: Vec<Vec<f64>>,
    /// The training days it averages (`profile` only).
    pub days_used: usize,
}

/// The mean profile of the training days of `day`'s month and kind (see the module doc).
pub fn profile_forecast(scenario: &Scenario, day: Day) -> DayAhead {
    let (_, month, _) = day.ymd();
    let train = scenario.training_days();
    let same_month_kind: Vec<Day> = train
        .iter()
        .copied()
        .filter(|d| d.ymd().1 == month && d.is_weekend() == day.is_weekend())
        .collect();
    let chosen = if !same_month_kind.is_empty() {
        same_month_kind
    } else {
        let kind: Vec<Day> = train
            .iter()
            .copied()
            .filter(|d| d.is_weekend() == day.is_weekend())
            .collect();
        if kind.is_empty() {
            train.to_vec()
        } else {
            kind
        }
    };
    let steps = scenario.steps;
    let n_pv = scenario.pvs().len();
    let n_bus = scenario.network.buses.len();
    let mut out = DayAhead {
        load_p_mw: vec![vec![0.0; n_bus]; steps],
        load_q_mvar: vec![vec![0.0; n_bus]; steps],
        pv_frac: vec![vec![0.0; steps]; n_pv],
        days_used: chosen.len(),
    };
    let mut p = DayProfile::default();
    for d in &chosen {
        scenario.fill_day_profile(*d, &mut p);
        for (acc, src) in [
            (&mut out.load_p_mw, &p.load_p_mw),
            (&mut out.load_q_mvar, &p.load_q_mvar),
        ] {
            for (a, x) in acc.iter_mut().flatten().zip(src.iter().flatten()) {
                *a += x;
            }
        }
        for (acc, src) in out.pv_frac.iter_mut().zip(&p.pv_available_frac) {
            for (a, x) in acc.iter_mut().zip(src) {
                *a += x;
            }
        }
    }
    let n = chosen.len().max(1) as f64;
    out.load_p_mw
        .iter_mut()
        .chain(out.load_q_mvar.iter_mut())
        .flatten()
        .for_each(|x| *x /= n);
    out.pv_frac
        .iter_mut()
        .for_each(|s| s.iter_mut().for_each(|x| *x /= n));
    out
}

/// The oracle with multiplicative noise `1 + σ·ε` on every value, seeded by the date.
pub fn noisy_forecast(truth: &DayProfile, day: Day, sigma: f64) -> DayAhead {
    let (y, m, d) = day.ymd();
    let mut rng = StdRng::seed_from_u64((y as u64) * 10_000 + (m as u64) * 100 + d as u64);
    let normal = Normal::new(0.0, sigma.max(0.0)).ok();
    let mut factor = || match &normal {
        Some(n) => (1.0 + n.sample(&mut rng)).max(0.0),
        None => 1.0,
    };
    let mut load_p_mw = truth.load_p_mw.clone();
    let mut load_q_mvar = truth.load_q_mvar.clone();
    for (p, q) in load_p_mw.iter_mut().zip(load_q_mvar.iter_mut()) {
        let m = factor();
        p.iter_mut().chain(q.iter_mut()).for_each(|x| *x *= m);
    }
    let mut noisy = |x: f64| x * factor();
    let pv_frac = truth
        .pv_available_frac
        .iter()
        .map(|s| s.iter().map(|&x| noisy(x).min(1.0)).collect())
        .collect();
    DayAhead {
        load_p_mw,
        load_q_mvar,
        pv_frac,
        days_used: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_bad_names_are_refused() {
        for f in [
            "oracle",
            "persistence",
            "profile",
            "blend:2",
            "blend:0.5",
            "noisy:0.05",
        ] {
            assert_eq!(Forecast::parse(f).unwrap().name(), f);
        }
        for bad in [
            "",
            "perfect",
            "noisy:",
            "noisy:-1",
            "noisy:x",
            "noisy:2",
            "blend:",
            "blend:0",
            "blend:-1",
            "blend:inf",
            "blend:x",
        ] {
            assert!(Forecast::parse(bad).is_err(), "{bad}");
        }
    }
}
