//! The dense linear algebra of the steps: the square-root-free Cholesky factor of `J J^T` a
//! block keeps, the triangular solves through it, the bound on its condition, and the SVD's
//! minimum-norm and damped steps for the blocks that factor cannot take.

use nalgebra::{DMatrix, DVector, SMatrix, SVector};

/// The factored path of the minimum-norm step is taken when `trace(J J^T) trace((J J^T)^-1)`,
/// which bounds the condition number of `J J^T` from above (and exceeds it at most by the
/// square of the block's rows), is below this: `J` is then conditioned better than about 1e5,
/// and the step through the normal equations is accurate to about 1e-6 of itself, which keeps
/// Newton's convergence. Worse-conditioned or rank-deficient blocks take the SVD.
pub(super) const FACTOR_CONDITION: f64 = 1e10;

/// Whether the steps through the SVD can be taken: `J` has rows and columns, and no entry that
/// is infinite or NaN (nalgebra's SVD panics on those; no finite design gives them, the solver
/// stops at a residual that is not finite). Where not, the step is zero.
fn has_svd(j: &DMatrix<f64>) -> bool {
    j.nrows() > 0 && j.ncols() > 0 && j.iter().all(|x| x.is_finite())
}

/// The Levenberg-Marquardt step `dx = -(J^T J + mu s^2 I)^-1 J^T r`, `s` the largest singular
/// value, through the SVD.
pub(super) fn damped_step(j: &DMatrix<f64>, r: &DVector<f64>, mu: f64) -> DVector<f64> {
    let n = j.ncols();
    if !has_svd(j) {
        return DVector::zeros(n);
    }
    let svd = j.clone().svd(true, true);
    let (Some(u), Some(vt)) = (&svd.u, &svd.v_t) else { return DVector::zeros(n) };
    let smax = svd.singular_values.max();
    if !(smax > 0.0) {
        return DVector::zeros(n);
    }
    let damping = mu * smax * smax;
    let utr = u.transpose() * r;
    let scaled = DVector::from_iterator(
        utr.len(),
        utr.iter().zip(svd.singular_values.iter()).map(|(c, s)| -c * s / (s * s + damping)),
    );
    vt.transpose() * scaled
}

/// [`Block::factor`] for a block of `M` equations (one cut joint has at most six), on the
/// stack with nalgebra's fixed-size types, whose loops the compiler unrolls: `j` is `J`
/// (column-major, `M` rows); `l` (column-major, `M` x `M`) gets the factor.
pub(super) fn small_factor<const M: usize>(j: &[f64], l: &mut [f64]) -> bool {
    let mut a = SMatrix::<f64, M, M>::zeros();
    // A = sum over the unknowns c of J[:, c] J[:, c]^T (`syger` writes the lower triangle).
    for col in j.chunks_exact(M) {
        let v = SVector::<f64, M>::from_column_slice(col);
        a.syger(1.0, &v, &v, 1.0);
    }
    let trace = a.trace();
    if !ldl(a.as_mut_slice(), M, &mut [0.0; M]) {
        return false;
    }
    l.copy_from_slice(a.as_slice());
    trace * inverse_trace(l, M, &mut [0.0; M]) < FACTOR_CONDITION
}

/// `A = L D L^T` in place, the square-root-free Cholesky factorisation: `l`'s first `m` x `m`
/// (column-major) holds `A`'s lower triangle and gets the unit lower-triangular `L` below the
/// diagonal and `D^-1` on it, the form in which a block keeps its factor. Row by row: row `b`'s
/// `v_k = L[b, k] D[k]` by a forward substitution through the rows above, then `L[b, k] = v_k
/// D[k]^-1` and `D[b] = A[b, b] - sum v_k L[b, k]`. The factorisation's chain of dependent
/// operations is then one division a row, where the factor `L L^T` has a square root and a
/// division, and the triangular solves multiply where they would divide. `v` is scratch (`m`
/// long); false, with `l` part written, when a pivot `D[b]` is not positive (`A` is not
/// positive definite to rounding). Inlined, so that a constant `m` unrolls its loops.
#[inline(always)]
pub(super) fn ldl(l: &mut [f64], m: usize, v: &mut [f64]) -> bool {
    for b in 0..m {
        for k in 0..b {
            let mut c = l[b + k * m];
            for i in 0..k {
                c -= v[i] * l[k + i * m];
            }
            v[k] = c;
        }
        let mut d = l[b + b * m];
        for k in 0..b {
            let lbk = v[k] * l[k + k * m];
            l[b + k * m] = lbk;
            d -= v[k] * lbk;
        }
        if !(d > 0.0) {
            return false;
        }
        l[b + b * m] = 1.0 / d;
    }
    true
}

