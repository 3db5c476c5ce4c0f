//! rl2: safe reinforcement learning for the energy management of active distribution
//! networks, with safety penalty functions designed and refined by a language model
//! (the RL2 mechanism of Yang, Lin, Liu and Wu).
//!
//! Module tree (arrows point down; see DESIGN.md in the repository):
//!
//! | module | owns |
//! | --- | --- |
//! | [`grid`] | MATPOWER reader, per-unit network, Ybus, Newton–Raphson power flow |
//! | [`penalty`] | the penalty-formula language, self-verification, the JSON design schema |
//! | [`env`] | scenarios, profiles, devices, the MDP (reward, penalties, VVR/BVR) |
//! | [`nn`] | dense f32 matrices, reverse-mode autodiff, MLP, Adam |
//! | [`sac`] | soft actor-critic, replay buffer, training loop, checkpoints |
//! | [`llm`] | prompt templates, the `Designer` trait and its backends |
//! | [`refine`] | the RL2 loop (Algorithm 1), persistence and resume |
//! | [`baseline`] | the DistFlow MISOCP, solver files, AC re-evaluation |
//! | [`report`] | Table III and the figures |
//! | [`cli`] | the command line |

pub mod atomic;
pub mod baseline;
pub mod cli;
pub mod env;
pub mod grid;
pub mod llm;
pub mod mpc;
pub mod nn;
pub mod paper;
pub mod penalty;
pub mod refine;
pub mod report;
pub mod sac;

/// The version recorded in every result file.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
