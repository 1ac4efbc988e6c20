//! Beyond "converged or not", on the same residual/Jacobian pair as the solver: mobility
//! (rank, degrees of freedom, redundant equations, idle coordinates, distance to singularity) and
//! kinematic sensitivity `dx/db = -J_x+ J_b` of the free unknowns to a design parameter.

use nalgebra::{DMatrix, DVector};

use crate::kinematics::{Workspace, jacobian, residual};
use crate::model::{Design, Mechanism};
use crate::params::{self, Param, Unknown};

/// The mobility of a configuration with respect to some unknowns (usually all joint coordinates).
#[derive(Clone, Debug, PartialEq)]
pub struct Mobility {
    /// Independent constraint equations: the numerical rank of the Jacobian.
    pub rank: usize,
    /// Rows of the Jacobian: the cut-joint equations.
    pub equations: usize,
    /// Columns of the Jacobian: the free unknowns.
    pub unknowns: usize,
    /// Degrees of freedom: unknowns - rank.
    pub dof: usize,
    /// Redundant equations: equations - rank (an overconstrained loop).
    pub redundant: usize,
    /// Unknowns whose column is zero: they move without touching any cut joint.
    pub idle: Vec<String>,
    /// Degrees of freedom left when the idle unknowns are taken away (0: a structure).
    pub dof_without_idle: usize,
    /// Smallest singular value of the Jacobian (0 when rank deficient): the distance to a
    /// singular configuration.
    pub smallest_singular_value: f64,
    /// The largest singular value of the Jacobian.
    pub largest_singular_value: f64,
    /// Smallest singular value above the rank cut (0 when the Jacobian is zero): where the
    /// Jacobian is rank-deficient by construction (an overconstrained linkage such as
    /// Bennett's), the distance of the directions it does constrain to a singularity.
    pub smallest_nonzero_singular_value: f64,
}

/// Name of one scalar unknown: `R41.q`, `U12.q[1]`, `S23.s_parent[2]`.
pub fn unknown_name(model: &Mechanism, u: &Unknown) -> String {
    let j = &model.joints[u.joint];
    let single = u.field == params::Field::Q && j.nq() == 1;
    if single { format!("{}.q", j.name) } else { format!("{}.{}[{}]", j.name, u.field.name(), u.component) }
}

fn singular_values(j: &DMatrix<f64>) -> DVector<f64> {
    if j.nrows() == 0 || j.ncols() == 0 {
        return DVector::zeros(0);
    }
    j.clone().svd(false, false).singular_values
}

/// Mobility at `design` with respect to `free` (relative rank tolerance as the solver's).
pub fn mobility(
    model: &Mechanism,
    ws: &mut Workspace,
    design: &Design,
    free: &[Param],
    rank_tolerance: f64,
) -> Mobility {
    let us = params::unknowns(model, free);
    residual(model, design, ws);
    jacobian(model, ws, &us);
    let j = ws.jacobian.clone();
    let sv = singular_values(&j);
    let smax = sv.iter().copied().fold(0.0, f64::max);
    let cut = rank_tolerance * smax.max(f64::MIN_POSITIVE);
    let rank = sv.iter().filter(|s| **s > cut).count();
    let idle_cols: Vec<usize> = (0..j.ncols()).filter(|&c| j.column(c).norm() <= cut).collect();
    let busy: Vec<usize> = (0..j.ncols()).filter(|c| !idle_cols.contains(c)).collect();
    let reduced = j.select_columns(busy.iter());
    let rank_reduced = singular_values(&reduced).iter().filter(|s| **s > cut).count();
    let full = j.nrows().min(j.ncols());
    let smallest = if rank < full || full == 0 { 0.0 } else { sv.iter().copied().fold(f64::INFINITY, f64::min) };
    Mobility {
        rank,
        equations: j.nrows(),
        unknowns: j.ncols(),
        dof: j.ncols() - rank,
        redundant: j.nrows() - rank,
        idle: idle_cols.iter().map(|&c| unknown_name(model, &us[c])).collect(),
        dof_without_idle: busy.len() - rank_reduced,
        smallest_singular_value: smallest,
        largest_singular_value: smax,
        smallest_nonzero_singular_value: sv
            .iter()
            .copied()
            .filter(|s| *s > cut)
            .fold(f64::INFINITY, f64::min)
            .min(smax),
    }
}

/// Sensitivity of the free unknowns to a design parameter at an assembled `design`:
/// `dx/db = -J_x+ J_b` (minimum-norm where the mechanism is mobile). Rows: the free unknowns,
/// columns: the parameter's components (for frames: a virtual rotation about the body axis).
/// The parameter itself is held (left out of the free unknowns if it is among them).
pub fn sensitivity(
    model: &Mechanism,
    ws: &mut Workspace,
    design: &Design,
    free: &[Param],
    of: Param,
    rank_tolerance: f64,
) -> (Vec<String>, DMatrix<f64>) {
    let free: Vec<Param> = free.iter().copied().filter(|p| *p != of).collect();
    let ux = params::unknowns(model, &free);
    let ub = params::unknowns(model, &[of]);
    residual(model, design, ws);
    jacobian(model, ws, &ub);
    let jb = ws.jacobian.clone();
    jacobian(model, ws, &ux);
    let jx = ws.jacobian.clone();
    let mut out = DMatrix::zeros(ux.len(), ub.len());
    for c in 0..ub.len() {
        let col = crate::solver::min_norm_step(&jx, &jb.column(c).into_owned(), rank_tolerance);
        out.set_column(c, &col);
    }
    (ux.iter().map(|u| unknown_name(model, u)).collect(), out)
}

/// Largest number of coordinates for which the dense analyses (mobility, the mode signature,
/// sensitivities: an SVD of the whole Jacobian) are made where a caller has not asked for them
/// (`solve --json`, the node's design status) or accepted where it has (the node's Analyze).
pub const MOBILITY_MAX_UNKNOWNS: usize = 400;
