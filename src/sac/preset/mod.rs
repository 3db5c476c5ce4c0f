//! Training presets for the energy-management task: the SAC hyperparameters, the reward
//! shaping and the observation set, as one value recorded in every result file.
//!
//! - [`Preset::paper`] is the paper's Table II exactly, on the plain reward r' (eq. 24)
//!   and the observation of eq. (21) plus time and price. `rl2 reproduce --preset paper`
//!   shows it as the paper's method.
//! - [`Preset::rl2`] (the default) is the best configuration of the policy-quality study
//!   (`results/study/`): [`Preset::rl2_no_demos`] learning from the optimum of every
//!   training day as demonstrations. Their choices and measured effects are listed on
//!   the functions.
//!
//! A preset file (`rl2 train --preset FILE`) overlays a named base:
//! `{"base": "rl2", "name": "my-variant", "sac": {"gamma": 0.95}, "reward": {"scale": 10}}`;
//! every field left out keeps the base's value.

use serde::{Deserialize, Serialize};

use crate::env::ObservationSet;

mod demonstrator;

pub use demonstrator::{
    Demonstrator, FarSteps, MpcDemonstrator, MpcRun, DEFAULT_KKT_REFINEMENT_ROUNDS,
};

use super::{RewardShaping, SacConfig, SacError};

/// What a training of the ADN task is configured with (see the module doc).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Preset {
    pub name: String,
    pub sac: SacConfig,
    #[serde(default)]
    pub reward: RewardShaping,
    #[serde(default = "paper_observation")]
    pub observation: ObservationSet,
    /// The demonstrator of a preset with `sac.demo_fraction` above 0 is the optimum of
    /// each training day with the voltage band tightened by this much on both sides
    /// (pu): an imitation of an optimum that rides the band's edge steps over it. 0 =
    /// the scenario's own band.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub demo_voltage_margin_pu: f64,
    /// Who demonstrates (a preset with `sac.demo_fraction` above 0): the optimum of each
    /// training day (perfect foresight, the default) or MPC with a persistence forecast
    /// (no foresight: the controller the agent is measured against).
    #[serde(default, skip_serializing_if = "Demonstrator::is_optimum")]
    pub demonstrator: Demonstrator,
    /// Every this many-th training day is demonstrated (1 = every one).
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub demo_day_stride: usize,
}

pub(super) fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

pub(super) fn one() -> usize {
    1
}

pub(super) fn is_one(x: &usize) -> bool {
    *x == 1
}

fn paper_observation() -> ObservationSet {
    ObservationSet::Paper
}

impl Default for Preset {
    fn default() -> Self {
        Preset::rl2()
    }
}

