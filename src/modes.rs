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

use crate::kinematics::{jacobian, residual, Workspace};
use crate::model::{Design, Mechanism};
use crate::params::{self, Field, Param, Unknown};
use crate::solver::{min_norm_step, Blocks};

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
        ModeOptions { starts: 64, max_iterations: 100, tolerance: 1e-10, rank_tolerance: 1e-9, seed: 0x5eed_1e55_ba5e_ba11, limit: 64, deadline: None }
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
            ModeError::NotCoordinates(p) => write!(f, "assembly modes are counted over joint coordinates only, and {p} is not one"),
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
        let rows = cuts.iter().flat_map(|&c| model.cuts[c].row..model.cuts[c].row + model.cuts[c].equations.len()).collect();
        let coordinates = unknowns.iter().map(|u| params::coordinate_index(model, u)).collect();
        let mut joints: Vec<usize> = cuts
            .iter()
            .flat_map(|&c| {
                let cut = &model.cuts[c];
                std::iter::once(cut.joint).chain(cut.parent_chain.iter().copied()).chain(cut.child_chain.iter().copied())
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
            x.q[q] = if self.model.angles[q] { PI * (2.0 * random.next() - 1.0) } else { design.q[q] + extent * (2.0 * random.next() - 1.0) };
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
pub fn modes(model: &Mechanism, ws: &mut Workspace, design: &Design, free: &[Param], opts: &ModeOptions) -> Result<Modes, ModeError> {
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
fn search(block: &Block, cuts: Vec<usize>, ws: &mut Workspace, design: &Design, extent: f64, random: &mut Uniform, opts: &ModeOptions) -> Result<LoopModes, ModeError> {
    let model = block.model;
    let n = block.coordinates.len();
    struct Found {
        values: Vec<f64>,
        identity: Vec<f64>,
        residual: f64,
    }
    // The norm of the change from the design over the coordinates not idle.
    let distance = |v: &[f64], idle: &BTreeSet<usize>| -> f64 {
        block.coordinates.iter().enumerate().filter(|(_, q)| !idle.contains(q)).map(|(k, &q)| difference(model, q, v[k], design.q[q]).powi(2)).sum::<f64>().sqrt()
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
        let zero: Vec<usize> = (0..n).filter(|&c| j.column(c).norm() <= opts.rank_tolerance * smax.max(1e-300)).collect();
        let dof = n - rank;
        if dof > zero.len() {
            return Err(ModeError::Mobile { cuts: model.cut_names(&cuts), dof: dof - zero.len() });
        }
        idle.extend(zero.iter().map(|&c| block.coordinates[c]));
        let values: Vec<f64> = block.coordinates.iter().map(|&q| if model.angles[q] { wrap(x.q[q]) } else { x.q[q] }).collect();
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
    let mut ranked: Vec<(Vec<f64>, f64, f64)> = found.into_iter().map(|f| { let d = distance(&f.values, &idle); (f.values, d, f.residual) }).collect();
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

/// How [`solve_in_any_mode`] reached its outcome.
#[derive(Clone, Debug, PartialEq)]
pub enum Reached {
    /// The solve from the start's configuration (its assembly mode, unless `mode_changed`).
    FromStart,
    /// The solve from the start did not assemble, the changed design has `count` modes, and the
    /// nearest to the start's configuration is returned (whether it is in the start's mode is
    /// for [`changed_loops`] to tell: the solve may have run out of iterations in it).
    OtherMode {
        /// How many modes the changed design has.
        count: f64,
    },
    /// The solve did not assemble and no mode of the changed design closes every loop: these
    /// cut joints' loops closed from none of `starts` starts.
    Nowhere {
        /// The cut joints of the loops that closed from no start.
        open: Vec<String>,
        /// Starts made per block.
        starts: usize,
    },
    /// The solve did not assemble and the modes could not be searched (why).
    NotSearched(String),
}

impl Reached {
    /// What to add to the solve's message: why no other mode was returned, if none was.
    pub fn note(&self) -> Option<String> {
        match self {
            Reached::Nowhere { open, starts } => Some(format!("no assembly mode of the new design closes the loop(s) of {} ({starts} starts)", open.join(", "))),
            Reached::NotSearched(why) => Some(format!("its other assembly modes were not searched: {why}")),
            Reached::FromStart | Reached::OtherMode { .. } => None,
        }
    }
}

/// [`solve`](crate::solver::solve), and when it finds no assembly within its budget, the modes
/// of the changed design over `free` (joint coordinates): a design is declared impossible only
/// when no mode closes it. The nearest mode to the start's configuration is then the outcome (assembled, in
/// another assembly mode).
pub fn solve_in_any_mode(
    model: &Mechanism,
    ws: &mut crate::SolverWorkspace,
    start: &Design,
    changes: &[params::Change],
    free: &[Param],
    opts: &crate::SolveOptions,
    mode_opts: &ModeOptions,
) -> (crate::Outcome, Reached) {
    let first = crate::solver::solve(model, ws, start, changes, free, opts);
    // Out of time is the caller's budget, not a design without an assembly. Out of iterations
    // is not: the start's mode may reach none, and the others are searched (within the time).
    if first.report.converged || first.report.timed_out {
        return (first, Reached::FromStart);
    }
    let mut changed = start.clone();
    for c in changes {
        params::set(model, &mut changed, c.param, &c.value);
    }
    let found = match modes(model, &mut ws.kinematics, &changed, free, &ModeOptions { limit: 1, ..mode_opts.clone() }) {
        Ok(found) => found,
        Err(e) => return (first, Reached::NotSearched(e.to_string())),
    };
    let Some(nearest) = found.modes.first() else {
        if let Some(l) = found.loops.iter().find(|l| l.timed_out) {
            return (first, Reached::NotSearched(format!("out of time after {} of {} starts", l.starts, mode_opts.starts.max(1))));
        }
        let open = found.loops.iter().filter(|l| l.modes.is_empty()).flat_map(|l| model.cut_names(&l.cuts)).collect();
        return (first, Reached::Nowhere { open, starts: mode_opts.starts });
    };
    // Newton from the mode to the solver's own tolerances (it is closed already: a step or none).
    let mut out = crate::solver::solve(model, ws, &nearest.design, &[], free, opts);
    if !out.report.converged {
        return (first, Reached::NotSearched(format!("the nearest mode did not converge again: {}", out.report.message)));
    }
    out.report.iterations += first.report.iterations;
    out.report.message = format!(
        "assembled from the nearest of the new design's {} assembly mode(s) to the start: the solve from the start did \
         not reach the new design ({}) ({} iterations in all, ||Phi|| = {:.3e})",
        found.count, first.report.message, out.report.iterations, out.report.residual_norm
    );
    (out, Reached::OtherMode { count: found.count })
}

/// The loops whose assembly mode `result` changed from `start`'s, block by block (the cut
/// joints of each block in another mode; empty: the same mode everywhere).
///
/// A mode is a connected set of closed configurations, so a block is in the start's mode when
/// a path of small moves, each closing its loops, leads from `start` to `result`. The path is
/// made in two parts ([`walk`]): the design moves from `start`'s to `result`'s (the `changes`
/// not in `free`, in steps, each solved by plain Newton from the last configuration, a step
/// accepted only when that solve closes near its guess), then at the new design each block's
/// coordinates step towards `result`'s (a step of at most [`WALK_STEP`], closed again the same
/// way). A block whose walk reaches `result` is in its mode: also near a singular configuration,
/// and also for a loop that moves with its coordinates free (where `result` is one of many
/// closed configurations). A block whose walk stops short (its distance to `result` stops
/// shrinking: another mode, across a region where the loops do not close) is judged again by
/// carrying `result` back to the start's design ([`carried_back`]), and is called changed only
/// when that too ends in another closure than `start`'s: the walk assumes that the distance to
/// `result` shrinks along the start's mode near `result`, which holds for the small moves of a
/// re-assembly and may not for a long way round a mobile loop.
///
/// `Err` says why neither way could compare (the way back did not close).
pub fn changed_loops(
    model: &Mechanism,
    ws: &mut crate::SolverWorkspace,
    start: &Design,
    result: &Design,
    changes: &[params::Change],
    free: &[Param],
    opts: &crate::SolveOptions,
) -> crate::Result<Vec<Vec<String>>> {
    let unknowns = params::unknowns(model, free);
    let blocks: Vec<Vec<usize>> = Blocks::new(model, &unknowns).iter().map(|(cuts, _)| cuts).collect();
    let reached = if free.iter().all(|p| p.field == Field::Q) {
        walk(model, ws, start, result, changes, free, &unknowns, opts)
    } else {
        None
    };
    let open: Vec<usize> = match &reached {
        Some(reached) => (0..blocks.len()).filter(|&b| !reached.contains(&b)).collect(),
        None => (0..blocks.len()).collect(),
    };
    if open.is_empty() {
        return Ok(Vec::new());
    }
    let back = carried_back(model, ws, start, result, changes, free, opts)?;
    Ok(open.into_iter().filter(|&b| back.contains(&b)).map(|b| model.cut_names(&blocks[b])).collect())
}

/// Largest move of a [`walk`] step: radians for angles, the mechanism's extent for lengths.
pub const WALK_STEP: f64 = 0.05;

/// The blocks (indices into [`Blocks::new`]'s of `free`) that a path of small closing moves
/// leads from `start` to `result` (see [`changed_loops`]); `None` when the start's closure
/// could not be carried to the new design (the path ends, a fold of the start's mode).
#[allow(clippy::too_many_arguments)]
fn walk(
    model: &Mechanism,
    ws: &mut crate::SolverWorkspace,
    start: &Design,
    result: &Design,
    changes: &[params::Change],
    free: &[Param],
    unknowns: &[Unknown],
    opts: &crate::SolveOptions,
) -> Option<Vec<usize>> {
    let plain = crate::SolveOptions { continuation: false, max_iterations: 30, ..opts.clone() };
    let extent = extent(start);
    let scale = |q: usize| if model.angles[q] { 1.0 } else { extent };
    let blocks: Vec<Vec<usize>> = Blocks::new(model, unknowns).iter().map(|(_, u)| u.iter().map(|&k| params::coordinate_index(model, &unknowns[k])).collect()).collect();
    // The largest move of one block's coordinates between two configurations (scaled).
    let apart = |a: &Design, b: &Design, qs: &[usize]| qs.iter().map(|&q| (difference(model, q, a.q[q], b.q[q]) / scale(q)).powi(2)).sum::<f64>().sqrt();
    let held: Vec<&params::Change> = changes.iter().filter(|c| !free.contains(&c.param)).collect();
    let from: Vec<params::Value> = held.iter().map(|c| params::get(model, start, c.param)).collect();
    // The design from `start`'s to `result`'s.
    let mut x = start.clone();
    let (mut t, mut dt) = (0.0, 0.125);
    while t < 1.0 {
        let next = if t + dt >= 1.0 { 1.0 } else { t + dt };
        let mut guess = x.clone();
        for (c, a) in held.iter().zip(&from) {
            if next == 1.0 {
                params::set(model, &mut guess, c.param, &c.value);
            } else {
                params::set_between(model, &mut guess, c.param, a, &c.value, next);
            }
        }
        let o = crate::solver::solve(model, ws, &guess, &[], free, &plain);
        if o.report.converged && blocks.iter().all(|qs| apart(&o.design, &guess, qs) <= 2.0 * WALK_STEP) {
            (x, t) = (o.design, next);
            dt = (2.0 * dt).min(0.125);
        } else if dt > 1.0 / 4096.0 {
            dt /= 2.0;
        } else {
            return None;
        }
    }
    // At the new design, each block's coordinates towards `result`'s; the coordinates of no
    // block move no loop, and go there at once.
    let in_block: BTreeSet<usize> = blocks.iter().flatten().copied().collect();
    for u in unknowns {
        let q = params::coordinate_index(model, u);
        if !in_block.contains(&q) {
            x.q[q] = result.q[q];
        }
    }
    let mut best: Vec<f64> = blocks.iter().map(|qs| apart(&x, result, qs)).collect();
    let mut stale = vec![0usize; blocks.len()];
    let mut h = WALK_STEP;
    for _ in 0..10_000 {
        let active: Vec<usize> = (0..blocks.len()).filter(|&b| best[b] > 1e-12 && stale[b] < 20).collect();
        if active.is_empty() {
            break;
        }
        let mut guess = x.clone();
        for &b in &active {
            let f = if best[b] <= h { 1.0 } else { h / best[b] };
            for &q in &blocks[b] {
                guess.q[q] += f * difference(model, q, result.q[q], x.q[q]);
            }
        }
        let o = crate::solver::solve(model, ws, &guess, &[], free, &plain);
        if !(o.report.converged && blocks.iter().all(|qs| apart(&o.design, &guess, qs) <= 2.0 * h)) {
            h /= 2.0;
            if h < 1e-6 {
                break;
            }
            continue;
        }
        x = o.design;
        h = (2.0 * h).min(WALK_STEP);
        for &b in &active {
            let d = apart(&x, result, &blocks[b]);
            if d < best[b] * (1.0 - 1e-3) {
                (best[b], stale[b]) = (d, 0);
            } else {
                stale[b] += 1;
            }
        }
    }
    // Reached: the same closure as `result`'s (idle spins apart), as the modes tell them.
    let cuts = Blocks::new(model, unknowns).iter().map(|(cuts, _)| cuts).collect::<Vec<_>>();
    Some((0..cuts.len()).filter(|&b| !closes_otherwise(model, &mut ws.kinematics, &cuts[b], &x, result, extent)).collect())
}

/// The blocks (indices into [`Blocks::new`]'s of `free`) in which `result`, carried back to
/// `start`'s design by the continuation (the changes not in `free` moved back, the free
/// parameters solved), closes otherwise than `start` does, compared by the configuration itself
/// ([`LoopModes`]'s identity: joint points and axes, idle spins apart). `Err` says why the way
/// back did not close.
fn carried_back(
    model: &Mechanism,
    ws: &mut crate::SolverWorkspace,
    start: &Design,
    result: &Design,
    changes: &[params::Change],
    free: &[Param],
    opts: &crate::SolveOptions,
) -> crate::Result<Vec<usize>> {
    let back: Vec<params::Change> =
        changes.iter().filter(|c| !free.contains(&c.param)).map(|c| params::Change { param: c.param, value: params::get(model, start, c.param) }).collect();
    let home = crate::solver::solve(model, ws, result, &back, free, opts);
    if !home.report.converged {
        let r = home.report;
        return Err(crate::Error::NotCarriedBack { iterations: r.iterations, residual_norm: r.residual_norm, message: r.message });
    }
    let unknowns = params::unknowns(model, free);
    let extent = extent(start);
    let cuts = Blocks::new(model, &unknowns).iter().map(|(cuts, _)| cuts).collect::<Vec<_>>();
    Ok((0..cuts.len()).filter(|&b| closes_otherwise(model, &mut ws.kinematics, &cuts[b], start, &home.design, extent)).collect())
}

/// Whether the loops of `cuts` close otherwise in `a` than in `b`: their signatures
/// ([`LoopModes`]'s identity: joint points over `extent` and axes, idle spins apart) differ by
/// more than 1e-6.
fn closes_otherwise(model: &Mechanism, ws: &mut Workspace, cuts: &[usize], a: &Design, b: &Design, extent: f64) -> bool {
    let block = Block::of_loops(model, cuts, Vec::new());
    residual(model, a, ws);
    let x = block.identity(ws, extent);
    residual(model, b, ws);
    let y = block.identity(ws, extent);
    x.iter().zip(&y).any(|(x, y)| (x - y).abs() > 1e-6)
}

/// What [`changed_loops`] found, for people: whether a loop is in another mode (`None`: the
/// modes could not be compared) and a note naming those loops, `after` ending its sentence
/// (" than the held design", or ": why").
pub fn mode_note(loops: &crate::Result<Vec<Vec<String>>>, after: &str) -> (Option<bool>, Option<String>) {
    match loops {
        Ok(loops) if loops.is_empty() => (Some(false), None),
        Ok(loops) => {
            let names: Vec<String> = loops.iter().map(|l| l.join(", ")).collect();
            (Some(true), Some(format!("the loop(s) closed by {} are in another assembly mode{after}", names.join("; "))))
        }
        Err(why) => (None, Some(format!("the assembly mode could not be compared: {why}"))),
    }
}

/// The design changes (attachment vectors and joint frames, not coordinates) that make `from`
/// into `to`: what [`changed_loops`] carries back when two designs are compared.
pub fn design_changes(model: &Mechanism, from: &Design, to: &Design) -> Vec<params::Change> {
    let fields = [Field::SParent, Field::SChild, Field::FrameParent, Field::FrameChild];
    (0..model.joints.len())
        .flat_map(|joint| fields.iter().map(move |&field| Param { joint, field }))
        .filter(|&p| params::get(model, from, p) != params::get(model, to, p))
        .map(|p| params::Change { param: p, value: params::get(model, to, p) })
        .collect()
}

/// [`solve`](crate::solver::solve) from assembly mode `k` (1: the nearest, as [`modes`] lists
/// them) of `start` over the joint coordinates `free`: the continuation then carries that mode
/// to the changed design. Returns the outcome and the mode's configuration it started from;
/// `Err` when the modes cannot be counted, there are fewer than `k`, or the deadline cut the
/// search short.
pub fn solve_in_mode(
    model: &Mechanism,
    ws: &mut crate::SolverWorkspace,
    start: &Design,
    k: usize,
    changes: &[params::Change],
    free: &[Param],
    opts: &crate::SolveOptions,
    mode_opts: &ModeOptions,
) -> crate::Result<(crate::Outcome, Design)> {
    // The modes over the free coordinates: a parameter the changes hold is not free.
    let found = modes(model, &mut ws.kinematics, start, free, &ModeOptions { limit: k.max(1), ..mode_opts.clone() })?;
    // Modes are numbered over a complete search: a cut one may number them otherwise.
    if let Some(l) = found.loops.iter().find(|l| l.timed_out) {
        return Err(crate::Error::ModesOutOfTime { mode: k, starts: l.starts, of: mode_opts.starts.max(1) });
    }
    let Some(mode) = found.modes.get(k.wrapping_sub(1)) else {
        return Err(crate::Error::NoSuchMode { mode: k, count: found.count });
    };
    let from = mode.design.clone();
    Ok((crate::solver::solve(model, ws, &from, changes, free, opts), from))
}

/// The closest configurations of a design (local minima of `||Phi||` over the joint coordinates
/// `free`), one per distinct configuration the multi-start search of [`modes`] ends at, each
/// start that Newton does not close carried on to a minimum by Levenberg-Marquardt; smallest
/// residual first.
pub fn closest_configurations(model: &Mechanism, ws: &mut Workspace, design: &Design, free: &[Param], opts: &ModeOptions) -> Vec<(Design, f64)> {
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
/// [`nearest_feasible_in`](crate::analysis::nearest_feasible_in), attachment vectors first, with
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
    candidates.extend(closest_configurations(model, &mut ws.kinematics, closest, &coordinates, mode_opts).into_iter().take(tries).map(|c| c.0));
    for groups in [&["s"][..], &["s", "p"][..]] {
        let mut found: Vec<Suggestion> = Vec::new();
        for c in &candidates {
            let Ok((outcome, moved)) = crate::analysis::nearest_feasible_in(model, ws, c, groups, held, opts) else { continue };
            if !outcome.report.converged {
                continue;
            }
            let size = moved
                .iter()
                .map(|(p, v)| match (params::get(model, closest, *p), v) {
                    (params::Value::Vector(a), params::Value::Vector(b)) => (b - a).norm_squared(),
                    (params::Value::Frame(a), params::Value::Frame(b)) => nalgebra::Rotation3::from_matrix_unchecked(a.transpose() * b).angle().powi(2),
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

#[cfg(test)]
mod tests {
    use super::*;

    fn fourbar() -> Mechanism {
        Mechanism::from_yaml(crate::SPATIAL_FOURBAR_YAML).expect("the four-bar")
    }

    /// A slider-crank: a prismatic and a revolute coordinate in one loop (closed or not does
    /// not matter to the starts).
    fn slider() -> Mechanism {
        Mechanism::from_yaml(
            "name: slider\nground: ground\nbodies: [ground, a, b]\njoints:\n\
             - {name: P1, type: prismatic, parent: ground, child: a, q: [0.75]}\n\
             - {name: R2, type: revolute, parent: a, child: b, s_parent: [1, 0, 0], q: [0.5]}\n\
             - {name: S3, type: spherical, parent: b, child: ground, s_parent: [0, 2, 0], s_child: [1, 1, 0], cut: true}\n",
        )
        .expect("the slider-crank")
    }

    fn block(m: &Mechanism) -> Block<'_> {
        Block::of_loops(m, &[0], params::unknowns(m, &params::group(m, "q").expect("q")))
    }

    /// Angles wrap into (-pi, pi]: pi stays, -pi becomes pi.
    #[test]
    fn angles_wrap_into_the_half_open_circle() {
        assert_eq!(wrap(PI), PI);
        assert_eq!(wrap(-PI), PI);
        assert_eq!(wrap(0.5), 0.5);
        assert!((wrap(-0.25) + 0.25).abs() < 1e-15);
        assert!((wrap(3.0 * PI + 0.25) - (0.25 - PI)).abs() < 1e-12);
    }

    /// The scale of a search: the sum of the attachment vectors' lengths (the four-bar's from
    /// its file: 2, |(-4, -8.5, 0)|, 12.2 and 7.4), at least 1.
    #[test]
    fn the_extent_is_the_sum_of_the_attachments() {
        let m = fourbar();
        let expected = 2.0 + 88.25_f64.sqrt() + 12.2 + 7.4;
        assert!((extent(&m.nominal) - expected).abs() < 1e-12, "{} against {expected}", extent(&m.nominal));
        let mut small = m.nominal.clone();
        for j in &mut small.joints {
            j.s_parent *= 1e-3;
            j.s_child *= 1e-3;
        }
        assert_eq!(extent(&small), 1.0);
    }

    /// Starts: each angle `pi (2 u - 1)` over the circle, each length `d + e (2 u - 1)` within
    /// the extent `e` of the design's `d`, with the generator's `u` in coordinate order; over
    /// 2000 starts both fill their ranges.
    #[test]
    fn starts_cover_the_circle_and_the_extent() {
        let m = slider();
        let b = block(&m);
        assert_eq!(b.coordinates, [0, 1]);
        let (d, e) = (m.nominal.q[0], 3.0);
        let mut x = m.nominal.clone();
        let (mut random, mut reference) = (Uniform(1), Uniform(1));
        let (mut angles, mut lengths) = ((f64::INFINITY, f64::NEG_INFINITY), (f64::INFINITY, f64::NEG_INFINITY));
        for start in 0..2000 {
            b.scatter(&mut x, &m.nominal, e, &mut random);
            if start == 0 {
                assert_eq!(x.q[0], d + e * (2.0 * reference.next() - 1.0));
                assert_eq!(x.q[1], PI * (2.0 * reference.next() - 1.0));
            }
            assert!((-PI..PI).contains(&x.q[1]) && (d - e..d + e).contains(&x.q[0]), "{:?}", x.q);
            angles = (angles.0.min(x.q[1]), angles.1.max(x.q[1]));
            lengths = (lengths.0.min(x.q[0]), lengths.1.max(x.q[0]));
        }
        assert!(angles.0 < 0.99 * -PI && angles.1 > 0.99 * PI, "{angles:?}");
        assert!(lengths.0 < d - 0.99 * e && lengths.1 > d + 0.99 * e, "{lengths:?}");
    }

    /// A closure's signature: for each joint of the loop (in index order), its two global
    /// origins over the extent, then the global axes of its coordinates if it is a tree joint
    /// other than a sphere: the four-bar's four joints, 24 origin entries and the axes of R41,
    /// U12 (two) and R43.
    #[test]
    fn the_signature_is_the_origins_over_the_extent_and_the_axes() {
        let m = fourbar();
        let b = block(&m);
        let mut ws = Workspace::new(&m);
        residual(&m, &m.nominal, &mut ws);
        let e = 10.0;
        let got = b.identity(&ws, e);
        let mut expected = Vec::new();
        for name in ["R41", "U12", "R43", "S23"] {
            let j = m.joint_index(name).expect("a joint");
            expected.extend(ws.origin_parent[j].iter().chain(ws.origin_child[j].iter()).map(|x| x / e));
            if name != "S23" {
                let at = m.joints[j].q_offset;
                for q in at..at + m.joints[j].nq() {
                    expected.extend(ws.axes[q].iter());
                }
            }
        }
        assert_eq!(b.joints.len(), 4);
        assert_eq!(got.len(), 36);
        assert_eq!(got, expected);
    }

    /// The starts' generator is Vigna's xorshift64* mapped to [0, 1) by its top 53 bits: its
    /// first numbers from seed 1, against an independent implementation of the reference
    /// algorithm (Python integers), to the bit. The same seed gives the same search.
    #[test]
    fn the_starts_come_from_xorshift64_star() {
        let mut random = Uniform(1);
        let first: Vec<f64> = (0..4).map(|_| random.next()).collect();
        assert_eq!(first, [0.28083505005035947, 0.6711372530266764, 0.7258461452833668, 0.303529299965799]);
    }
}
