//! What the shield tells about one proposed action: why it stepped in, with which
//! devices, and what the correction moved and cost.

use serde::Serialize;

/// The device groups, in the order the shield frees them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ShieldStage {
    /// Reactive power of the PV inverters and the DGs.
    Reactive,
    /// … and the DGs' active power.
    DgActive,
    /// … and the batteries' power.
    Battery,
}

impl ShieldStage {
    pub const ALL: [ShieldStage; 3] = [
        ShieldStage::Reactive,
        ShieldStage::DgActive,
        ShieldStage::Battery,
    ];
}

/// The worst violation of the proposed action.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ShieldReason {
    Undervoltage {
        bus: u32,
        vm_pu: f64,
    },
    Overvoltage {
        bus: u32,
        vm_pu: f64,
    },
    BranchOverload {
        from_bus: u32,
        to_bus: u32,
        s_mva: f64,
    },
    /// The proposal's power flow did not converge.
    PowerFlowFailed,
    /// Safe now, but after the next step's assumed load rise the lowest voltage the
    /// DGs' ramp could still recover would be `vm_next_pu` at `bus`.
    RampReserve {
        bus: u32,
        vm_next_pu: f64,
    },
}

/// What the shield did with one proposed action.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ShieldDecision {
    /// The applied action differs from the proposal (beyond the equipment clipping).
    pub intervened: bool,
    /// The applied action's power flow is inside every limit.
    pub safe: bool,
    /// The applied action leaves the ramp reserve of the module doc (true when the
    /// reserve is off).
    pub reserve_met: bool,
    pub reason: Option<ShieldReason>,
    /// The stage that found the applied action (None without intervention).
    pub stage: Option<ShieldStage>,
    /// ‖applied − proposal‖₂ in the action space, after the equipment clipping.
    pub action_distance: f64,
    /// Step cost of the applied action minus that of the proposal, k.
    pub cost_change_k: f64,
    /// Power flows solved for this decision.
    pub power_flows: usize,
}