impl Preset {
    /// The names [`Preset::named`] knows.
    pub const NAMES: [&'static str; 4] = ["rl2", "rl2-no-demos", "paper", "mpc-clone"];

    /// Table II, plain r', the paper's observation.
    pub fn paper() -> Preset {
        Preset {
            name: "paper".into(),
            sac: SacConfig::default(),
            reward: RewardShaping::default(),
            observation: ObservationSet::Paper,
            demo_voltage_margin_pu: 0.0,
            demonstrator: Demonstrator::Optimum,
            demo_day_stride: 1,
        }
    }

    /// rl2's default: [`Preset::rl2_no_demos`] learning from demonstrations, the
    /// in-process optimum of every training day (**it uses the optimiser during
    /// training, perfect foresight included**; the trained agent acts from its
    /// observation alone, with no solver and no future loads). `rl2 train` makes the
    /// demonstrations itself, once per scenario (cached, see `paper::demonstrations`).
    ///
    /// Against `rl2-no-demos` it changes, each measured in `results/study/` (ieee33;
    /// `rl2-no-demos` 18.72 k test / 13.42 k validation at 150 episodes, seeds 1–2; MPC
    /// with a persistence forecast 17.78 / 12.22 k):
    /// - three quarters of every batch from the demonstrations (`demo_fraction` 0.75),
    ///   with the TD3+BC term `bc_weight` 1 on their rows: 17.71 ± 0.05 k / 12.43 k at
    ///   VVR 0 at 150 episodes (`d6-demo75`); half the batch 18.05 k / 12.76 k;
    /// - the learning rate decayed from 1e-3 to 1e-5 over the run (`lr_end`), so that
    ///   the policy holds still at the end instead of drifting off the band (a constant
    ///   1e-3 with demonstrations: 18.03 k at VVR 1.5e-2 after 500 episodes): 17.66 k /
    ///   12.32 k at VVR 0 after 500 episodes (`d8-demo75-lr1e-5-500`, seed 1).
    ///
    /// What did not help (results/study/demo5–demo11): the behaviour-cloning term on the
    /// deterministic action `tanh μ(s)` (`bc_on_mean`; 17.75 / 12.45 k against 17.77 /
    /// 12.54 k at 150 episodes, seeds 1–2, but Fin. through `rl2 reproduce`, 5 seeds ×
    /// 500 episodes: 17.68 ± 0.04 / 12.38 k against this preset's 17.65 ± 0.07 / 12.36 k,
    /// results/paper/bc-mean), a BC weight of 3 or 10 (on the deterministic action, 3:
    /// 17.85 / 12.46 k), α 4e-5 (17.78 / 12.50 k), acting with a Polyak average of the
    /// actor's weights (`policy_average_tau` 1e-3 or 5e-3: 17.79 / 12.54 k, 17.77 /
    /// 12.55 k, against 17.77 / 12.54 k in the same sitting; `demo10`), 90 %
    /// demonstrations (17.59 / 12.32 k at 500 episodes, the same validation cost), two
    /// updates per step, a batch of 512, γ 0.995, a tightened demonstrator band, the
    /// season and the weekend in the observation (`calendar`: 17.79 / 12.49 k), n-step
    /// returns (`n_step` 3, 5, 10: 17.78 / 12.41 k, 17.83 / 12.44 k, 17.76 / 12.54 k at 150
    /// episodes against 17.77 / 12.54 k in the same sitting, but 3-step at 500 episodes,
    /// seed 1: 17.64 / 12.34 k against this preset's 17.66 / 12.32 k; `demo11`), and at
    /// 500 episodes, seed 1 (`demo12`): the swing DG read relative to the feeder's
    /// balance point (`sac.action_map` `balance`: 17.74 / 12.37 k; its first form, every
    /// DG by its share, 17.62 / 12.28 k), the same with exact ends and dead zones
    /// (`balance_deadband`: 17.80 / 12.29 k), each battery's spread powers in the
    /// observation (`storage`: 17.58 / 12.39 k), and MPC with a persistence forecast as
    /// the demonstrator (`demonstrator` `mpc_persistence`, every 4th training day:
    /// 18.02 / 12.43 k); nor, as diagnostics, two updates per step (17.64 / 12.43 k) or
    /// 512 units per layer (17.63 / 12.38 k).
    ///
    /// `demo13` (cloning alone, seed 1): the clone of MPC was short of fitting inside
    /// SAC's loop, and a cloning phase before the first episode (`bc_pretrain_updates`
    /// 40,000: 17.89 / 12.25 k, within 0.01 k of the MPC on its own days) fits it; the
    /// optimum is the worse teacher to clone (its foresight is not in the observation:
    /// 18.14 / 12.37 k with the same phase), and MPC with the profile forecast, the
    /// `calendar` observation and every training day the best (17.64 / 12.216 k, level
    /// with MPC persistence's 17.78 / 12.217 k), a distilled MPC rather than
    /// reinforcement learning, its teaching 12.4 s a day of MPC. Exact ends
    /// (`setpoints_exact`), DART's noisy MPC days (`action_noise`) and SAC on top of a
    /// close clone did not change it; this preset after the cloning phase, 500
    /// episodes: 17.53 / 12.41 k, not kept. `demo14`: that clone over five seeds,
    /// 17.64 ± 0.03 / 12.218 ± 0.009 k, ties MPC persistence over the validation days;
    /// with 512 units (17.67 ± 0.03 / 12.207 ± 0.002 k) it is below MPC persistence on
    /// both on every seed, and on ieee69 18.21 ± 0.05 / 12.636 ± 0.007 k against MPC
    /// persistence's 18.43 / 12.644 k. It is not this preset: its teaching is far beyond
    /// 1.5 × this preset's training time, and it learns nothing from the reward, so the
    /// RL2 loop's penalty designs would not change it ([`Preset::mpc_clone`]).
    pub fn rl2() -> Preset {
        let base = Preset::rl2_no_demos();
        Preset {
            name: "rl2".into(),
            sac: SacConfig {
                demo_fraction: 0.75,
                bc_weight: 1.0,
                lr_end: 1e-5,
                ..base.sac
            },
            ..base
        }
    }

    /// MPC distilled into the actor (**not reinforcement learning, and the optimiser is
    /// the teacher**): MPC with the month's profile forecast run through every training
    /// day (`paper::demonstrations`, cached per scenario), its set-points cloned into a
    /// 3 × 512 actor for 30,000 steps before the first episode, SAC's own term held three
    /// orders of magnitude below the cloning's (99 % of every batch from the
    /// demonstrations, BC weight 1000 on the deterministic action), the season and the
    /// kind of day in the observation (`calendar`, which the profile forecast reads).
    /// Train it for one episode (`rl2 train --preset mpc-clone --episodes 1`): that
    /// episode is warm-up, so the agent is the clone itself; SAC on top of a close clone
    /// did not improve it (`demo13`; `demo20`: 500 episodes of SAC after the cloning
    /// phase with BC weight 10 on three quarters of every batch, ieee33 seed 1, 17.645 /
    /// 12.2154 k against the clone's 17.617 / 12.2009 k, at 1,405 s on top of the
    /// teaching). A 3 × 384 clone (`demo20`, ieee69 seeds 4, 5: 12.6644 and 12.6342 k
    /// against 12.6374 and 12.6443 k at 512 units) is no cheaper way to the fit.
    ///
    /// On a feeder whose days the month's mean does not forecast, teach it with MPC
    /// persistence instead (a preset file with `"demonstrator": {"mpc_persistence":
    /// {…}}`): on the SimBench feeder, whose wind the profile misses (its calm test day
    /// 22.49 k with the profile, 20.76 k with persistence), that clone ties MPC
    /// persistence on the test day (20.82 ± 0.03 k against 20.83 k) and is 0.13 k a day
    /// dearer over the validation days (−5.31 against −5.44 k; `demo21`).
    ///
    /// The teacher models the feeder in its 4 fine steps only; after them, two-hour
    /// blocks of one balance each with the losses a quadratic in the devices' powers
    /// (`FarSteps::Balance`), one round of Clarabel's refinement: its days cost the same
    /// as the network teacher's (0.002–0.006 k less on the mean) at 0.15–0.35 × its solve
    /// time, 408–478 s for ieee33's 335 days and 1,043 s for ieee69's on two cores
    /// (`demo18`). Teaching and cloning from an empty cache take 659 s on ieee33 (427 s
    /// of MPC, 232 s of cloning and evaluation), 1.33 × a default 500-episode training
    /// timed in turn with it (494 s; `farm-bench --vs`, 2026-12-24, AMD EPYC, AVX2), and
    /// 783 s against 558 s (493 s of MPC; 1.40 ×) in a later, slower sitting.
    /// Five seeds through `rl2 reproduce` (results/paper/mpc-clone): ieee33 17.60 ± 0.02 k
    /// on the test day and 12.207 ± 0.005 k over the 30 validation days against MPC
    /// persistence's 17.78 / 12.217 k (every seed below it on both), VVR 0; ieee69 18.17 ±
    /// 0.03 / 12.634 ± 0.007 k against 18.43 / 12.644 k (every seed below it on the test
    /// day, four of five over the validation days, the fifth 0.0002 k above), validation
    /// VVR 5e-5. The five seeds acting as one (`rl2 test` with five `--policy`, each
    /// step's action the mean of theirs; `demo22`): 17.59 / 12.195 k and 18.18 / 12.620 k,
    /// below every seed over the validation days, 0.02 k a day below MPC persistence.
    ///
    /// With 40,000 cloning steps (the preset until 2026-12-24; `demo18`, `demo20`): 17.61
    /// ± 0.03 / 12.203 ± 0.002 k and 18.19 ± 0.05 / 12.637 ± 0.005 k, the same clone within
    /// a seed's spread, at 670 s against the default's 444 s timed in turn (1.51 ×; 774 s
    /// against 494 s, 1.57 ×, in an earlier sitting).
    ///
    /// With 20,000 cloning steps (661 s on ieee33, 1.33 × a default training in one
    /// sitting): 17.62 ± 0.02 / 12.211 ± 0.005 k and 18.19 ± 0.03 / 12.643 ± 0.005 k, a tie
    /// with MPC persistence over ieee69's validation days; the same with the learning
    /// rate decayed to 1e-4 instead of 1e-5 (`demo19`): 18.17 ± 0.04 / 12.644 ± 0.013 k on
    /// ieee69, a tie again. Until `demo18` the teacher
    /// modelled the feeder in every hourly far block with Clarabel's ten rounds (40,000
    /// cloning steps; `demo14`): ieee33 17.67 ± 0.03 / 12.207 ± 0.002 k, ieee69 18.21 ±
    /// 0.05 / 12.636 ± 0.007 k, at 1,929 s and about 6,700 s of teaching. With 256 units:
    /// 17.64 ± 0.03 / 12.218 ± 0.009 k on ieee33, a tie with MPC persistence.
    pub fn mpc_clone() -> Preset {
        let base = Preset::rl2();
        Preset {
            name: "mpc-clone".into(),
            sac: SacConfig {
                demo_fraction: 0.99,
                bc_weight: 1000.0,
                bc_on_mean: true,
                action_map: crate::env::ActionMap::SetpointsExact,
                bc_pretrain_updates: 30_000,
                hidden_units: 512,
                ..base.sac
            },
            observation: ObservationSet::Calendar,
            demonstrator: Demonstrator::MpcProfile(MpcRun {
                far_block_hours: 2,
                kkt_refinement_rounds: 1,
                far_model: FarSteps::Balance,
                ..MpcRun::fine(4)
            }),
            ..base
        }
    }

    /// The study's best configuration without demonstrations (rl2's default until it
    /// learned from them, 2026-12-22; results/study/README.md): reinforcement learning
    /// alone, no optimiser anywhere in the training.
    ///
    /// Against `paper` it changes, each with its measured effect (ieee33 test-day cost,
    /// 150 episodes, mean of seeds 1–2; `paper` 23.17 k, the rule policy 19.18 k):
    /// - α = 4e-4 instead of 0.04 and a constant learning rate of 1e-3 instead of the
    ///   decay to 1e-4: 22.25 k. With rewards in k per step, Table II's α outweighs the
    ///   saving of a full-power DG in the dearest hours several times over, so the
    ///   policy hedges mid-range, where its entropy is largest;
    /// - on top of that, each alone: the day end terminal 21.81 k, the exogenous-cost
    ///   baseline 21.85 k, the storage potential 21.10 k, the tariff-ahead observation
    ///   ([`ObservationSet::Tariff`]) 21.85 k; all four together 19.78 k (see
    ///   [`RewardShaping`]): the levers compound;
    /// - 5,000 random warm-up steps (about 52 days) instead of 1,000: 18.72 k, and
    ///   ± 0.03 k over the two seeds instead of ± 0.95 k. Our reading: a replay buffer
    ///   that starts with half its capacity of random set-points shows the critic the
    ///   bounds of every device (a full DG at the peak, a full battery at dusk), which
    ///   the policy's own exploration rarely reaches; it also saves 4,000 updates.
    ///   The warm-up ends after a quarter of the run's episodes at the latest
    ///   (`warmup_max_fraction`), which a 500-episode run never reaches (it ends at
    ///   episode 53) but which leaves `rl2 run --quick`'s 40 episodes 30 to learn in.
    ///
    /// What did not help there: γ 0.95, 0.9 or 0.8 (20.23, 19.99, 19.80 k), α 0.004
    /// (19.35 k, but validation VVR 1.1e-3), a learning rate of 3e-4 (19.68 k, with
    /// violations), 3 × 128 units with 3 updates per step (19.86 k, 30–40 violation
    /// bus-steps), and combining the warm-up with γ 0.8 (19.75 k).
    ///
    /// Demonstrations from the optimum of every training day are what [`Preset::rl2`]
    /// adds to it (the first screens of them, 150 episodes, seed 1: 18.34 k without a
    /// behaviour-cloning term, 18.39–18.55 k with one at test-day VVR 1.3e-3–3.2e-3,
    /// before the learning-rate decay; results/study/README.md, "Against MPC").
    pub fn rl2_no_demos() -> Preset {
        Preset {
            name: "rl2-no-demos".into(),
            sac: SacConfig {
                alpha: 4e-4,
                lr_end: 1e-3,
                warmup_steps: 5000,
                warmup_max_fraction: 0.25,
                ..SacConfig::default()
            },
            reward: RewardShaping {
                scale: 1.0,
                exogenous_baseline: true,
                storage_potential: true,
                day_end_terminal: true,
            },
            observation: ObservationSet::Tariff,
            demo_voltage_margin_pu: 0.0,
            demonstrator: Demonstrator::Optimum,
            demo_day_stride: 1,
        }
    }

    /// A built-in preset by name.
    pub fn named(name: &str) -> Option<Preset> {
        match name {
            "rl2" | "default" => Some(Preset::rl2()),
            "rl2-no-demos" => Some(Preset::rl2_no_demos()),
            "paper" => Some(Preset::paper()),
            "mpc-clone" => Some(Preset::mpc_clone()),
            _ => None,
        }
    }

    /// A preset file: an overlay on `"base"` (default `rl2`); `origin` names the file in
    /// errors. Fields merge into the base's, but a `demonstrator` of another kind than the
    /// base's replaces it whole (its fields left out take their defaults, not the base
    /// demonstrator's).
    pub fn from_overlay_json(text: &str, origin: &str) -> Result<Preset, SacError> {
        let bad = |m: String| SacError::Config(format!("{origin}: {m}"));
        let overlay: serde_json::Value =
            serde_json::from_str(text).map_err(|e| bad(format!("not valid JSON: {e}")))?;
        let serde_json::Value::Object(mut fields) = overlay else {
            return Err(bad("a preset file is a JSON object".into()));
        };
        let base_name = match fields.remove("base") {
            None => "rl2".to_string(),
            Some(serde_json::Value::String(s)) => s,
            Some(other) => return Err(bad(format!("field `base`: expected a name, got {other}"))),
        };
        let base = Preset::named(&base_name).ok_or_else(|| {
            bad(format!(
                "field `base`: unknown preset `{base_name}` (known: {})",
                Preset::NAMES.join(", ")
            ))
        })?;
        let mut merged = serde_json::to_value(&base).map_err(|e| bad(e.to_string()))?;
        // A demonstrator of another kind replaces the base's whole: the base variant's
        // fields are not the new one's to merge into (`{"mpc_persistence": …}` over
        // `mpc-clone`'s `{"mpc_profile": …}` would be a map of two variants).
        if let Some(new) = fields.get("demonstrator") {
            let kind = |v: &serde_json::Value| match v {
                serde_json::Value::Object(m) => m.keys().cloned().collect::<Vec<_>>(),
                other => vec![other.to_string()],
            };
            if merged.get("demonstrator").map(kind) != Some(kind(new)) {
                if let Some(new) = fields.remove("demonstrator") {
                    merged["demonstrator"] = new;
                }
            }
        }
        merge(&mut merged, serde_json::Value::Object(fields));
        let preset: Preset = serde_json::from_value(merged).map_err(|e| bad(e.to_string()))?;
        preset.validate().map_err(|e| bad(e.to_string()))?;
        Ok(preset)
    }

    pub fn validate(&self) -> Result<(), SacError> {
        if !(0.0..=0.02).contains(&self.demo_voltage_margin_pu) {
            return Err(SacError::Config(
                "Preset.demo_voltage_margin_pu: must be in [0, 0.02] pu".into(),
            ));
        }
        if self.demo_day_stride == 0 {
            return Err(SacError::Config(
                "Preset.demo_day_stride: must be at least 1 (1 = every training day)".into(),
            ));
        }
        self.demonstrator.validate()?;
        self.sac.validate()?;
        self.reward.validate()
    }
}

/// `patch` into `target`: objects merge key by key, anything else replaces.
fn merge(target: &mut serde_json::Value, patch: serde_json::Value) {
    match (target, patch) {
        (serde_json::Value::Object(t), serde_json::Value::Object(p)) => {
            for (k, v) in p {
                match t.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        t.insert(k, v);
                    }
                }
            }
        }
        (slot, v) => *slot = v,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_preset_is_table_ii() {
        let p = Preset::paper();
        let s = &p.sac;
        assert_eq!(
            (s.hidden_layers, s.hidden_units, s.batch_size),
            (3, 256, 256)
        );
        assert_eq!((s.gamma, s.tau, s.alpha), (0.99, 5e-3, 0.04));
        assert_eq!((s.lr_start, s.lr_end), (1e-3, 1e-4));
        assert_eq!((s.updates_per_step, s.policy_update_every), (1, 2));
        assert_eq!(s.replay_capacity, 10_000);
        assert!(p.reward.is_identity());
        assert_eq!(p.observation, ObservationSet::Paper);
    }

