//! The independent blocks of the Jacobian, each with its own memory, and the step of each.

use nalgebra::{DMatrix, DVector};

use super::linalg::{
    FACTOR_CONDITION, damped_step, inverse_trace, ldl, min_norm_step, normal_solve, small_factor, small_factored_step,
    transpose_times,
};
use crate::kinematics::{Columns, Workspace, jacobian_into};
use crate::model::Mechanism;
use crate::params::{self, Field, Unknown};

/// How a block's step is computed from its Jacobian and residual.
#[derive(Clone, Copy, Debug)]
pub(super) enum Method {
    /// Newton: the Moore-Penrose minimum-norm step, singular values below this fraction of the
    /// largest treated as zero.
    MinimumNorm(f64),
    /// Levenberg-Marquardt with this damping.
    Damped(f64),
}

/// One independent block of the Jacobian and the memory its step is computed in.
#[derive(Clone, Debug)]
pub(super) struct Block {
    /// Its cuts, each with its first row in the block.
    cuts: Vec<(usize, usize)>,
    rows: usize,
    /// Its unknowns: indices into the solve's unknowns, and the block's Jacobian columns.
    cols: Vec<usize>,
    /// When the unknowns are all joint coordinates ([`Blocks::coordinates`]): where each
    /// column's is in `Design::q`.
    q_at: Vec<usize>,
    columns: Columns,
    /// `J` of the block (equations x unknowns, column-major: a column's rows are contiguous, as
    /// the Jacobian writes them and the factorisation and `J^T y` read them), `J J^T` (or its
    /// factor `L D L^T`, `L` below the diagonal and `D^-1` on it: [`ldl`]), the residual, two
    /// row vectors and the step. The Jacobian writes the same entries of `j` at every
    /// evaluation (those of the block's columns, fixed when it is made): the others stay the zeros
    /// `j` was made with, and nothing zeroes it before a write.
    j: DMatrix<f64>,
    jjt: DMatrix<f64>,
    /// Whether `jjt` holds the factor of the `J J^T` of `j` (the last step of this block went
    /// through the normal equations), which a chord step can use again.
    factored: bool,
    r: DVector<f64>,
    y: DVector<f64>,
    z: DVector<f64>,
    step: DVector<f64>,
}

impl Block {
    /// The step of this block's unknowns into `self.step`, from `j` and `r`. Inlined in both
    /// of [`Blocks::solve`]'s versions (a call per block and solve costs more than the code it
    /// saves).
    #[inline(always)]
    fn step(&mut self, method: Method) {
        self.factored = false;
        if self.rows == 0 || self.cols.is_empty() {
            self.step.fill(0.0);
            return;
        }
        let step = match method {
            Method::MinimumNorm(tol) => {
                let (j, l) = (self.j.as_slice(), self.jjt.as_mut_slice());
                let done = match self.rows {
                    1 => small_factor::<1>(j, l),
                    2 => small_factor::<2>(j, l),
                    3 => small_factor::<3>(j, l),
                    4 => small_factor::<4>(j, l),
                    5 => small_factor::<5>(j, l),
                    6 => small_factor::<6>(j, l),
                    _ => self.factor(),
                };
                if done {
                    self.factored = true;
                    self.factored_step();
                    return;
                }
                min_norm_step(&self.j, &self.r, tol)
            }
            Method::Damped(mu) => damped_step(&self.j, &self.r, mu),
        };
        self.step.copy_from(&step);
    }

    /// Whether the block has a chord step: its last step was factored (or it has no rows or
    /// no unknowns, and its step is zero).
    fn has_chord(&self) -> bool {
        self.rows == 0 || self.cols.is_empty() || self.factored
    }

    /// The chord step, for a block that [`Block::has_chord`]: the minimum-norm step of the last
    /// factored `J` for the residual now in `r`.
    fn chord_step(&mut self) {
        debug_assert!(self.has_chord(), "a chord step needs the last factor");
        if self.rows == 0 || self.cols.is_empty() {
            self.step.fill(0.0);
            return;
        }
        self.factored_step();
    }

