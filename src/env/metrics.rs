//! Safety metrics of the paper's Section IV and their daily aggregates.
//!
//! - eq. (32): `VVR_t = Σ_i [1(V_i > V_max) + 1(V_i < V_min)] / |N|`, all buses including
//!   the slack (which never violates);
//! - eq. (33): `BVR_t = Σ_ij 1(S_ij > S_max) / |E|` over the in-service branches, with
//!   `S_ij = max(|S_from|, |S_to|)`.
//!
//! Both comparisons are strict: a value exactly on a limit is not a violation.
//! A day's aggregates: total cost, the means of VVR and BVR over the steps whose power
//! flow converged, the violation times (bus-steps and branch-steps outside the limits),
//! and the extreme voltages with their bus and step.

use serde::{Deserialize, Serialize};

/// Number of voltages outside `[v_min, v_max]`.
#[inline]
pub fn voltage_violations(vm_pu: &[f64], v_min_pu: f64, v_max_pu: f64) -> u32 {
    vm_pu
        .iter()
        .filter(|&&v| v > v_max_pu || v < v_min_pu)
        .count() as u32
}

/// Number of branch loadings above `s_max`.
#[inline]
pub fn branch_violations(s_mva: &[f64], s_max_mva: f64) -> u32 {
    s_mva.iter().filter(|&&s| s > s_max_mva).count() as u32
}

/// eq. (32).
pub fn vvr(vm_pu: &[f64], v_min_pu: f64, v_max_pu: f64) -> f64 {
    if vm_pu.is_empty() {
        return 0.0;
    }
    f64::from(voltage_violations(vm_pu, v_min_pu, v_max_pu)) / vm_pu.len() as f64
}

/// eq. (33).
pub fn bvr(s_mva: &[f64], s_max_mva: f64) -> f64 {
    if s_mva.is_empty() {
        return 0.0;
    }
    f64::from(branch_violations(s_mva, s_max_mva)) / s_mva.len() as f64
}

/// The summary of one day (or of the episode so far).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct DayMetrics {
    pub day: String,
    /// Σ_t (C_DG + C_BESS + C_0), k.
    pub cost_k: f64,
    pub vvr_mean: f64,
    pub bvr_mean: f64,
    /// Bus-steps with the voltage outside the band.
    pub voltage_violations: u32,
    /// Branch-steps above the capacity.
    pub branch_violations: u32,
    pub min_vm_pu: f64,
    /// Case bus number of the minimum voltage.
    pub min_vm_bus: u32,
    /// Step (0-based) of the minimum voltage.
    pub min_vm_step: usize,
    pub max_vm_pu: f64,
    pub max_vm_bus: u32,
    pub max_vm_step: usize,
    /// Steps taken (including a final failed one).
    pub steps: usize,
    /// Steps whose power flow did not converge (0 or 1: a failure ends the episode).
    pub pf_failures: u32,
}

impl DayMetrics {
    /// The day summary as one JSON object: these keys plus `policy` and `scenario` (what
    /// `rl2 simulate --json` and `rl2 test --json` print).
    pub fn summary_json(
        &self,
        scenario: &str,
        policy: &str,
    ) -> Result<serde_json::Value, serde_json::Error> {
        let mut v = serde_json::to_value(self)?;
        if let Some(obj) = v.as_object_mut() {
            obj.insert("policy".into(), policy.into());
            obj.insert("scenario".into(), scenario.into());
        }
        Ok(v)
    }
}

/// Means over several days (the validation days of a scenario).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DaysSummary {
    pub days: usize,
    /// Mean daily cost, k.
    pub mean_cost_k: f64,
    pub mean_vvr: f64,
    pub max_vvr: f64,
    pub mean_bvr: f64,
    /// Bus-steps outside the band, summed over the days.
    pub voltage_violations: u64,
    pub pf_failures: u64,
}

impl DaysSummary {
    pub fn of(days: &[DayMetrics]) -> DaysSummary {
        let n = days.len().max(1) as f64;
        DaysSummary {
            days: days.len(),
            mean_cost_k: days.iter().map(|d| d.cost_k).sum::<f64>() / n,
            mean_vvr: days.iter().map(|d| d.vvr_mean).sum::<f64>() / n,
            max_vvr: days.iter().map(|d| d.vvr_mean).fold(0.0, f64::max),
            mean_bvr: days.iter().map(|d| d.bvr_mean).sum::<f64>() / n,
            voltage_violations: days.iter().map(|d| u64::from(d.voltage_violations)).sum(),
            pf_failures: days.iter().map(|d| u64::from(d.pf_failures)).sum(),
        }
    }
}

/// The safety figures of one converged step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct StepSafety {
    pub vvr: f64,
    pub bvr: f64,
    pub voltage_violations: u32,
    pub branch_violations: u32,
    pub min_vm_pu: f64,
    pub max_vm_pu: f64,
}

/// Accumulates [`DayMetrics`] step by step without allocating.
#[derive(Clone, Debug, Default)]
pub(crate) struct MetricsAcc {
    pub cost_k: f64,
    vvr_sum: f64,
    bvr_sum: f64,
    converged_steps: usize,
    pub voltage_violations: u32,
    pub branch_violations: u32,
    min_vm: (f64, usize, usize),
    max_vm: (f64, usize, usize),
    pub steps: usize,
    pub pf_failures: u32,
}

impl MetricsAcc {
    pub fn reset(&mut self) {
        *self = MetricsAcc {
            min_vm: (f64::INFINITY, 0, 0),
            max_vm: (f64::NEG_INFINITY, 0, 0),
            ..MetricsAcc::default()
        };
    }

