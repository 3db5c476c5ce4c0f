//! The state vector of eq. (21), plus the time of day and the current price (which make
//! the tariff Markov), normalised by fixed factors to roughly unit scale.
//!
//! The observation before step t (what the policy sees when it chooses the step-t action):
//!
//! | block | entries | value / factor |
//! | --- | --- | --- |
//! | `p_load_bus{n}` | every bus, case order | P_L,i at step t / `max_i P_base,i` (a bus's P_base: the sum of its loads' ratings) |
//! | `q_load_bus{n}` | every bus | Q_L,i at step t / `max_i |Q_base,i|` |
//! | `vm_bus{n}` | every bus | (V_i − V_mid) / V_half, V from the last power flow; the band [V_min, V_max] maps to [−1, 1] |
//! | `dg{k}_p_bus{n}` | each DG | P applied at step t−1 / P_max |
//! | `dg{k}_q_bus{n}` | each DG | Q applied at step t−1 / max(|Q_min|, |Q_max|) |
//! | `pv{k}_p_bus{n}` | each PV | P_av at step t / S_max |
//! | `pv{k}_q_bus{n}` | each PV | Q applied at step t−1 / S_max |
//! | `bess{k}_p_bus{n}` | each BESS | P applied at step t−1 / max(|P_min|, |P_max|) |
//! | `bess{k}_soc_bus{n}` | each BESS | SOC before step t (a fraction already) |
//! | `time_of_day` | 1 | t / T (0 at 00:00; 1 after the last step) |
//! | `price_buy` | 1 | ρ_buy at step t / max of the day's ρ_buy |
//!
//! With [`ObservationSet::Tariff`] (rl2's default) eight entries follow, all from the
//! day's published tariff, never from future loads or PV:
//!
//! | entry | value |
//! | --- | --- |
//! | `time_sin`, `time_cos` | sin and cos of 2π t/T (00:00 and 23:45 are neighbours) |
//! | `price_buy_in_1h`, `_2h`, `_4h`, `_8h` | ρ_buy at step t + 4, 8, 16, 32 / max ρ_buy (0 after the day's end) |
//! | `price_buy_max_ahead` | max of ρ_buy over steps t … T−1 / max ρ_buy (the dearest price still to come) |
//! | `peak_steps_ahead` | steps t … T−1 at that dearest price, / T |
//!
//! [`ObservationSet::Calendar`] adds three more, from the date alone (a profile forecast's
//! knowledge: the season and the kind of day, never the day's loads):
//!
//! | entry | value |
//! | --- | --- |
//! | `year_sin`, `year_cos` | sin and cos of 2π · (day of the year − 1)/(days in the year) |
//! | `weekend` | 1 on Saturdays and Sundays, else 0 |
//!
//! [`ObservationSet::Storage`] adds two entries per battery to `Tariff`'s, from its SOC
//! and the day's published tariff (what a dispatcher spreading the stored energy would
//! compute; never future loads):
//!
//! | entry | value |
//! | --- | --- |
//! | `bess{k}_discharge_spread` | the power that spreads the usable energy `(SOC − SOC_min)·η·E` evenly over the steps still to come priced above the day's cheapest price, / P_max (0 when none are left; at most 4) |
//! | `bess{k}_charge_spread` | the power that fills the room `(SOC_max − SOC)·E/η` evenly over the next run of steps at the day's cheapest price (from now on), / |P_min| (0 when none is left; at most 4) |
//!
//! [`ObservationSet::Paper`] stops after `price_buy` (eq. 21 plus time and price; the
//! observation of rl2 before version 0.2, which `--preset paper` keeps).
//!
//! Before the first step, "applied at t−1" means the initial state (DG at `p_initial_mw`,
//! everything else at 0) and V comes from a power flow of the step-0 loads in that state.
//! After the last step the loads and price of the last step are repeated.
//! A zero factor (no loads, zero rating) is replaced by 1 so that nothing divides by 0.

use serde::{Deserialize, Serialize};

use super::devices::BessSpec;
use super::scenario::Scenario;

/// Which entries the observation has (see the module doc).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObservationSet {
    /// eq. (21) plus the time of day and the current buy price.
    Paper,
    /// `Paper` plus the tariff ahead and a periodic clock.
    #[default]
    Tariff,
    /// `Tariff` plus the season and the kind of day.
    Calendar,
    /// `Tariff` plus each battery's spread powers.
    Storage,
}

impl ObservationSet {
    pub const ALL: [ObservationSet; 4] = [
        ObservationSet::Paper,
        ObservationSet::Tariff,
        ObservationSet::Calendar,
        ObservationSet::Storage,
    ];

    /// The name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            ObservationSet::Paper => "paper",
            ObservationSet::Tariff => "tariff",
            ObservationSet::Calendar => "calendar",
            ObservationSet::Storage => "storage",
        }
    }

    fn has_tariff(self) -> bool {
        !matches!(self, ObservationSet::Paper)
    }
}