/// [`Block::factored_step`] for a block of `M` equations, on arrays whose loops the compiler
/// unrolls (nalgebra's fixed-size triangular solves go through views of run-time size, about
/// twice the instructions): `l` the factor (column-major), `j` `J`
/// (column-major, `M` rows), `r` the residual.
pub(super) fn small_factored_step<const M: usize>(l: &[f64], j: &[f64], r: &[f64], step: &mut [f64]) {
    let mut y = [0.0; M];
    normal_solve(&l[..M * M], M, &r[..M], &mut y);
    transpose_times(j, &y, step);
}

/// `y = -(L D L^T)^-1 r` for the factor in the first `m` x `m` of column-major `l` ([`ldl`]:
/// `L` unit lower-triangular below the diagonal, `D^-1` on it; inlined, so that a constant `m`
/// unrolls its loops).
#[inline(always)]
pub(super) fn normal_solve(l: &[f64], m: usize, r: &[f64], y: &mut [f64]) {
    for a in 0..m {
        let mut v = -r[a];
        for k in 0..a {
            v -= l[a + k * m] * y[k];
        }
        y[a] = v;
    }
    for a in (0..m).rev() {
        let mut v = y[a] * l[a + a * m];
        for k in a + 1..m {
            v -= l[k + a * m] * y[k];
        }
        y[a] = v;
    }
}

/// `step = J^T y` from `j` (`J`, column-major, `y.len()` rows): a dot product a column.
#[inline]
pub(super) fn transpose_times(j: &[f64], y: &[f64], step: &mut [f64]) {
    for (s, col) in step.iter_mut().zip(j.chunks_exact(y.len())) {
        *s = dot(col, y);
    }
}

pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `trace((L D L^T)^-1) = sum_i (L^-1 e_i)^T D^-1 (L^-1 e_i)` for the factor in the first
/// `m` x `m` of column-major `l` ([`ldl`]), a column of `L^-1` at a time in `z` (`m` long;
/// inlined, so that a constant `m` unrolls its loops).
#[inline(always)]
pub(super) fn inverse_trace(l: &[f64], m: usize, z: &mut [f64]) -> f64 {
    let mut sum = 0.0;
    for i in 0..m {
        z.fill(0.0);
        z[i] = 1.0;
        unit_forward_substitute(l, m, z, i);
        sum += (i..m).map(|k| z[k] * z[k] * l[k + k * m]).sum::<f64>();
    }
    sum
}

/// Solves `L x = b` in place (`b` into `x`) for the unit lower-triangular `L` below the diagonal
/// of the first `m` x `m` of column-major `l` (its diagonal is not read), given that `b` is zero
/// above row `from` (inlined, so that a constant `m` unrolls its loops).
#[inline(always)]
pub(super) fn unit_forward_substitute(l: &[f64], m: usize, x: &mut [f64], from: usize) {
    for b in from..m {
        let v = x[b];
        for a in b + 1..m {
            x[a] -= l[a + b * m] * v;
        }
    }
}

/// The Moore-Penrose minimum-norm step `dx = -J+ r`, through the SVD so that redundant
/// constraints (a rank-deficient J) are handled: singular values below
/// `rank_tolerance * sigma_max` are treated as zero.
pub fn min_norm_step(j: &DMatrix<f64>, r: &DVector<f64>, rank_tolerance: f64) -> DVector<f64> {
    let n = j.ncols();
    if !has_svd(j) {
        return DVector::zeros(n);
    }
    let svd = j.clone().svd(true, true);
    let smax = svd.singular_values.max();
    if !(smax > 0.0) {
        return DVector::zeros(n);
    }
    match svd.solve(r, rank_tolerance * smax) {
        Ok(x) => -x,
        Err(_) => DVector::zeros(n),
    }
}

