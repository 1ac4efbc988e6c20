//! `reassembly`: re-assembles closed-loop mechanisms after a design change, by the cut-joint
//! method of "A Variational Approach for the Design of the Spatial Four-Bar Mechanism".
//!
//! - [`model`]: the immutable mechanism (graph, spanning tree, cut joints, loops) and the
//!   [`Design`] values a change may move;
//! - [`kinematics`]: the [`Workspace`] and the two primitives, the residual of the cut-joint
//!   constraints and its joint-space Jacobian (including the design variables);
//! - [`params`]: named parameters, free unknowns, design changes;
//! - [`solver`]: Newton with the Moore-Penrose step, continuation for large changes.

pub mod analysis;
pub mod error;
pub mod generate;
pub mod import;
pub mod kinematics;
pub mod model;
pub mod paper;
pub mod params;
pub mod render;
pub mod report;
pub mod ros;
pub mod rotation;
pub mod solver;
pub mod state;

pub use error::{Error, Result};
pub use kinematics::Workspace;
pub use model::{Design, Mechanism};
pub use params::{Change, Param};
pub use solver::{solve, Outcome, Report, SolveOptions};

/// The paper's spatial four-bar (Table 1, Eqs. 52-56), the default mechanism.
pub const SPATIAL_FOURBAR_YAML: &str = include_str!("../config/spatial_fourbar.yaml");