/// Steps ahead of the `price_buy_in_*` entries (1, 2, 4 and 8 hours at 15 min).
const PRICE_LEAD_STEPS: [usize; 4] = [4, 8, 16, 32];
const CALENDAR_NAMES: [&str; 3] = ["year_sin", "year_cos", "weekend"];
/// The `Storage` entries per battery (`bess{k}_` + these).
const STORAGE_NAMES: [&str; 2] = ["discharge_spread", "charge_spread"];
/// Upper clip of a spread power, in units of the battery's rating.
const SPREAD_MAX: f64 = 4.0;
const TARIFF_NAMES: [&str; 8] = [
    "time_sin",
    "time_cos",
    "price_buy_in_1h",
    "price_buy_in_2h",
    "price_buy_in_4h",
    "price_buy_in_8h",
    "price_buy_max_ahead",
    "peak_steps_ahead",
];

fn nonzero(x: f64) -> f64 {
    if x > 0.0 && x.is_finite() {
        x
    } else {
        1.0
    }
}

/// Where each quantity sits in the observation, and its normalisation factor.
#[derive(Clone, Debug)]
pub(crate) struct ObservationLayout {
    set: ObservationSet,
    n_bus: usize,
    p_scale_mw: f64,
    q_scale_mvar: f64,
    v_mid_pu: f64,
    v_half_pu: f64,
    dg_p_scale: Vec<f64>,
    dg_q_scale: Vec<f64>,
    pv_scale: Vec<f64>,
    bess_scale: Vec<f64>,
    price_scale: f64,
    /// The batteries and Δt (`Storage` only).
    batteries: Vec<BessSpec>,
    dt_h: f64,
}

/// The physical quantities an observation is built from.
pub(crate) struct ObsInputs<'a> {
    pub pd_mw: &'a [f64],
    pub qd_mvar: &'a [f64],
    pub vm_pu: &'a [f64],
    pub dg_p_mw: &'a [f64],
    pub dg_q_mvar: &'a [f64],
    pub pv_p_mw: &'a [f64],
    pub pv_q_mvar: &'a [f64],
    pub bess_p_mw: &'a [f64],
    pub soc_frac: &'a [f64],
    /// Index of the next step and the day's length T.
    pub step: usize,
    pub steps: usize,
    /// The day's buy price per step (the current one is `buy_prices[step]`, clamped).
    pub buy_prices: &'a [f64],
    /// The day's date ([`Calendar`](ObservationSet::Calendar) only).
    pub day: super::Day,
}

impl ObservationLayout {
    pub fn new(s: &Scenario, set: ObservationSet) -> ObservationLayout {
        let buses = &s.network.buses;
        let dev = &s.devices;
        ObservationLayout {
            set,
            n_bus: buses.len(),
            p_scale_mw: nonzero(s.demand.rated_p_mw().iter().copied().fold(0.0, f64::max)),
            q_scale_mvar: nonzero(s.demand.rated_q_mvar().iter().copied().fold(0.0, f64::max)),
            v_mid_pu: 0.5 * (s.v_min_pu + s.v_max_pu),
            v_half_pu: nonzero(0.5 * (s.v_max_pu - s.v_min_pu)),
            dg_p_scale: dev.dgs.iter().map(|d| nonzero(d.p_max_mw)).collect(),
            dg_q_scale: dev
                .dgs
                .iter()
                .map(|d| nonzero(d.q_min_mvar.abs().max(d.q_max_mvar.abs())))
                .collect(),
            pv_scale: dev.pvs.iter().map(|p| nonzero(p.s_max_mva)).collect(),
            bess_scale: dev
                .batteries
                .iter()
                .map(|b| nonzero(b.p_min_mw.abs().max(b.p_max_mw.abs())))
                .collect(),
            price_scale: nonzero(s.buy_price_per_kwh.iter().copied().fold(0.0, f64::max)),
            batteries: dev.batteries.clone(),
            dt_h: s.dt_h,
        }
    }

    pub fn dim(&self) -> usize {
        3 * self.n_bus
            + 2 * self.dg_p_scale.len()
            + 2 * self.pv_scale.len()
            + 2 * self.bess_scale.len()
            + 2
            + match self.set {
                ObservationSet::Paper => 0,
                ObservationSet::Tariff => TARIFF_NAMES.len(),
                ObservationSet::Calendar => TARIFF_NAMES.len() + CALENDAR_NAMES.len(),
                ObservationSet::Storage => {
                    TARIFF_NAMES.len() + STORAGE_NAMES.len() * self.bess_scale.len()
                }
            }
    }