    /// `step = -J^T (L D L^T)^-1 r` with the factor in `jjt`.
    fn factored_step(&mut self) {
        let (l, j, r, step) = (self.jjt.as_slice(), self.j.as_slice(), self.r.as_slice(), self.step.as_mut_slice());
        match self.rows {
            1 => small_factored_step::<1>(l, j, r, step),
            2 => small_factored_step::<2>(l, j, r, step),
            3 => small_factored_step::<3>(l, j, r, step),
            4 => small_factored_step::<4>(l, j, r, step),
            5 => small_factored_step::<5>(l, j, r, step),
            6 => small_factored_step::<6>(l, j, r, step),
            m => {
                let y = self.y.as_mut_slice();
                normal_solve(l, m, r, y);
                transpose_times(j, y, step);
            }
        }
    }

    /// The factor `L D L^T = J J^T` into `jjt` ([`ldl`]), when the block is well enough
    /// conditioned for the minimum-norm step through it (see [`FACTOR_CONDITION`]); allocates
    /// nothing, not even when it fails. Written out on the block's own column-major memory
    /// (nalgebra's dynamic `Cholesky` takes the matrix by value and keeps it on failure). Blocks
    /// of up to six rows take [`small_factor`] instead.
    fn factor(&mut self) -> bool {
        let m = self.rows;
        let j = self.j.as_slice();
        let l = self.jjt.as_mut_slice();
        let z = self.z.as_mut_slice();
        // A = sum over the unknowns of J[:, c] J[:, c]^T, lower triangle.
        l.fill(0.0);
        for col in j.chunks_exact(m) {
            for b in 0..m {
                for a in b..m {
                    l[a + b * m] += col[a] * col[b];
                }
            }
        }
        let trace = (0..m).map(|b| l[b + b * m]).sum::<f64>();
        ldl(l, m, z) && trace * inverse_trace(l, m, z) < FACTOR_CONDITION
    }

    /// The block's rows of the residual in the workspace into `r`.
    fn load_residual(&mut self, model: &Mechanism, ws: &Workspace) {
        for &(c, row) in &self.cuts {
            let (from, n) = (model.cuts[c].row, model.cuts[c].equations.len());
            let (to, from) = (&mut self.r.as_mut_slice()[row..row + n], &ws.residual.as_slice()[from..from + n]);
            // A spherical cut's three rows (the common cut) copied in place, not by a call of
            // `memcpy`.
            match (<&mut [f64; 3]>::try_from(&mut *to), <&[f64; 3]>::try_from(from)) {
                (Ok(to), Ok(from)) => *to = *from,
                _ => to.copy_from_slice(from),
            }
        }
    }
}

/// The independent blocks of the Jacobian: groups of cut joints that share no unknown, with the
/// unknowns that move them. The pseudo-inverse of a block-diagonal matrix is block-diagonal, so
/// each block is solved alone: a mechanism of many loops costs in proportion to its loops.
#[derive(Clone, Debug, Default)]
pub struct Blocks {
    blocks: Vec<Block>,
    /// Whether the unknowns are all joint coordinates (the common free list), whose steps the
    /// blocks add to the design themselves ([`Coordinates`]).
    pub(super) coordinates: bool,
}

/// Where [`Blocks::solve`] puts the blocks' steps (each a type of its own, so that the solve
/// is compiled for each: the common one, [`Coordinates`], without a test per block).
pub(super) trait StepInto {
    /// The step of `blk`; returns the largest change it makes (0 when [`Places::apply`] finds
    /// it).
    fn put(&mut self, blk: &Block) -> f64;
}

/// Into the solve's step, an entry per unknown, for [`Places::apply`]. The blocks write the
/// entries of their unknowns; an unknown that moves no cut is in no block and its entry keeps
/// the zero the step was made with (`Scratch::prepare`), as its Jacobian column is zero.
pub(super) struct Step<'a>(pub(super) &'a mut [f64]);

