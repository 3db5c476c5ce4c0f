//! The distribution network and its AC power flow.
//!
//! * `case.rs` lexes MATPOWER case files (format 2); `import.rs` turns the matrices
//!   into a [`Network`] (`network.rs`: MW, MVAr, per-unit impedances on `base_mva`,
//!   [`BusId`] as written in the case, [`BusIdx`] for arrays) and checks it (one slack,
//!   known buses, every bus reached from the slack).
//! * `ybus.rs` builds the bus admittance matrix Y (π branch model with tap ratio, phase
//!   shift and line charging; bus shunts), sparse, once per network.
//! * [`PowerFlow`] (`newton.rs`) solves the polar Newton–Raphson power flow: unknowns
//!   θ_i (all non-slack buses) and |V_i| (PQ buses); each iteration solves J Δx = −F
//!   (`jacobian.rs` gives F and J, with J checked against finite differences in tests)
//!   by the no-fill leaves-to-root block elimination on radial feeders (`radial.rs`) or
//!   faer's sparse LU on meshed networks (`lu.rs`); results (`flows.rs`) are the bus
//!   voltages, branch flows at both ends, losses and the slack injection P0 + jQ0;
//!   `sensitivity.rs` gives ∂|V|, ∂θ and ∂(branch loading) per MW or MVAr injected at
//!   a bus, from the Jacobian of the solution (for the safety shield).
//!
//! Inside, everything is per unit; every public quantity is in MW, MVAr, MVA or pu.

mod case;
mod error;
mod flows;
mod import;
mod jacobian;
mod lu;
mod network;
mod newton;
mod radial;
mod sensitivity;
mod ybus;

pub use error::GridError;
pub use flows::BranchFlow;
pub use network::{Branch, Bus, BusId, BusIdx, BusKind, CaseRead, Gen, Network};
pub use newton::{Convergence, LinearSolver, PfOptions, PowerFlow, Start};
pub use sensitivity::{Injection, InjectionSensitivity};