    pub fn names(s: &Scenario, set: ObservationSet) -> Vec<String> {
        let mut names = Vec::new();
        for prefix in ["p_load", "q_load", "vm"] {
            names.extend(
                s.network
                    .buses
                    .iter()
                    .map(|b| format!("{prefix}_bus{}", b.id.0)),
            );
        }
        let dev = &s.devices;
        for q in ["p", "q"] {
            names.extend(
                dev.dgs
                    .iter()
                    .enumerate()
                    .map(|(k, d)| format!("dg{}_{q}_bus{}", k + 1, d.bus_id.0)),
            );
        }
        for q in ["p", "q"] {
            names.extend(
                dev.pvs
                    .iter()
                    .enumerate()
                    .map(|(k, p)| format!("pv{}_{q}_bus{}", k + 1, p.bus_id.0)),
            );
        }
        for q in ["p", "soc"] {
            names.extend(
                dev.batteries
                    .iter()
                    .enumerate()
                    .map(|(k, b)| format!("bess{}_{q}_bus{}", k + 1, b.bus_id.0)),
            );
        }
        names.push("time_of_day".into());
        names.push("price_buy".into());
        if set.has_tariff() {
            names.extend(TARIFF_NAMES.iter().map(|n| n.to_string()));
        }
        if set == ObservationSet::Calendar {
            names.extend(CALENDAR_NAMES.iter().map(|n| n.to_string()));
        }
        if set == ObservationSet::Storage {
            for (k, _) in dev.batteries.iter().enumerate() {
                names.extend(STORAGE_NAMES.iter().map(|n| format!("bess{}_{n}", k + 1)));
            }
        }
        names
    }

    /// Writes the observation into `out` (length [`dim`](Self::dim)). Non-finite inputs
    /// are written as 0, so the observation is never NaN.
    pub fn fill(&self, x: &ObsInputs<'_>, out: &mut [f64]) {
        let mut k = 0;
        let mut put = |v: f64| {
            out[k] = if v.is_finite() { v } else { 0.0 };
            k += 1;
        };
        x.pd_mw.iter().for_each(|p| put(p / self.p_scale_mw));
        x.qd_mvar.iter().for_each(|q| put(q / self.q_scale_mvar));
        x.vm_pu
            .iter()
            .for_each(|v| put((v - self.v_mid_pu) / self.v_half_pu));
        x.dg_p_mw
            .iter()
            .zip(&self.dg_p_scale)
            .for_each(|(p, s)| put(p / s));
        x.dg_q_mvar
            .iter()
            .zip(&self.dg_q_scale)
            .for_each(|(q, s)| put(q / s));
        x.pv_p_mw
            .iter()
            .zip(&self.pv_scale)
            .for_each(|(p, s)| put(p / s));
        x.pv_q_mvar
            .iter()
            .zip(&self.pv_scale)
            .for_each(|(q, s)| put(q / s));
        x.bess_p_mw
            .iter()
            .zip(&self.bess_scale)
            .for_each(|(p, s)| put(p / s));
        x.soc_frac.iter().for_each(|&s| put(s));
        let steps = x.steps.max(1);
        let price_at = |t: usize| x.buy_prices.get(t).copied().unwrap_or(0.0);
        let now = x.step.min(x.buy_prices.len().saturating_sub(1));
        put(x.step as f64 / steps as f64);
        put(price_at(now) / self.price_scale);
        if self.set.has_tariff() {
            let angle = std::f64::consts::TAU * x.step as f64 / steps as f64;
            put(angle.sin());
            put(angle.cos());
            for lead in PRICE_LEAD_STEPS {
                put(price_at(x.step + lead) / self.price_scale);
            }
            let ahead = x.buy_prices.get(x.step..).unwrap_or(&[]);
            let max_ahead = ahead.iter().copied().fold(0.0, f64::max);
            put(max_ahead / self.price_scale);
            let at_max = ahead.iter().filter(|&&p| p >= max_ahead && p > 0.0).count();
            put(at_max as f64 / steps as f64);
        }
        if self.set == ObservationSet::Calendar {
            let angle = std::f64::consts::TAU * x.day.year_fraction();
            put(angle.sin());
            put(angle.cos());
            put(if x.day.is_weekend() { 1.0 } else { 0.0 });
        }
        if self.set == ObservationSet::Storage {
            let (n_dear, n_cheap) = spread_steps(x.buy_prices, x.step);
            let spread = |mwh: f64, n: usize, rating: f64| {
                if n == 0 {
                    0.0
                } else {
                    (mwh / (n as f64 * self.dt_h) / rating).clamp(0.0, SPREAD_MAX)
                }
            };
            for (b, &soc) in self.batteries.iter().zip(x.soc_frac) {
                let usable = (soc - b.soc_min_frac).max(0.0) * b.efficiency * b.energy_mwh;
                let room = (b.soc_max_frac - soc).max(0.0) * b.energy_mwh / b.efficiency;
                put(spread(usable, n_dear, nonzero(b.p_max_mw)));
                put(spread(room, n_cheap, nonzero(-b.p_min_mw)));
            }
        }
    }
}

/// From step `t` on: the steps priced above the day's cheapest price, and the steps of
/// the next run at the cheapest price (the one under way at `t`, else the next).
fn spread_steps(prices: &[f64], t: usize) -> (usize, usize) {
    let cheapest = prices.iter().copied().fold(f64::INFINITY, f64::min);
    let ahead = prices.get(t..).unwrap_or(&[]);
    let is_cheap = |p: f64| p <= cheapest;
    let n_dear = ahead.iter().filter(|&&p| !is_cheap(p)).count();
    let n_cheap = ahead
        .iter()
        .skip_while(|&&p| !is_cheap(p))
        .take_while(|&&p| is_cheap(p))
        .count();
    (n_dear, n_cheap)
}