/// Added to these joint coordinates (`Design::q`) at once, when they are all the unknowns
/// ([`Blocks::coordinates`]): no step vector written and read again.
pub(super) struct Coordinates<'a>(pub(super) &'a mut [f64]);

impl StepInto for Step<'_> {
    fn put(&mut self, blk: &Block) -> f64 {
        for (k, &i) in blk.cols.iter().enumerate() {
            self.0[i] = blk.step[k];
        }
        0.0
    }
}

impl StepInto for Coordinates<'_> {
    fn put(&mut self, blk: &Block) -> f64 {
        let mut largest = 0.0;
        for (&at, &v) in blk.q_at.iter().zip(blk.step.as_slice()) {
            self.0[at] += v;
            largest = params::larger(largest, v);
        }
        largest
    }
}

/// A block as [`gather`] finds it: its cuts with their first rows in it, its number of rows,
/// and its unknowns (indices into the free list).
#[derive(Default)]
struct Group {
    cuts: Vec<(usize, usize)>,
    rows: usize,
    cols: Vec<usize>,
}

/// The cuts whose equations an unknown moves: a cut joint's own, or those of the loops a tree
/// joint is in.
fn cuts_of(model: &Mechanism, u: &Unknown) -> Vec<usize> {
    if model.joints[u.joint].cut {
        vec![model.cut_index(u.joint)]
    } else {
        model.effects[u.joint].iter().map(|(c, _)| *c).collect()
    }
}

/// The cuts joined by shared unknowns (union-find), as groups, and for each cut its group and
/// its first row there. An unknown that moves no cut is in no group.
fn gather(model: &Mechanism, unknowns: &[Unknown]) -> (Vec<Group>, Vec<(usize, usize)>) {
    let nc = model.cuts.len();
    let mut root: Vec<usize> = (0..nc).collect();
    fn find(root: &mut [usize], mut c: usize) -> usize {
        while root[c] != c {
            root[c] = root[root[c]];
            c = root[c];
        }
        c
    }
    for u in unknowns {
        let cs = cuts_of(model, u);
        for w in cs.windows(2) {
            let (a, b) = (find(&mut root, w[0]), find(&mut root, w[1]));
            root[a.max(b)] = a.min(b);
        }
    }
    let mut block_of_root = vec![usize::MAX; nc];
    let mut groups: Vec<Group> = Vec::new();
    // For each cut: its block and its first row there.
    let mut place = vec![(0, 0); nc];
    for c in 0..nc {
        let r = find(&mut root, c);
        if block_of_root[r] == usize::MAX {
            block_of_root[r] = groups.len();
            groups.push(Group::default());
        }
        let b = block_of_root[r];
        let rows = groups[b].rows;
        groups[b].cuts.push((c, rows));
        groups[b].rows += model.cuts[c].equations.len();
        place[c] = (b, rows);
    }
    for (i, u) in unknowns.iter().enumerate() {
        if let Some(&c) = cuts_of(model, u).first() {
            groups[place[c].0].cols.push(i);
        }
    }
    (groups, place)
}

impl Blocks {
    /// The independent blocks of `unknowns`' equations.
    pub fn new(model: &Mechanism, unknowns: &[Unknown]) -> Blocks {
        let (groups, place) = gather(model, unknowns);
        let coordinates = unknowns.iter().all(|u| u.field == Field::Q);
        let blocks = groups
            .into_iter()
            .enumerate()
            .map(|(b, Group { cuts, rows, cols })| {
                let n = cols.len();
                let own: Vec<Unknown> = cols.iter().map(|&i| unknowns[i]).collect();
                let first_row = |c: usize| (place[c].0 == b).then_some(place[c].1);
                let columns = Columns::new(model, &own, first_row);
                let q_at = if coordinates {
                    own.iter().map(|u| params::coordinate_index(model, u)).collect()
                } else {
                    Vec::new()
                };
                Block {
                    cuts,
                    rows,
                    columns,
                    cols,
                    q_at,
                    j: DMatrix::zeros(rows, n),
                    jjt: DMatrix::zeros(rows, rows),
                    factored: false,
                    r: DVector::zeros(rows),
                    y: DVector::zeros(rows),
                    z: DVector::zeros(rows),
                    step: DVector::zeros(n),
                }
            })
            .collect();
        Blocks { blocks, coordinates }
    }

