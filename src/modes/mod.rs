//! Every assembly mode of a design: the configurations of the free joint coordinates that close
//! every loop, found block by block (loops that share no free coordinate are independent, so a
//! mechanism's modes are the products of its blocks' modes).
//!
//! The method is a multi-start Newton iteration per block: from the design itself and from
//! pseudo-random starts (angles uniform over the circle, lengths within the mechanism's extent),
//! the minimum-norm Newton step with a backtracking line search on the block's `||Phi||` (a step
//! is halved until it reduces the residual), so a start far from closure neither diverges nor
//! stops at Newton's normal non-monotone first steps. Converged configurations are told apart by
//! the configuration itself, angles compared on the circle and the block's idle coordinates (a
//! zero Jacobian column: a spin that touches no loop, such as a coupler between two spheres
//! turning about its own axis) left out. No determinant's sign enters: two modes are two
//! configurations. How complete the search was is reported (starts made, starts that converged,
//! the start at which the last new mode appeared); the counts are tested against mechanisms
//! whose modes are known in closed form.

use std::collections::{BTreeSet, BinaryHeap};
use std::f64::consts::PI;
use std::time::Instant;

use nalgebra::{DMatrix, DVector};

use crate::kinematics::{Workspace, jacobian, residual};
use crate::model::{Design, Mechanism};
use crate::params::{self, Field, Param, Unknown};
use crate::solver::{Blocks, min_norm_step};

mod feasible;
mod judge;
mod strategies;

pub use feasible::{
    Suggestion, closest_configurations, feasible_designs, nearest_feasible, nearest_feasible_in,
    nearest_feasible_over_modes,
};
pub use judge::{WALK_STEP, changed_loops, design_changes, mode_note};
pub use strategies::{Reached, solve_in_any_mode, solve_in_mode};

/// How the modes are searched for.
#[derive(Clone, Debug, PartialEq)]
pub struct ModeOptions {
    /// Starts per block, the design itself the first of them.
    pub starts: usize,
    /// Newton steps per start.
    pub max_iterations: usize,
    /// `||Phi||` of a block at which it counts as closed.
    pub tolerance: f64,
    /// Singular values below this fraction of the largest count as zero.
    pub rank_tolerance: f64,
    /// Seed of the pseudo-random starts: the same seed, the same search.
    pub seed: u64,
    /// Most modes of the whole mechanism listed (nearest first); the count is always complete.
    pub limit: usize,
    /// When the search stops making starts (the starts made so far are reported, the design
    /// itself always one of them): a request's time limit. `None`: no limit.
    pub deadline: Option<Instant>,
}

impl ModeOptions {
    /// The defaults, with a solve's rank tolerance, its tolerance where that is tighter than
    /// 1e-10 (modes are told apart by their configuration, so they close to 1e-10 at least), and
    /// the end of its time limit from now: a request's solve and its search for modes share it.
    pub fn for_solve(opts: &crate::SolveOptions) -> ModeOptions {
        ModeOptions {
            tolerance: opts.tolerance.min(1e-10),
            rank_tolerance: opts.rank_tolerance,
            deadline: opts.timeout.and_then(|t| Instant::now().checked_add(t)),
            ..ModeOptions::default()
        }
    }

    /// Whether the search is past its deadline.
    fn out_of_time(&self) -> bool {
        self.deadline.is_some_and(|d| Instant::now() >= d)
    }
}

impl Default for ModeOptions {
    fn default() -> Self {
        ModeOptions {
            starts: 64,
            max_iterations: 100,
            tolerance: 1e-10,
            rank_tolerance: 1e-9,
            seed: 0x5eed_1e55_ba5e_ba11,
            limit: 64,
            deadline: None,
        }
    }
}

/// The modes of one block of loops.
#[derive(Clone, Debug, PartialEq)]
pub struct LoopModes {
    /// Its cut joints (indices into `Mechanism::cuts`).
    pub cuts: Vec<usize>,
    /// Its free coordinates (indices into `Design::q`).
    pub coordinates: Vec<usize>,
    /// Of those, the idle ones (zero Jacobian column at the modes): left out of a mode's identity.
    pub idle: Vec<usize>,
    /// Each mode's values of `coordinates` (angles in (-pi, pi]), nearest to the design first.
    pub modes: Vec<Vec<f64>>,
    /// Each mode's distance from the design: the norm of the change of its coordinates not idle
    /// (angles the short way round).
    pub distances: Vec<f64>,
    /// Each mode's `||Phi||` over the block's equations.
    pub residuals: Vec<f64>,
    /// Starts made: [`ModeOptions::starts`], fewer when the deadline came first.
    pub starts: usize,
    /// Whether the deadline ended the search before all its starts were made.
    pub timed_out: bool,
    /// Starts that closed the block.
    pub converged_starts: usize,
    /// The start (0: the design itself) at which the last new mode was found.
    pub last_new_at: usize,
}

