//! What to change so that a design with no assembly assembles: the closest configurations of
//! the design, and from each the smallest move of the parameters a request did not set that
//! closes it.

use super::{Block, ModeOptions, Uniform, extent};
use crate::kinematics::Workspace;
use crate::model::{Design, Mechanism};
use crate::params::{self, Field, Param};

/// The smallest change of the design parameters `free` (usually the attachment vectors) that
/// makes `closest` assemble: the minimum-norm Newton iteration on them alone, from the closest
/// configuration a failed solve returned. The outcome's design is the suggested design.
pub fn nearest_feasible(
    model: &Mechanism,
    ws: &mut crate::SolverWorkspace,
    closest: &Design,
    free: &[Param],
    opts: &crate::SolveOptions,
) -> crate::Outcome {
    crate::solver::solve(model, ws, closest, &[], free, opts)
}

/// [`nearest_feasible`] over the parameter groups `groups` (`s`: attachment vectors, `p`: joint
/// frames) a request did not set (`held` are the parameters it set), with the parameters it
/// moved and their suggested values: what the CLI and the node tell the designer to change.
pub fn nearest_feasible_in(
    model: &Mechanism,
    ws: &mut crate::SolverWorkspace,
    closest: &Design,
    groups: &[&str],
    held: &[Param],
    opts: &crate::SolveOptions,
) -> crate::Result<(crate::Outcome, Vec<(Param, params::Value)>)> {
    let groups: Vec<String> = groups.iter().map(|g| g.to_string()).collect();
    let free = params::free_params(model, &groups, held)?;
    let nf = nearest_feasible(model, ws, closest, &free, opts);
    let moved = free
        .iter()
        .filter_map(|p| {
            let (a, b) = (params::get(model, closest, *p), params::get(model, &nf.design, *p));
            let apart = match (&a, &b) {
                (params::Value::Vector(a), params::Value::Vector(b)) => (b - a).norm(),
                (params::Value::Frame(a), params::Value::Frame(b)) => (b - a).norm(),
                _ => 0.0,
            };
            (apart > 1e-12).then_some((*p, b))
        })
        .collect();
    Ok((nf, moved))
}

/// The closest configurations of a design (local minima of `||Phi||` over the joint coordinates
/// `free`), one per distinct configuration the multi-start search of [`modes`](super::modes()) ends at, each
/// start that Newton does not close carried on to a minimum by Levenberg-Marquardt; smallest
/// residual first.
pub fn closest_configurations(
    model: &Mechanism,
    ws: &mut Workspace,
    design: &Design,
    free: &[Param],
    opts: &ModeOptions,
) -> Vec<(Design, f64)> {
    if free.iter().any(|p| p.field != Field::Q) {
        return Vec::new();
    }
    let unknowns = params::unknowns(model, free);
    let coordinates: Vec<usize> = unknowns.iter().map(|u| params::coordinate_index(model, u)).collect();
    let joints: Vec<usize> = (0..model.joints.len()).collect();
    let block = Block { model, rows: (0..model.nrows).collect(), unknowns, coordinates, joints };
    let extent = extent(design);
    let mut random = Uniform(opts.seed | 1);
    let mut found: Vec<(Design, f64, Vec<f64>)> = Vec::new();
    for start in 0..opts.starts.max(1) {
        let mut x = design.clone();
        if start > 0 {
            if opts.out_of_time() {
                break;
            }
            block.scatter(&mut x, design, extent, &mut random);
        }
        let r = if block.close(&mut x, ws, opts) { block.evaluate(&x, ws) } else { block.descend(&mut x, ws, opts) };
        if !r.is_finite() {
            continue;
        }
        let identity = block.identity(ws, extent);
        if !found.iter().any(|f| f.2.iter().zip(&identity).all(|(a, b)| (a - b).abs() <= 1e-4)) {
            found.push((x, r, identity));
        }
    }
    found.sort_by(|a, b| a.1.total_cmp(&b.1));
    found.into_iter().map(|(d, r, _)| (d, r)).collect()
}

/// What [`nearest_feasible_over_modes`] suggests.
#[derive(Clone, Debug)]
pub struct Suggestion {
    /// The assembled design with the suggested parameters.
    pub outcome: crate::Outcome,
    /// The groups it changed: `s` (attachment vectors), or `s,p` (and joint frames) when the
    /// attachment vectors alone cannot close the loops (a revolute cut's axis equations).
    pub groups: &'static str,
    /// The parameters it moved, with their suggested values.
    pub moved: Vec<(Param, params::Value)>,
    /// The size of the change: the norm of the attachment vectors' moves and the frames'
    /// rotation angles (radians) together.
    pub size: f64,
}

/// The smallest change of the design parameters a request did not set (`held` are those it
/// set) that makes a design with no assembly assemble: the first of [`feasible_designs`].
#[allow(clippy::too_many_arguments)]
pub fn nearest_feasible_over_modes(
    model: &Mechanism,
    ws: &mut crate::SolverWorkspace,
    closest: &Design,
    free: &[Param],
    held: &[Param],
    opts: &crate::SolveOptions,
    mode_opts: &ModeOptions,
    tries: usize,
) -> Option<Suggestion> {
    feasible_designs(model, ws, closest, free, held, opts, mode_opts, tries).into_iter().next()
}

/// The changes of the design parameters a request did not set (`held` are those it set) that
/// make a design with no assembly assemble, over its closest configurations: the solve's own
/// `closest` and the best `tries` others of [`closest_configurations`] over the joint
/// coordinates among `free`, each carried to closure by
/// [`nearest_feasible_in`](nearest_feasible_in), attachment vectors first, with
/// the joint frames too when those alone close from no configuration. Smallest first, one per
/// configuration that closed; empty when none did.
#[allow(clippy::too_many_arguments)]
pub fn feasible_designs(
    model: &Mechanism,
    ws: &mut crate::SolverWorkspace,
    closest: &Design,
    free: &[Param],
    held: &[Param],
    opts: &crate::SolveOptions,
    mode_opts: &ModeOptions,
    tries: usize,
) -> Vec<Suggestion> {
    let coordinates: Vec<Param> = free.iter().copied().filter(|p| p.field == Field::Q).collect();
    let mut candidates = vec![closest.clone()];
    candidates.extend(
        closest_configurations(model, &mut ws.kinematics, closest, &coordinates, mode_opts)
            .into_iter()
            .take(tries)
            .map(|c| c.0),
    );
    for groups in [&["s"][..], &["s", "p"][..]] {
        let mut found: Vec<Suggestion> = Vec::new();
        for c in &candidates {
            let Ok((outcome, moved)) = nearest_feasible_in(model, ws, c, groups, held, opts) else { continue };
            if !outcome.report.converged {
                continue;
            }
            let size = moved
                .iter()
                .map(|(p, v)| match (params::get(model, closest, *p), v) {
                    (params::Value::Vector(a), params::Value::Vector(b)) => (b - a).norm_squared(),
                    (params::Value::Frame(a), params::Value::Frame(b)) => {
                        nalgebra::Rotation3::from_matrix_unchecked(a.transpose() * b).angle().powi(2)
                    }
                    _ => 0.0,
                })
                .sum::<f64>()
                .sqrt();
            found.push(Suggestion { outcome, groups: if groups.len() == 1 { "s" } else { "s,p" }, moved, size });
        }
        if !found.is_empty() {
            // A stable sort: of two moves of one size, the earlier candidate's first.
            found.sort_by(|a, b| a.size.total_cmp(&b.size));
            return found;
        }
    }
    Vec::new()
}