    /// The number of blocks.
    pub fn len(&self) -> usize {
        self.blocks.len()
    }

    /// Each block's cuts and unknowns (indices into the unknowns it was built from).
    pub fn iter(&self) -> impl Iterator<Item = (Vec<usize>, &[usize])> + '_ {
        self.blocks.iter().map(|b| (b.cuts.iter().map(|(c, _)| *c).collect(), b.cols.as_slice()))
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.blocks.is_empty()
    }

    /// The step of every block into `into`, at the design whose residual is in the workspace.
    /// Returns the largest change of a coordinate for [`Coordinates`] (0 otherwise:
    /// [`Places::apply`] finds it).
    pub(super) fn solve(&mut self, model: &Mechanism, ws: &Workspace, method: Method, mut into: impl StepInto) -> f64 {
        let mut largest = 0.0;
        for blk in self.blocks.iter_mut() {
            if blk.cols.is_empty() {
                continue;
            }
            let m = blk.rows;
            let j = blk.j.as_mut_slice();
            jacobian_into(model, ws, &blk.columns, |r, c, v| j[r + c * m..r + c * m + v.len()].copy_from_slice(v));
            blk.load_residual(model, ws);
            blk.step(method);
            largest = params::larger(largest, into.put(blk));
        }
        largest
    }

    /// The chord step of every block into `into`: each block's last factored Jacobian with the
    /// residual in the workspace. Returns what [`Blocks::solve`] does, or `None` (and nothing
    /// put) when a block has no factor (its last step took the SVD).
    pub(super) fn chord(&mut self, model: &Mechanism, ws: &Workspace, mut into: impl StepInto) -> Option<f64> {
        if !self.blocks.iter().all(Block::has_chord) {
            return None;
        }
        let mut largest = 0.0;
        for blk in self.blocks.iter_mut() {
            if blk.cols.is_empty() {
                continue;
            }
            blk.load_residual(model, ws);
            blk.chord_step();
            largest = params::larger(largest, into.put(blk));
        }
        Some(largest)
    }
}

#[cfg(test)]
mod tests {
    use super::super::linalg::tests::uniform;
    use super::*;

    /// A block with a given `J` (m x n) and residual, as `Blocks::new` would lay it out.
    fn block(j: &DMatrix<f64>, r: &DVector<f64>) -> Block {
        let (m, n) = j.shape();
        Block {
            cuts: Vec::new(),
            rows: m,
            cols: (0..n).collect(),
            q_at: Vec::new(),
            columns: Columns::default(),
            j: j.clone(),
            jjt: DMatrix::zeros(m, m),
            factored: false,
            r: r.clone(),
            y: DVector::zeros(m),
            z: DVector::zeros(m),
            step: DVector::zeros(n),
        }
    }