/// [`min_norm_step`] for a one-off right-hand side: where `J J^T` is well conditioned
/// (`trace(A) trace(A^-1)` below 1e10, the bound the solver's blocks use), the
/// same step as `-J^T (J J^T)^-1 r` by a Cholesky factor, which costs a fraction of the SVD;
/// otherwise (redundant equations, a singular configuration) the SVD's.
pub fn min_norm_solve(j: &DMatrix<f64>, r: &DVector<f64>, rank_tolerance: f64) -> DVector<f64> {
    let a = j * j.transpose();
    if let Some(c) = a.clone().cholesky() {
        let inverse = c.inverse();
        if a.trace() * inverse.trace() < FACTOR_CONDITION {
            return -(j.transpose() * (inverse * r));
        }
    }
    min_norm_step(j, r, rank_tolerance)
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// Pseudo-random numbers uniform in [-1, 1) (xorshift64), the same on every run.
    pub(in crate::solver) fn uniform(mut seed: u64) -> impl FnMut() -> f64 {
        move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        }
    }

    /// The factor `L D L^T` that a block keeps, against `A` itself, and the condition bound's
    /// `trace(A^-1)` against nalgebra's inverse, on pseudo-random positive definite `A = J J^T`
    /// of every size the blocks take (1 to 9 rows).
    #[test]
    fn ldl_factors_and_inverse_trace() {
        let mut next = uniform(0x9e37_79b9_7f4a_7c15);
        for m in 1..=9 {
            let j = DMatrix::from_fn(m, m + 2, |_, _| next());
            let a = &j * j.transpose();
            let mut l = a.clone();
            assert!(ldl(l.as_mut_slice(), m, &mut vec![0.0; m]), "m {m}");
            let unit = DMatrix::from_fn(m, m, |r, c| match r.cmp(&c) {
                std::cmp::Ordering::Greater => l[(r, c)],
                std::cmp::Ordering::Equal => 1.0,
                std::cmp::Ordering::Less => 0.0,
            });
            let d = DMatrix::from_diagonal(&DVector::from_fn(m, |r, _| 1.0 / l[(r, r)]));
            let back = &unit * d * unit.transpose();
            assert!((&back - &a).norm() < 1e-13 * a.norm(), "L D L^T, m {m}");
            let expected = a.clone().try_inverse().expect("invertible").trace();
            let got = inverse_trace(l.as_slice(), m, &mut vec![0.0; m]);
            assert!((got - expected).abs() < 1e-10 * expected, "trace, m {m}: {got} against {expected}");
        }
        // Not positive definite: refused.
        let mut l = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert!(!ldl(l.as_mut_slice(), 2, &mut [0.0; 2]));
        // Singular, its second pivot exactly zero: refused too.
        let mut l = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        assert!(!ldl(l.as_mut_slice(), 2, &mut [0.0; 2]));
    }

    /// `min_norm_solve` is `min_norm_step`: through the factor where `J J^T` is well
    /// conditioned (pseudo-random full row rank `J`), through the SVD where it is singular
    /// (a repeated row), and `J x = -r` holds in the first case.
    #[test]
    fn min_norm_solve_is_the_pseudo_inverse_step() {
        let mut next = uniform(0x2545_f491_4f6c_dd1d);
        for (m, n) in [(1, 1), (3, 5), (6, 7), (12, 19)] {
            let j = DMatrix::from_fn(m, n, |_, _| next());
            let r = DVector::from_fn(m, |_, _| next());
            let (fast, svd) = (min_norm_solve(&j, &r, 1e-9), min_norm_step(&j, &r, 1e-9));
            assert!((&fast - &svd).norm() < 1e-10 * svd.norm(), "{m} x {n}");
            assert!((&j * &fast + &r).norm() < 1e-10 * r.norm(), "{m} x {n}: J x = -r");
        }
        let row = DMatrix::from_fn(1, 3, |_, _| next());
        let j = DMatrix::from_fn(2, 3, |_, c| row[c]);
        let r = DVector::from_vec(vec![1.0, 1.0]);
        let (fast, svd) = (min_norm_solve(&j, &r, 1e-9), min_norm_step(&j, &r, 1e-9));
        assert!(fast.iter().all(|x| x.is_finite()) && (&fast - &svd).norm() < 1e-12, "{fast} {svd}");
    }

    /// The damped step against its closed form `-(J^T J + mu s^2 I)^-1 J^T r` (nalgebra's
    /// inverse), and the zero step where no direction lowers the residual: `J` zero, or with
    /// no rows or no columns.
    #[test]
    fn damped_step_is_the_levenberg_marquardt_step() {
        let mut next = uniform(0x853c_49e6_748f_ea9b);
        for (m, n, mu) in [(1, 1, 1e-3), (3, 5, 1e-6), (6, 4, 0.1), (9, 9, 1e-2)] {
            let j = DMatrix::from_fn(m, n, |_, _| next());
            let r = DVector::from_fn(m, |_, _| next());
            let s = j.clone().svd(false, false).singular_values.max();
            let normal = j.transpose() * &j + DMatrix::identity(n, n) * (mu * s * s);
            let expected = -(normal.try_inverse().expect("damped") * j.transpose() * &r);
            let got = damped_step(&j, &r, mu);
            assert!((&got - &expected).norm() < 1e-10 * expected.norm(), "{m} x {n}: {got} against {expected}");
        }
        let r = DVector::from_vec(vec![1.0, -2.0]);
        assert_eq!(damped_step(&DMatrix::zeros(2, 3), &r, 1e-3), DVector::zeros(3));
        assert_eq!(damped_step(&DMatrix::zeros(0, 3), &DVector::zeros(0), 1e-3), DVector::zeros(3));
        assert_eq!(damped_step(&DMatrix::zeros(2, 0), &r, 1e-3), DVector::zeros(0));
    }

    /// `min_norm_solve` on a `J` conditioned worse than the factor's bound (`J J^T`'s condition
    /// 1e11, `trace(A) trace(A^-1)` about 2e11) is the SVD's step to the bit: the factor's step
    /// would be accurate to only about 1e-5 of itself there.
    #[test]
    fn min_norm_solve_takes_the_svd_beyond_the_bound() {
        let j = DMatrix::from_row_slice(
            3,
            4,
            &[1e3, 0.0, 0.0, 1.0, 0.0, 10f64.powf(-2.5), 0.0, 0.0, 0.0, 0.0, 10f64.powf(-2.5), 0.0],
        );
        let r = DVector::from_vec(vec![1.0, 2.0, 3.0]);
        assert_eq!(min_norm_solve(&j, &r, 1e-14), min_norm_step(&j, &r, 1e-14));
    }

    /// The minimum-norm step's rank cut is relative to the largest singular value: with `J =
    /// diag(10, s)` and a tolerance of 1e-9 the cut is at 1e-8, so `s = 5e-9` is a zero
    /// singular value (its direction gets no step) and `s = 5e-7` is not (its step `-1 / s`).
    /// A zero `J`, and one without rows or columns, give the zero step.
    #[test]
    fn min_norm_step_cuts_relative_to_the_largest_singular_value() {
        let r = DVector::from_vec(vec![1.0, 1.0]);
        let step = min_norm_step(&DMatrix::from_row_slice(2, 2, &[10.0, 0.0, 0.0, 5e-9]), &r, 1e-9);
        assert_eq!(step, DVector::from_vec(vec![-0.1, 0.0]));
        let step = min_norm_step(&DMatrix::from_row_slice(2, 2, &[10.0, 0.0, 0.0, 5e-7]), &r, 1e-9);
        assert!((step - DVector::from_vec(vec![-0.1, -2e6])).norm() < 1e-6, "kept");
        assert_eq!(min_norm_step(&DMatrix::zeros(2, 3), &r, 1e-9), DVector::zeros(3));
        let overflowed = DMatrix::from_row_slice(2, 2, &[f64::INFINITY, 0.0, 0.0, 1.0]);
        assert_eq!(min_norm_step(&overflowed, &r, 1e-9), DVector::zeros(2));
        assert_eq!(damped_step(&overflowed, &r, 1e-3), DVector::zeros(2));
        assert_eq!(min_norm_step(&DMatrix::zeros(0, 3), &DVector::zeros(0), 1e-9), DVector::zeros(3));
        assert_eq!(min_norm_step(&DMatrix::zeros(2, 0), &r, 1e-9), DVector::zeros(0));
    }
}