/// One assembly of the whole mechanism.
#[derive(Clone, Debug)]
pub struct Mode {
    /// The configuration (the design with the modes' coordinates).
    pub design: Design,
    /// `||Phi||` of the whole mechanism at `design`.
    pub residual_norm: f64,
    /// The norm of the change from the design searched from, over the coordinates not idle.
    pub distance: f64,
    /// The mode of each block (index into its [`LoopModes::modes`]).
    pub of_loop: Vec<usize>,
}

/// Every assembly mode of a design, per block and for the whole mechanism.
#[derive(Clone, Debug)]
pub struct Modes {
    /// Each block's modes.
    pub loops: Vec<LoopModes>,
    /// The assemblies of the whole mechanism, nearest first, at most [`ModeOptions::limit`].
    pub modes: Vec<Mode>,
    /// How many there are: the product of the blocks' counts (0 when a block has none).
    pub count: f64,
}

/// Why the modes could not be counted.
#[derive(Clone, Debug, PartialEq)]
pub enum ModeError {
    /// The free list has a parameter that is not a joint coordinate.
    NotCoordinates(String),
    /// A block still moves with its coordinates free: its modes are a continuum.
    Mobile {
        /// The block's cut joints.
        cuts: Vec<String>,
        /// Its degrees of freedom besides idle spins: how many more coordinates to hold.
        dof: usize,
    },
}

impl std::fmt::Display for ModeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ModeError::NotCoordinates(p) => {
                write!(f, "assembly modes are counted over joint coordinates only, and {p} is not one")
            }
            ModeError::Mobile { cuts, dof } => write!(
                f,
                "the loop(s) closed by {} move with these coordinates free ({dof} degree(s) of freedom besides idle spins): \
                 hold {dof} more coordinate(s) (leave them out of --free) to count their assembly modes",
                cuts.join(", ")
            ),
        }
    }
}

impl std::error::Error for ModeError {}

/// Pseudo-random numbers uniform in [0, 1) (xorshift64*).
struct Uniform(u64);

impl Uniform {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// `a` in (-pi, pi].
fn wrap(a: f64) -> f64 {
    let w = a.rem_euclid(2.0 * PI);
    if w > PI { w - 2.0 * PI } else { w }
}

/// One block's equations, coordinates and the memory of its iteration.
struct Block<'a> {
    model: &'a Mechanism,
    rows: Vec<usize>,
    unknowns: Vec<Unknown>,
    coordinates: Vec<usize>,
    /// The joints of its loops: its cut joints and the tree joints of their chains.
    joints: Vec<usize>,
}

/// The scale of lengths a search draws starts and compares joint points in: the sum of the
/// attachment vectors' lengths, at least 1.
fn extent(design: &Design) -> f64 {
    design.joints.iter().map(|j| j.s_parent.norm() + j.s_child.norm()).sum::<f64>().max(1.0)
}

