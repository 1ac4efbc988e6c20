//! Beyond "converged or not", on the same residual/Jacobian pair as the solver: mobility
//! (rank, degrees of freedom, redundant equations, idle coordinates, distance to singularity) and
//! kinematic sensitivity `dx/db = -J_x+ J_b` of the free unknowns to a design parameter.

use nalgebra::{DMatrix, DVector};

use crate::kinematics::{jacobian, residual, Workspace};
use crate::model::{Design, Mechanism};
use crate::params::{self, Param, Unknown};

/// The mobility of a configuration with respect to some unknowns (usually all joint coordinates).
#[derive(Clone, Debug, PartialEq)]
pub struct Mobility {
    /// Independent constraint equations: the numerical rank of the Jacobian.
    pub rank: usize,
    pub equations: usize,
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
pub fn mobility(model: &Mechanism, ws: &mut Workspace, design: &Design, free: &[Param], rank_tolerance: f64) -> Mobility {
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
        smallest_nonzero_singular_value: sv.iter().copied().filter(|s| *s > cut).fold(f64::INFINITY, f64::min).min(smax),
    }
}

/// Sensitivity of the free unknowns to a design parameter at an assembled `design`:
/// `dx/db = -J_x+ J_b` (minimum-norm where the mechanism is mobile). Rows: the free unknowns,
/// columns: the parameter's components (for frames: a virtual rotation about the body axis).
/// The parameter itself is held (left out of the free unknowns if it is among them).
pub fn sensitivity(model: &Mechanism, ws: &mut Workspace, design: &Design, free: &[Param], of: Param, rank_tolerance: f64) -> (Vec<String>, DMatrix<f64>) {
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

/// The branch (assembly mode) of a configuration, per independent block of loops: the sign of
/// the determinant of a square part of the Jacobian (the dependent coordinates and independent
/// equations, chosen by column and row pivoting where it is computed). A change of sign along a
/// path means the path went through a singular configuration into another assembly mode.
#[derive(Clone, Debug, PartialEq)]
pub struct Branch {
    /// Rows (cut equations) and columns (indices into the unknowns of `free`).
    pub rows: Vec<usize>,
    pub cols: Vec<usize>,
    pub sign: f64,
}

/// Greedy pivoting: the `k` columns of `m` that are most independent (Gram-Schmidt on the
/// largest remaining column).
fn pivot_columns(m: &DMatrix<f64>, k: usize) -> Vec<usize> {
    let mut rest = m.clone();
    let mut chosen = Vec::new();
    for _ in 0..k {
        let Some((best, norm)) = (0..rest.ncols())
            .filter(|c| !chosen.contains(c))
            .map(|c| (c, rest.column(c).norm()))
            .max_by(|a, b| a.1.total_cmp(&b.1))
        else {
            break;
        };
        if norm == 0.0 {
            break;
        }
        chosen.push(best);
        let q = rest.column(best) / norm;
        for c in 0..rest.ncols() {
            let p = q.dot(&rest.column(c));
            let mut col = rest.column_mut(c);
            col.axpy(-p, &q, 1.0);
        }
    }
    chosen.sort_unstable();
    chosen
}

/// The branch signature of `design` for every block of loops (see [`Branch`]).
pub fn branch_signature(model: &Mechanism, ws: &mut Workspace, design: &Design, free: &[Param], rank_tolerance: f64) -> Vec<Branch> {
    let us = params::unknowns(model, free);
    residual(model, design, ws);
    jacobian(model, ws, &us);
    let j = ws.jacobian.clone();
    let blocks = crate::solver::Blocks::new(model, &us);
    blocks
        .iter()
        .map(|(cuts, cols)| {
            let rows: Vec<usize> = cuts
                .iter()
                .flat_map(|&c| model.cuts[c].row..model.cuts[c].row + model.cuts[c].equations.len())
                .collect();
            let sub = j.select_rows(rows.iter()).select_columns(cols.iter());
            let sv = singular_values(&sub);
            let smax = sv.iter().copied().fold(0.0, f64::max);
            let k = sv.iter().filter(|s| **s > rank_tolerance * smax).count();
            let pc = pivot_columns(&sub, k);
            let pr = pivot_columns(&sub.transpose(), k);
            let square = sub.select_rows(pr.iter()).select_columns(pc.iter());
            Branch {
                rows: pr.iter().map(|&r| rows[r]).collect(),
                cols: pc.iter().map(|&c| cols[c]).collect(),
                sign: square.determinant().signum(),
            }
        })
        .collect()
}

/// Whether `design` is on another branch than `reference` (same rows and columns), per block.
pub fn branch_changed(model: &Mechanism, ws: &mut Workspace, design: &Design, free: &[Param], reference: &[Branch]) -> Vec<bool> {
    let us = params::unknowns(model, free);
    residual(model, design, ws);
    jacobian(model, ws, &us);
    reference
        .iter()
        .map(|b| {
            let square = ws.jacobian.select_rows(b.rows.iter()).select_columns(b.cols.iter());
            square.determinant().signum() != b.sign
        })
        .collect()
}

/// What to tell the designer when a design is on another branch than a reference: which loops
/// (named by their cut joints) changed assembly mode. `None` when none did.
pub fn branch_note(model: &Mechanism, reference: &[Branch], changed: &[bool]) -> Option<String> {
    let loops: Vec<&str> = reference
        .iter()
        .zip(changed)
        .filter(|(_, c)| **c)
        .flat_map(|(b, _)| {
            model.cuts.iter().filter(|c| b.rows.iter().any(|r| (c.row..c.row + c.equations.len()).contains(r)))
        })
        .map(|c| model.joints[c.joint].name.as_str())
        .collect();
    (!loops.is_empty()).then(|| format!("the loop(s) closed by {} are in another assembly mode", loops.join(", ")))
}

/// Largest number of coordinates for which the dense analyses (mobility, the branch signature,
/// sensitivities: an SVD of the whole Jacobian) are made where a caller has not asked for them
/// (`solve --json`, the node's design status) or accepted where it has (the node's Analyze).
pub const MOBILITY_MAX_UNKNOWNS: usize = 400;

/// The joint-coordinate branch signature of `design` (the reference the CLI and the node compare
/// results with), for mechanisms small enough for the dense analysis: `None` above
/// [`MOBILITY_MAX_UNKNOWNS`] coordinates.
pub fn coordinate_branch(model: &Mechanism, ws: &mut Workspace, design: &Design, rank_tolerance: f64) -> Option<Vec<Branch>> {
    (model.nq <= MOBILITY_MAX_UNKNOWNS).then(|| {
        let q = params::group(model, "q").unwrap_or_default();
        branch_signature(model, ws, design, &q, rank_tolerance)
    })
}

/// Whether `design` left the [`coordinate_branch`] `reference`, and the [`branch_note`] saying
/// which loops did.
pub fn left_branch(model: &Mechanism, ws: &mut Workspace, design: &Design, reference: &[Branch]) -> (bool, Option<String>) {
    let q = params::group(model, "q").unwrap_or_default();
    let changed = branch_changed(model, ws, design, &q, reference);
    (changed.iter().any(|c| *c), branch_note(model, reference, &changed))
}

/// The smallest change of the design parameters `free` (usually the attachment vectors) that
/// makes `closest` assemble: the minimum-norm Newton iteration on them alone, from the closest
/// configuration a failed solve returned. The outcome's design is the suggested design.
pub fn nearest_feasible(model: &Mechanism, ws: &mut crate::SolverWorkspace, closest: &Design, free: &[Param], opts: &crate::SolveOptions) -> crate::Outcome {
    crate::solver::solve(model, ws, closest, &[], free, opts)
}

/// [`nearest_feasible`] over the attachment vectors a request did not set (`held` are the
/// parameters it set), with the vectors it moved and their suggested values: what the CLI and
/// the node tell the designer to change.
pub fn nearest_feasible_attachments(
    model: &Mechanism,
    ws: &mut crate::SolverWorkspace,
    closest: &Design,
    held: &[Param],
    opts: &crate::SolveOptions,
) -> crate::Result<(crate::Outcome, Vec<(Param, nalgebra::Vector3<f64>)>)> {
    let free = params::free_params(model, &["s".to_string()], held)?;
    let nf = nearest_feasible(model, ws, closest, &free, opts);
    let moved = free
        .iter()
        .filter_map(|p| match (params::get(model, closest, *p), params::get(model, &nf.design, *p)) {
            (params::Value::Vector(a), params::Value::Vector(b)) if (b - a).norm() > 1e-12 => Some((*p, b)),
            _ => None,
        })
        .collect();
    Ok((nf, moved))
}