    /// The factored steps (the fixed-size one up to six rows, the general one at every size)
    /// against the SVD's minimum-norm step, on pseudo-random full-rank blocks; and both refuse a
    /// rank-deficient block (which then takes the SVD).
    #[test]
    fn factored_steps_are_the_svd_minimum_norm_step() {
        let mut next = uniform(0x2545_f491_4f6c_dd1d);
        for m in 1..=9 {
            for extra in [0, 1, 4] {
                let n = m + extra;
                let j = DMatrix::from_fn(m, n, |_, _| next());
                let r = DVector::from_fn(m, |_, _| next());
                let expected = min_norm_step(&j, &r, 1e-12);
                let scale = expected.norm().max(1.0);
                let mut general = block(&j, &r);
                assert!(general.factor(), "m {m}, n {n}");
                general.factored_step();
                assert!((&general.step - &expected).norm() < 1e-9 * scale, "general, m {m}, n {n}");
                let mut any = block(&j, &r);
                any.step(Method::MinimumNorm(1e-12));
                assert!((&any.step - &expected).norm() < 1e-9 * scale, "m {m}, n {n}");
                // The chord step: the same J, another residual.
                let r2 = DVector::from_fn(m, |_, _| next());
                any.r.copy_from(&r2);
                assert!(any.has_chord(), "m {m}, n {n}");
                any.chord_step();
                let expected2 = min_norm_step(&j, &r2, 1e-12);
                assert!((&any.step - &expected2).norm() < 1e-9 * expected2.norm().max(1.0), "chord, m {m}, n {n}");
                // Two equal rows: rank m - 1.
                if m >= 2 {
                    let mut jd = j.clone();
                    let row = jd.row(0).into_owned();
                    jd.set_row(1, &row);
                    let mut b = block(&jd, &r);
                    assert!(!b.factor(), "rank-deficient, m {m}");
                    let mut fixed = block(&jd, &r);
                    let done = match m {
                        2 => small_factor::<2>(fixed.j.as_slice(), fixed.jjt.as_mut_slice()),
                        6 => small_factor::<6>(fixed.j.as_slice(), fixed.jjt.as_mut_slice()),
                        _ => false,
                    };
                    assert!(!done, "rank-deficient, fixed size, m {m}");
                    // The SVD's step leaves no factor for a chord step.
                    fixed.step(Method::MinimumNorm(1e-12));
                    assert!(!fixed.has_chord(), "rank-deficient chord, m {m}");
                }
            }
        }
    }

    /// The condition bound: a block whose `trace(J J^T) trace((J J^T)^-1)` exceeds
    /// [`FACTOR_CONDITION`] is refused by both factors (and its step is then the SVD's, to the
    /// bit), one just inside it is taken. `J` is diagonal, so the bound is written down:
    /// `(a + (m - 1) b) (1 / a + (m - 1) / b)` for the squares `a`, `b` of its entries.
    #[test]
    fn the_factors_take_blocks_conditioned_within_the_bound() {
        for m in 2..=9 {
            for (a, b, within) in [(1e6, 1e-5, false), (1.0, (m - 1) as f64 * 1e-9 / 0.9, true)] {
                let bound = (a + (m - 1) as f64 * b) * (1.0 / a + (m - 1) as f64 / b);
                assert_eq!(bound < FACTOR_CONDITION, within, "m {m}: bound {bound:e}");
                // The large entry last: the first column of `J J^T` is not its diagonal.
                let j = DMatrix::from_fn(m, m, |r, c| match (r == c, r + 1 == m) {
                    (false, _) => 0.0,
                    (true, true) => a.sqrt(),
                    (true, false) => b.sqrt(),
                });
                let r = DVector::from_fn(m, |i, _| 1.0 + i as f64);
                assert_eq!(block(&j, &r).factor(), within, "general, m {m}, bound {bound:e}");
                let mut fixed = block(&j, &r);
                let done = match m {
                    2 => small_factor::<2>(fixed.j.as_slice(), fixed.jjt.as_mut_slice()),
                    3 => small_factor::<3>(fixed.j.as_slice(), fixed.jjt.as_mut_slice()),
                    4 => small_factor::<4>(fixed.j.as_slice(), fixed.jjt.as_mut_slice()),
                    5 => small_factor::<5>(fixed.j.as_slice(), fixed.jjt.as_mut_slice()),
                    6 => small_factor::<6>(fixed.j.as_slice(), fixed.jjt.as_mut_slice()),
                    _ => within,
                };
                assert_eq!(done, within, "fixed size, m {m}, bound {bound:e}");
                if !within {
                    fixed.step(Method::MinimumNorm(1e-12));
                    assert_eq!(fixed.step, min_norm_step(&j, &r, 1e-12), "m {m}");
                    assert!(!fixed.has_chord(), "m {m}");
                }
            }
        }
    }
}