impl<'a> Block<'a> {
    /// The block of the loops closed by `cuts`, moved by `unknowns` (joint coordinates).
    fn of_loops(model: &'a Mechanism, cuts: &[usize], unknowns: Vec<Unknown>) -> Block<'a> {
        let rows =
            cuts.iter().flat_map(|&c| model.cuts[c].row..model.cuts[c].row + model.cuts[c].equations.len()).collect();
        let coordinates = unknowns.iter().map(|u| params::coordinate_index(model, u)).collect();
        let mut joints: Vec<usize> = cuts
            .iter()
            .flat_map(|&c| {
                let cut = &model.cuts[c];
                std::iter::once(cut.joint)
                    .chain(cut.parent_chain.iter().copied())
                    .chain(cut.child_chain.iter().copied())
            })
            .collect();
        joints.sort_unstable();
        joints.dedup();
        Block { model, rows, unknowns, coordinates, joints }
    }

    /// A pseudo-random start: the block's angles over the circle, its lengths within `extent`
    /// of `design`'s.
    fn scatter(&self, x: &mut Design, design: &Design, extent: f64, random: &mut Uniform) {
        for &q in &self.coordinates {
            x.q[q] = if self.model.angles[q] {
                PI * (2.0 * random.next() - 1.0)
            } else {
                design.q[q] + extent * (2.0 * random.next() - 1.0)
            };
        }
    }

    /// What tells a closure of the block apart from another, at the design last evaluated: the
    /// global joint origins on both sides of its joints (over `extent`) and the global axes of
    /// its tree joints' coordinates, spheres' apart (their angles are one of two
    /// representations of a rotation, and their motion is any). Idle coordinates change none of
    /// them where they are idle: they turn the bodies about lines through these points.
    fn identity(&self, ws: &Workspace, extent: f64) -> Vec<f64> {
        let mut out = Vec::new();
        for &j in &self.joints {
            out.extend(ws.origin_parent[j].iter().chain(ws.origin_child[j].iter()).map(|x| x / extent));
            let joint = &self.model.joints[j];
            if !joint.cut && joint.kind != crate::model::JointKind::Spherical {
                for q in joint.q_offset..joint.q_offset + joint.nq() {
                    out.extend(ws.axes[q].iter());
                }
            }
        }
        out
    }

    fn norm(&self, ws: &Workspace) -> f64 {
        self.rows.iter().map(|&r| ws.residual[r] * ws.residual[r]).sum::<f64>().sqrt()
    }

    fn evaluate(&self, design: &Design, ws: &mut Workspace) -> f64 {
        residual(self.model, design, ws);
        self.norm(ws)
    }

    /// The block's rows of the Jacobian of its unknowns at the design last evaluated.
    fn jacobian(&self, ws: &mut Workspace) -> DMatrix<f64> {
        jacobian(self.model, ws, &self.unknowns);
        DMatrix::from_fn(self.rows.len(), self.unknowns.len(), |r, c| ws.jacobian[(self.rows[r], c)])
    }

    /// Newton from `x` with a backtracking line search on the block's `||Phi||` (the step halved
    /// until it reduces it, at most ten times); true when the block closed.
    fn close(&self, x: &mut Design, ws: &mut Workspace, opts: &ModeOptions) -> bool {
        let mut norm = self.evaluate(x, ws);
        let mut trial = x.clone();
        for iteration in 0..=opts.max_iterations {
            if !norm.is_finite() {
                return false;
            }
            if norm <= opts.tolerance {
                return true;
            }
            if iteration == opts.max_iterations {
                return false;
            }
            let j = self.jacobian(ws);
            let r = DVector::from_iterator(self.rows.len(), self.rows.iter().map(|&r| ws.residual[r]));
            let step = min_norm_step(&j, &r, opts.rank_tolerance);
            let mut alpha = 1.0;
            loop {
                trial.clone_from(x);
                let scaled: Vec<f64> = step.iter().map(|s| s * alpha).collect();
                params::apply_step(self.model, &mut trial, &self.unknowns, &scaled);
                let n = self.evaluate(&trial, ws);
                if n < norm || n <= opts.tolerance {
                    std::mem::swap(x, &mut trial);
                    norm = n;
                    break;
                }
                alpha /= 2.0;
                if alpha < 1.0 / 1024.0 {
                    return false;
                }
            }
        }
        false
    }

    /// Levenberg-Marquardt on the block's `||Phi||^2` from `x`: where Newton stops without
    /// closing the loops (its step no longer descends near the rank-deficient minimum), this goes
    /// on to a local minimum, where the gradient `J^T Phi` vanishes. Returns the final `||Phi||`.
    fn descend(&self, x: &mut Design, ws: &mut Workspace, opts: &ModeOptions) -> f64 {
        let mut norm = self.evaluate(x, ws);
        let mut trial = x.clone();
        let mut lambda = 1e-3;
        for _ in 0..opts.max_iterations {
            if !norm.is_finite() || norm <= opts.tolerance {
                break;
            }
            let j = self.jacobian(ws);
            let r = DVector::from_iterator(self.rows.len(), self.rows.iter().map(|&r| ws.residual[r]));
            let g = j.tr_mul(&r);
            if g.norm() <= 1e-14 * (1.0 + norm) {
                break;
            }
            let h = j.tr_mul(&j);
            loop {
                let mut a = h.clone();
                for k in 0..a.nrows() {
                    a[(k, k)] += lambda * (1.0 + h[(k, k)]);
                }
                // A factor that fails (J^T J overflowed: lengths near 1e154) is a step refused.
                if let Some(step) = a.cholesky().map(|c| -c.solve(&g)) {
                    trial.clone_from(x);
                    params::apply_step(self.model, &mut trial, &self.unknowns, step.as_slice());
                    let n = self.evaluate(&trial, ws);
                    if n < norm {
                        std::mem::swap(x, &mut trial);
                        norm = n;
                        lambda = (lambda / 3.0).max(1e-12);
                        break;
                    }
                }
                lambda *= 4.0;
                if lambda > 1e12 {
                    // No step lowers it: at a minimum to rounding.
                    self.evaluate(x, ws);
                    return norm;
                }
            }
        }
        self.evaluate(x, ws);
        norm
    }
}

/// Every assembly mode of `design` over the joint coordinates `free` (the others held): per
/// block of loops and for the whole mechanism. `Err` when `free` has other parameters or a
/// block still moves (its modes are not isolated; hold more coordinates).
pub fn modes(
    model: &Mechanism,
    ws: &mut Workspace,
    design: &Design,
    free: &[Param],
    opts: &ModeOptions,
) -> Result<Modes, ModeError> {
    if let Some(p) = free.iter().find(|p| p.field != Field::Q) {
        return Err(ModeError::NotCoordinates(format!("{}.{}", model.joints[p.joint].name, p.field.name())));
    }
    let unknowns = params::unknowns(model, free);
    let blocks = Blocks::new(model, &unknowns);
    let extent = extent(design);
    let mut random = Uniform(opts.seed | 1);
    let mut loops = Vec::new();
    for (cuts, cols) in blocks.iter() {
        if cols.is_empty() {
            // Nothing free moves these loops: the design closes them or not.
            let r = Block::of_loops(model, &cuts, Vec::new()).evaluate(design, ws);
            let closed = r <= opts.tolerance;
            loops.push(LoopModes {
                cuts,
                coordinates: Vec::new(),
                idle: Vec::new(),
                modes: if closed { vec![Vec::new()] } else { Vec::new() },
                distances: if closed { vec![0.0] } else { Vec::new() },
                residuals: if closed { vec![r] } else { Vec::new() },
                starts: 1,
                timed_out: false,
                converged_starts: closed as usize,
                last_new_at: 0,
            });
            continue;
        }
        let block = Block::of_loops(model, &cuts, cols.iter().map(|&i| unknowns[i]).collect());
        loops.push(search(&block, cuts, ws, design, extent, &mut random, opts)?);
    }
    let count = loops.iter().map(|l| l.modes.len() as f64).product();
    let modes = combine(model, ws, design, &loops, opts.limit);
    Ok(Modes { loops, modes, count })
}

/// The modes of one block, by multi-start Newton.
fn search(
    block: &Block,
    cuts: Vec<usize>,
    ws: &mut Workspace,
    design: &Design,
    extent: f64,
    random: &mut Uniform,
    opts: &ModeOptions,
) -> Result<LoopModes, ModeError> {
    let model = block.model;
    let n = block.coordinates.len();
    struct Found {
        values: Vec<f64>,
        identity: Vec<f64>,
        residual: f64,
    }
    // The norm of the change from the design over the coordinates not idle.
    let distance = |v: &[f64], idle: &BTreeSet<usize>| -> f64 {
        block
            .coordinates
            .iter()
            .enumerate()
            .filter(|(_, q)| !idle.contains(q))
            .map(|(k, &q)| difference(model, q, v[k], design.q[q]).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let mut found: Vec<Found> = Vec::new();
    let mut idle: BTreeSet<usize> = BTreeSet::new();
    let (mut converged_starts, mut last_new_at) = (0, 0);
    let mut x = design.clone();
    let mut starts = 0;
    for start in 0..opts.starts.max(1) {
        x.clone_from(design);
        if start > 0 {
            if opts.out_of_time() {
                break;
            }
            block.scatter(&mut x, design, extent, random);
        }
        starts += 1;
        if !block.close(&mut x, ws, opts) {
            continue;
        }
        converged_starts += 1;
        let r = block.norm(ws);
        // The block's idle coordinates and its mobility at this closure.
        let j = block.jacobian(ws);
        let sv = j.clone().svd(false, false).singular_values;
        let smax = sv.iter().copied().fold(0.0, f64::max);
        let rank = sv.iter().filter(|s| **s > opts.rank_tolerance * smax).count();
        let zero: Vec<usize> =
            (0..n).filter(|&c| j.column(c).norm() <= opts.rank_tolerance * smax.max(1e-300)).collect();
        let dof = n - rank;
        if dof > zero.len() {
            return Err(ModeError::Mobile { cuts: model.cut_names(&cuts), dof: dof - zero.len() });
        }
        idle.extend(zero.iter().map(|&c| block.coordinates[c]));
        let values: Vec<f64> =
            block.coordinates.iter().map(|&q| if model.angles[q] { wrap(x.q[q]) } else { x.q[q] }).collect();
        block.evaluate(&x, ws);
        let identity = block.identity(ws, extent);
        match found.iter_mut().find(|f| f.identity.iter().zip(&identity).all(|(a, b)| (a - b).abs() <= 1e-6)) {
            // The same closure again, perhaps in other coordinates (a sphere's second set of
            // angles): keep the values nearer the design.
            Some(f) => {
                if distance(&values, &idle) < distance(&f.values, &idle) {
                    f.values = values;
                }
            }
            None => {
                found.push(Found { values, identity, residual: r });
                last_new_at = start;
            }
        }
    }
    // Idle coordinates keep the design's values: they change no loop.
    for f in &mut found {
        for (k, q) in block.coordinates.iter().enumerate() {
            if idle.contains(q) {
                f.values[k] = design.q[*q];
            }
        }
    }
    let mut ranked: Vec<(Vec<f64>, f64, f64)> = found
        .into_iter()
        .map(|f| {
            let d = distance(&f.values, &idle);
            (f.values, d, f.residual)
        })
        .collect();
    ranked.sort_by(|a, b| a.1.total_cmp(&b.1));
    Ok(LoopModes {
        cuts,
        coordinates: block.coordinates.clone(),
        idle: idle.into_iter().collect(),
        distances: ranked.iter().map(|m| m.1).collect(),
        residuals: ranked.iter().map(|m| m.2).collect(),
        modes: ranked.into_iter().map(|m| m.0).collect(),
        starts,
        timed_out: starts < opts.starts.max(1),
        converged_starts,
        last_new_at,
    })
}

/// `a - b`, the short way round for an angle.
pub fn difference(model: &Mechanism, q: usize, a: f64, b: f64) -> f64 {
    if model.angles[q] { wrap(a - b) } else { a - b }
}

/// The nearest `limit` assemblies of the whole mechanism, a mode of each block in each, by a
/// best-first walk over the blocks' modes (each block's sorted nearest first; distances add in
/// squares, so the nearest combination is reached first).
fn combine(model: &Mechanism, ws: &mut Workspace, design: &Design, loops: &[LoopModes], limit: usize) -> Vec<Mode> {
    if loops.iter().any(|l| l.modes.is_empty()) || limit == 0 {
        return Vec::new();
    }
    let squared = |pick: &[usize]| -> f64 { pick.iter().zip(loops).map(|(&k, l)| l.distances[k].powi(2)).sum() };
    #[derive(PartialEq)]
    struct Next(f64, Vec<usize>);
    impl Eq for Next {}
    impl PartialOrd for Next {
        fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
            Some(self.cmp(other))
        }
    }
    impl Ord for Next {
        // The smallest distance first out of the (max-)heap; ties by the picks, for one order.
        fn cmp(&self, other: &Self) -> std::cmp::Ordering {
            other.0.total_cmp(&self.0).then_with(|| other.1.cmp(&self.1))
        }
    }
    let first = vec![0; loops.len()];
    let mut heap = BinaryHeap::from([Next(squared(&first), first.clone())]);
    let mut seen = BTreeSet::from([first]);
    let mut out = Vec::new();
    while let Some(Next(d2, pick)) = heap.pop() {
        let mut d = design.clone();
        for (l, &k) in loops.iter().zip(&pick) {
            for (i, &q) in l.coordinates.iter().enumerate() {
                d.q[q] = l.modes[k][i];
            }
        }
        residual(model, &d, ws);
        out.push(Mode { design: d, residual_norm: ws.residual.norm(), distance: d2.sqrt(), of_loop: pick.clone() });
        if out.len() >= limit {
            break;
        }
        for b in 0..loops.len() {
            if pick[b] + 1 < loops[b].modes.len() {
                let mut next = pick.clone();
                next[b] += 1;
                if seen.insert(next.clone()) {
                    heap.push(Next(squared(&next), next));
                }
            }
        }
    }
    out
}

/// Whether design coordinate `q` is an angle (radians) rather than a length.
pub fn is_angle(model: &Mechanism, q: usize) -> bool {
    model.angles[q]
}

#[cfg(test)]
mod tests;
