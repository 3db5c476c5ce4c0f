//! The energy-management MDP of the paper (Sections II.A and III.A) on a feeder given as
//! data (`cases/<feeder>/scenario.json` + a MATPOWER case + the SimBench profiles).
//!
//! The math, in the order of a step (equation numbers of the paper):
//!
//! - **Loads**: `P_L,i,t = P_base,i · f_t · ε_i,t`, `Q_L,i,t = Q_base,i · f_t · ε_i,t`, with
//!   `f_t` the scenario's load column over its annual maximum and `ε = 1` except on
//!   training days, where `ε_i,t ~ N(1, σ²)` clipped to `[0.91, 1.09]` (spec values). A
//!   scenario may instead give every load and non-dispatchable injection its own
//!   columns; `P_base,i · f_t` is then the bus's net demand ([`demand`]).
//! - **Action** (eq. 22): `a ∈ [−1, 1]^8` = (DG P ×2, DG Q ×2, BESS P ×2, PV Q ×2), mapped
//!   affinely onto the device ratings, then clipped to the equipment constraints (eqs.
//!   9–15): DG ramp window, BESS SOC band with η, PV inverter circle
//!   ([`mapping`], [`devices`]). A learner may read its DG components relative to the
//!   feeder's balance point instead ([`balance`]).
//! - **Power flow** (eqs. 1–4): injections `P_i = P_DG + P_PV + P_BESS − P_L`,
//!   `Q_i = Q_DG + Q_PV − Q_L` solved by [`grid::PowerFlow`](crate::grid::PowerFlow).
//! - **Cost and reward** (eqs. 6–8, 23): `r = −(ΣC_DG + ΣC_BESS + C_0)` in k, with `P_0`
//!   the slack power (losses included) ([`cost`]).
//! - **Final reward** (eq. 24): `r' = β_r·r − Σ_i β_V C_V(V_i)/|N| − Σ_ij β_brch
//!   C_brch(S_ij)/|E|`, the penalty functions supplied through [`SafetyPenalty`]; `|N|`
//!   counts every bus (slack included), `|E|` the in-service branches, and
//!   `S_ij = max(|S_from|, |S_to|)`.
//! - **SOC** (eq. 15) and the next **state** (eq. 21 plus time of day and price)
//!   ([`observation`]).
//! - **Metrics** (eqs. 32–33): VVR, BVR, violation times, extreme voltages ([`metrics`]).
//!
//! Reference policies and [`run_day`] are in [`policy`]; traces in [`trace`]; the
//! safety layer that corrects an action with the step's AC power flow in [`shield`].

pub mod adn;
pub mod balance;
pub mod cost;
pub mod days;
pub mod demand;
pub mod devices;
pub mod error;
pub mod mapping;
pub mod metrics;
pub mod observation;
pub mod policy;
pub mod profiles;
pub mod safety;
pub mod scenario;
mod scenario_file;
pub mod shield;
pub mod trace;

pub use adn::{AdnEnv, DayChoice, StepResult};
pub use balance::ActionMap;
pub use cost::StepCost;
pub use days::Day;
pub use demand::BusDemand;
pub use devices::{BessSpec, DgSpec, PvSpec};
pub use error::EnvError;
pub use mapping::{Devices, Setpoints};
pub use metrics::{DayMetrics, DaysSummary};
pub use observation::ObservationSet;
pub use policy::{
    policy_by_name, run_day, ConstantPolicy, IdlePolicy, Policy, RulePolicy, Yardsticks,
};
pub use profiles::Clock;
pub use safety::{FnPenalty, NoPenalty, SafetyPenalty};
pub use scenario::{DayProfile, LoadNoise, Scenario};
pub use scenario_file::Scaling;
pub use shield::{Shield, ShieldConfig, ShieldDecision, ShieldSummary, ShieldedPolicy, StepState};
pub use trace::{split_by_price_window, write_trace_csv, ControllerStep, TraceRow, WindowSplit};