    /// Records a converged step; returns the step's figures.
    #[allow(clippy::too_many_arguments)]
    pub fn record(
        &mut self,
        step: usize,
        cost_k: f64,
        vm_pu: &[f64],
        s_mva: &[f64],
        v_min_pu: f64,
        v_max_pu: f64,
        s_max_mva: f64,
    ) -> StepSafety {
        let nv = voltage_violations(vm_pu, v_min_pu, v_max_pu);
        let nb = branch_violations(s_mva, s_max_mva);
        let step_vvr = if vm_pu.is_empty() {
            0.0
        } else {
            f64::from(nv) / vm_pu.len() as f64
        };
        let step_bvr = if s_mva.is_empty() {
            0.0
        } else {
            f64::from(nb) / s_mva.len() as f64
        };
        self.cost_k += cost_k;
        self.vvr_sum += step_vvr;
        self.bvr_sum += step_bvr;
        self.voltage_violations += nv;
        self.branch_violations += nb;
        let (mut lo, mut hi) = ((f64::INFINITY, 0), (f64::NEG_INFINITY, 0));
        for (i, &v) in vm_pu.iter().enumerate() {
            if v < lo.0 {
                lo = (v, i);
            }
            if v > hi.0 {
                hi = (v, i);
            }
        }
        if lo.0 < self.min_vm.0 {
            self.min_vm = (lo.0, lo.1, step);
        }
        if hi.0 > self.max_vm.0 {
            self.max_vm = (hi.0, hi.1, step);
        }
        self.converged_steps += 1;
        self.steps += 1;
        StepSafety {
            vvr: step_vvr,
            bvr: step_bvr,
            voltage_violations: nv,
            branch_violations: nb,
            min_vm_pu: lo.0,
            max_vm_pu: hi.0,
        }
    }

    /// Records a step whose power flow failed (cost only: there are no voltages).
    pub fn record_failure(&mut self, cost_k: f64) {
        self.cost_k += cost_k;
        self.steps += 1;
        self.pf_failures += 1;
    }

    /// The summary; `bus_number(i)` maps a bus index to its case number.
    pub fn summary(&self, day: String, bus_number: impl Fn(usize) -> u32) -> DayMetrics {
        let n = self.converged_steps.max(1) as f64;
        let (min_v, min_i, min_s) = self.min_vm;
        let (max_v, max_i, max_s) = self.max_vm;
        let none = self.converged_steps == 0;
        DayMetrics {
            day,
            cost_k: self.cost_k,
            vvr_mean: self.vvr_sum / n,
            bvr_mean: self.bvr_sum / n,
            voltage_violations: self.voltage_violations,
            branch_violations: self.branch_violations,
            // Before any converged step there is no voltage: report 0 rather than ±∞
            // (JSON has no infinity).
            min_vm_pu: if none { 0.0 } else { min_v },
            min_vm_bus: if none { 0 } else { bus_number(min_i) },
            min_vm_step: min_s,
            max_vm_pu: if none { 0.0 } else { max_v },
            max_vm_bus: if none { 0 } else { bus_number(max_i) },
            max_vm_step: max_s,
            steps: self.steps,
            pf_failures: self.pf_failures,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vvr_bvr_on_a_constructed_vector() {
        // 10 buses: slack 1.0, two below 0.95, one above 1.05, two exactly on the limits.
        let vm = [1.0, 0.97, 0.949, 0.93, 1.051, 0.95, 1.05, 1.0, 0.99, 0.96];
        assert_eq!(voltage_violations(&vm, 0.95, 1.05), 3);
        assert!((vvr(&vm, 0.95, 1.05) - 0.3).abs() < 1e-15);
        let s = [4.0, 5.0, 5.0001, 7.0];
        assert_eq!(branch_violations(&s, 5.0), 2);
        assert_eq!(bvr(&s, 5.0), 0.5);
        assert_eq!(vvr(&[], 0.95, 1.05), 0.0);
    }

    #[test]
    fn day_aggregates() {
        let mut acc = MetricsAcc::default();
        acc.reset();
        let f0 = acc.record(
            0,
            1.5,
            &[1.0, 0.94, 0.96, 0.93],
            &[1.0, 6.0],
            0.95,
            1.05,
            5.0,
        );
        assert_eq!(
            (f0.vvr, f0.bvr, f0.voltage_violations, f0.branch_violations),
            (0.5, 0.5, 2, 1)
        );
        assert_eq!((f0.min_vm_pu, f0.max_vm_pu), (0.93, 1.0));
        acc.record(
            1,
            0.5,
            &[1.0, 0.99, 1.06, 0.97],
            &[1.0, 2.0],
            0.95,
            1.05,
            5.0,
        );
        acc.record_failure(0.25);
        let m = acc.summary("2016-02-04".into(), |i| i as u32 + 1);
        assert_eq!(m.cost_k, 2.25);
        assert_eq!(m.voltage_violations, 3);
        assert_eq!(m.branch_violations, 1);
        assert!((m.vvr_mean - 0.375).abs() < 1e-15); // (0.5 + 0.25) / 2 converged steps
        assert!((m.bvr_mean - 0.25).abs() < 1e-15);
        assert_eq!((m.min_vm_pu, m.min_vm_bus, m.min_vm_step), (0.93, 4, 0));
        assert_eq!((m.max_vm_pu, m.max_vm_bus, m.max_vm_step), (1.06, 3, 1));
        assert_eq!((m.steps, m.pf_failures), (3, 1));
    }
}
