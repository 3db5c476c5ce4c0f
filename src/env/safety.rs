//! The hook through which penalty functions enter the final reward (eq. 24).
//!
//! `r' = β_r · r − (Σ_i β_V C_V(V_i)) / |N| − (Σ_ij β_brch C_brch(S_ij)) / |E|`:
//! the environment passes the voltages of all buses and the loadings of all in-service
//! branches; an implementation returns the two sums (its own β included), and the
//! environment divides by the counts.

/// Penalty functions supplied from outside the environment.
pub trait SafetyPenalty: Send + Sync {
    /// `Σ_i β_V C_V(V_i)` over the given voltages (pu).
    fn voltage_sum(&self, vm_pu: &[f64]) -> f64;
    /// `Σ_ij β_brch C_brch(S_ij)` over the given branch loadings (MVA).
    fn branch_sum(&self, s_mva: &[f64]) -> f64;
}

/// Penalty functions given as two closures of one value (for tests and quick studies).
pub struct FnPenalty<V, B>(pub V, pub B)
where
    V: Fn(f64) -> f64,
    B: Fn(f64) -> f64;

impl<V, B> SafetyPenalty for FnPenalty<V, B>
where
    V: Fn(f64) -> f64 + Send + Sync,
    B: Fn(f64) -> f64 + Send + Sync,
{
    fn voltage_sum(&self, vm_pu: &[f64]) -> f64 {
        vm_pu.iter().map(|&v| (self.0)(v)).sum()
    }
    fn branch_sum(&self, s_mva: &[f64]) -> f64 {
        s_mva.iter().map(|&s| (self.1)(s)).sum()
    }
}

/// No penalty at all (r' = β_r · r).
pub struct NoPenalty;

impl SafetyPenalty for NoPenalty {
    fn voltage_sum(&self, _vm_pu: &[f64]) -> f64 {
        0.0
    }
    fn branch_sum(&self, _s_mva: &[f64]) -> f64 {
        0.0
    }
}

/// A penalty design from the formula language: `sum` evaluates the compiled program on
/// every value without allocating.
impl SafetyPenalty for crate::penalty::CompiledDesign {
    fn voltage_sum(&self, vm_pu: &[f64]) -> f64 {
        self.voltage.sum(vm_pu)
    }
    fn branch_sum(&self, s_mva: &[f64]) -> f64 {
        self.branch.sum(s_mva)
    }
}
