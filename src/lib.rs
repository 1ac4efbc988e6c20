//! `reassembly`: re-assembles closed-loop mechanisms after a design change, by the cut-joint
//! method of "A Variational Approach for the Design of the Spatial Four-Bar Mechanism".
//!
//! - [`model`]: the immutable mechanism (graph, spanning tree, cut joints, loops) and the
//!   [`Design`] values a change may move;
//! - [`kinematics`]: the [`Workspace`] an evaluation writes and the two primitives, the residual
//!   of the cut-joint constraints and its joint-space Jacobian (including the design variables);
//! - [`params`]: named parameters, free unknowns, design changes;
//! - [`solver`]: Newton with the Moore-Penrose step, continuation for large changes, over a
//!   [`SolverWorkspace`] (the kinematics' workspace and the solver's own memory);
//! - [`analysis`]: mobility and sensitivities;
//! - [`modes`]: every assembly mode of a design, solving in one, telling which loops changed,
//!   the nearest feasible design of one that does not assemble;
//! - [`reassemble`]: one request from start to answer, the pipeline the CLI and the node share;
//! - [`import`]: SDFormat and URDF in, and the re-assembled design written back;
//! - [`ros`]: the ROS 2 node's messages and its request handler, [`ros::NodeCore`], without DDS
//!   (the node itself, `ros::node`, with the default feature `ros`).
//!
//! The paper's change of Table 2 (column 4): the spatial four-bar assembled, the attachment
//! vector s'23 moved to (0, -10, 0), and the joint coordinates solved again.
//!
//! ```
//! use reassembly::{params, solver, Change, Mechanism, SolveOptions, SolverWorkspace};
//!
//! let model = Mechanism::from_yaml(reassembly::SPATIAL_FOURBAR_YAML)?;
//! let mut ws = SolverWorkspace::new(&model);
//! let opts = SolveOptions::default();
//! let assembled = solver::assemble(&model, &mut ws, &opts);
//! assert!(assembled.report.converged);
//!
//! let (change, _warning) = Change::parse(&model, "S23.s_parent", &[0.0, -10.0, 0.0])?;
//! let free = params::group(&model, "q").unwrap_or_default();
//! let out = reassembly::solve(&model, &mut ws, &assembled.design, &[change], &free, &opts);
//! assert!(out.report.converged && out.report.residual_norm <= opts.tolerance);
//!
//! // The crank R41 turns to about 29 degrees (the paper's Table 2: 28.9745).
//! let r41 = model.q_of(&out.design, model.joint_index("R41").unwrap())[0];
//! assert!((r41.to_degrees() - 29.0).abs() < 0.1);
//! # Ok::<(), reassembly::Error>(())
//! ```
//!
//! Features: `cli` (the `reassembly` command) and `ros` (the node over DDS), both default; a
//! user of the library alone takes `default-features = false` and builds no DDS.
#![warn(missing_docs)]

pub mod analysis;
pub mod error;
pub mod generate;
pub mod import;
pub mod kinematics;
pub mod model;
pub mod modes;
pub mod paper;
pub mod params;
pub mod reassemble;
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
pub use solver::{Outcome, Report, SolveOptions, SolverWorkspace, solve};

/// The paper's spatial four-bar (Table 1, Eqs. 52-56), the default mechanism.
pub const SPATIAL_FOURBAR_YAML: &str = include_str!("../config/spatial_fourbar.yaml");