    #[test]
    fn overlay_keeps_the_base_and_changes_the_named_fields() {
        let p = Preset::from_overlay_json(
            r#"{"base": "paper", "name": "g95", "sac": {"gamma": 0.95}, "reward": {"scale": 10}}"#,
            "v.json",
        )
        .unwrap();
        assert_eq!(p.name, "g95");
        assert_eq!(p.sac.gamma, 0.95);
        assert_eq!(p.sac.alpha, 0.04);
        assert_eq!(p.reward.scale, 10.0);
        assert!(!p.reward.exogenous_baseline);
        assert_eq!(p.observation, ObservationSet::Paper);
        let d = Preset::from_overlay_json("{}", "d.json").unwrap();
        assert_eq!(d, Preset::rl2());
        // The study's levers of the demonstrator, the action map and the observation.
        let m = Preset::from_overlay_json(
            r#"{"demonstrator": {"mpc_persistence": {"fine_steps": 8}}, "demo_day_stride": 4,
                "sac": {"action_map": "balance_deadband"}, "observation": "storage"}"#,
            "m.json",
        )
        .unwrap();
        assert_eq!(
            m.demonstrator,
            Demonstrator::MpcPersistence(MpcRun::fine(8))
        );
        assert_eq!(m.demo_day_stride, 4);
        assert_eq!(m.sac.action_map, crate::env::ActionMap::BalanceDeadband);
        assert_eq!(m.observation, ObservationSet::Storage);
        // The MPC demonstrators of demo13: the profile forecast, DART's noise, cloning.
        let p = Preset::from_overlay_json(
            r#"{"demonstrator": {"mpc_profile": {"fine_steps": 4, "action_noise": 0.1}},
                "sac": {"bc_pretrain_updates": 40000, "action_map": "setpoints_exact"}}"#,
            "p.json",
        )
        .unwrap();
        assert_eq!(
            p.demonstrator.mpc(),
            Some(MpcDemonstrator {
                forecast: "profile",
                fine_steps: Some(4),
                action_noise: 0.1,
                replan_every: 1,
                far_block_hours: 1,
                kkt_refinement_rounds: DEFAULT_KKT_REFINEMENT_ROUNDS,
                far_model: FarSteps::Network,
            })
        );
        let hourly = Preset::from_overlay_json(
            r#"{"demonstrator": {"mpc_profile": {"fine_steps": 4, "replan_every": 4}}}"#,
            "h.json",
        )
        .unwrap();
        assert_eq!(hourly.demonstrator.mpc().unwrap().replan_every, 4);
        let blocks = Preset::from_overlay_json(
            r#"{"demonstrator": {"mpc_profile": {"fine_steps": 4, "far_block_hours": 2}}}"#,
            "b.json",
        )
        .unwrap();
        assert_eq!(blocks.demonstrator.mpc().unwrap().far_block_hours, 2);
        let quick = Preset::from_overlay_json(
            r#"{"demonstrator": {"mpc_profile": {"fine_steps": 4, "kkt_refinement_rounds": 1}}}"#,
            "q.json",
        )
        .unwrap();
        assert_eq!(quick.demonstrator.mpc().unwrap().kkt_refinement_rounds, 1);
        let balanced = Preset::from_overlay_json(
            r#"{"demonstrator": {"mpc_profile": {"fine_steps": 4, "far_model": "balance"}}}"#,
            "f.json",
        )
        .unwrap();
        assert_eq!(
            balanced.demonstrator.mpc().unwrap().far_model,
            FarSteps::Balance
        );
        assert_eq!(Demonstrator::Optimum.mpc(), None);
        // Another kind of demonstrator over `mpc-clone`'s MPC profile replaces it whole.
        let persistence = Preset::from_overlay_json(
            r#"{"base": "mpc-clone", "demonstrator": {"mpc_persistence": {"fine_steps": 4}}}"#,
            "t.json",
        )
        .unwrap();
        assert_eq!(
            persistence.demonstrator,
            Demonstrator::MpcPersistence(MpcRun::fine(4))
        );
        let optimum = Preset::from_overlay_json(
            r#"{"base": "mpc-clone", "demonstrator": "optimum"}"#,
            "o.json",
        )
        .unwrap();
        assert_eq!(optimum.demonstrator, Demonstrator::Optimum);
        let back = Preset::from_overlay_json(
            r#"{"base": "mpc-clone", "demonstrator": {"mpc_profile": {"fine_steps": 8}}}"#,
            "b.json",
        )
        .unwrap();
        assert_eq!(back.demonstrator.mpc().unwrap().fine_steps, Some(8));
        assert_eq!(
            back.demonstrator.mpc().unwrap().far_block_hours,
            2,
            "merged"
        );
        assert_eq!(p.sac.bc_pretrain_updates, 40000);
        assert_eq!(p.sac.action_map, crate::env::ActionMap::SetpointsExact);
        // The defaults are left out of a written preset, so that older files read the same.
        let text = serde_json::to_string(&Preset::rl2()).unwrap();
        for key in [
            "demonstrator",
            "demo_day_stride",
            "action_map",
            "bc_pretrain_updates",
            "action_noise",
            "replan_every",
            "far_block_hours",
            "kkt_refinement_rounds",
            "far_model",
        ] {
            assert!(!text.contains(key), "{key} in {text}");
        }
    }

    /// The named `mpc-clone` is the preset file the study trained (demo20's `d20-30k`:
    /// demo14's `d14-mpc-clone-wide` with demo18's smaller teacher and 30,000 cloning
    /// steps), so its figures are this preset's.
    #[test]
    fn the_named_mpc_clone_is_the_studys_file() {
        let file = r#"{"base": "rl2", "name": "mpc-clone", "observation": "calendar",
            "sac": {"demo_fraction": 0.99, "bc_weight": 1000, "bc_on_mean": true,
                    "action_map": "setpoints_exact", "bc_pretrain_updates": 30000,
                    "hidden_units": 512},
            "demonstrator": {"mpc_profile": {"fine_steps": 4, "far_block_hours": 2,
                    "kkt_refinement_rounds": 1, "far_model": "balance"}}}"#;
        let named = Preset::named("mpc-clone").unwrap();
        assert_eq!(named, Preset::from_overlay_json(file, "f.json").unwrap());
        named.validate().unwrap();
        assert!(Preset::NAMES.contains(&"mpc-clone"));
    }

    #[test]
    fn overlay_errors_name_the_file_and_field() {
        for (text, want) in [
            (r#"{"base": "nope"}"#, "unknown preset `nope`"),
            (r#"{"sac": {"gama": 0.9}}"#, "gama"),
            (r#"{"reward": {"scale": -1}}"#, "RewardShaping.scale"),
            (r#"{"sac": {"gamma": 2}}"#, "SacConfig.gamma"),
            (r#"{"observation": "all"}"#, "unknown variant"),
            (r#"{"demo_day_stride": 0}"#, "Preset.demo_day_stride"),
            (
                r#"{"demonstrator": {"mpc_persistence": {"fine_steps": 0}}}"#,
                "fine_steps",
            ),
            (r#"{"demonstrator": "oracle"}"#, "unknown variant"),
            (
                r#"{"demonstrator": {"mpc_profile": {"fine_steps": 4, "replan_every": 5}}}"#,
                "replan_every must be at least 1 and at most fine_steps (4)",
            ),
            (
                r#"{"demonstrator": {"mpc_profile": {"fine_steps": 4, "replan_every": 0}}}"#,
                "replan_every",
            ),
            (
                r#"{"demonstrator": {"mpc_profile": {"far_block_hours": 2}}}"#,
                "far_block_hours must be 1 to 24, and above 1 only with fine_steps",
            ),
            (
                r#"{"demonstrator": {"mpc_profile": {"fine_steps": 4, "far_block_hours": 0}}}"#,
                "far_block_hours",
            ),
            (
                r#"{"demonstrator": {"mpc_profile": {"fine_steps": 4, "action_noise": 2}}}"#,
                "action_noise",
            ),
            (
                r#"{"demonstrator": {"mpc_profile": {"far_model": "balance"}}}"#,
                "far_model balance needs fine_steps",
            ),
            (
                r#"{"demonstrator": {"mpc_profile": {"fine_steps": 4, "far_model": "copper"}}}"#,
                "unknown variant",
            ),
            (
                r#"{"base": "rl2-no-demos", "sac": {"bc_pretrain_updates": 10}}"#,
                "SacConfig.bc_pretrain_updates",
            ),
            (r#"{"sac": {"action_map": "swing"}}"#, "unknown variant"),
            ("[1]", "JSON object"),
            ("{", "not valid JSON"),
        ] {
            let e = Preset::from_overlay_json(text, "p.json")
                .unwrap_err()
                .to_string();
            assert!(e.starts_with("p.json: ") && e.contains(want), "{text}: {e}");
        }
    }
}
