//! The workspace (everything an evaluation writes) and the two primitives every algorithm is
//! built on: the residual of the cut-joint constraints and its joint-space Jacobian.
//!
//! Conventions (body i the parent, j the child of a joint):
//! - tree joint: `A_j = A_i C_ij A''(q) C_ji^T`, `r_j = r_i + A_i s'_ij + A_i C_ij d''(q) - A_j s'_ji`;
//! - the state variation of a body is `dz~ = [dr + r~ dpi ; dpi]` (Eq. 32): the velocity of the
//!   body point at the global origin and the angular velocity, both global. A variation made at a
//!   tree joint adds the same `dz~` to every body beyond it, which is what makes the Jacobian
//!   recursive: its columns are `B_k dq_k` (joint coordinates, Eq. 35), `M dq` (attachment vectors,
//!   Eq. 36) and `N dxi` (joint-frame virtual rotations, Eq. 37), mapped to the cut equations by the
//!   Cartesian constraint Jacobian of the cut joint (Eqs. 42-44). Variations common to both chains
//!   of a loop (between the ground and the junction body) cancel (Eq. 42, `Phi_zi + Phi_zj = 0`).
//!   For the orientation equations that holds everywhere; for the point equations it holds
//!   everywhere only because they are resolved in the junction body's frame (`A_p^T d`; in the
//!   global frame a common rotation would turn `d` away from closure). So the Jacobian is exact
//!   and a loop's rows depend on its own chains only: loops sharing no unknowns are independent
//!   blocks.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use crate::model::{Axis, Cut, Design, Equation, Mechanism, Side};
use crate::params::{Field, Unknown};

/// Scratch memory for one mechanism: poses, joint geometry, residual, Jacobian.
#[derive(Clone, Debug)]
pub struct Workspace {
    /// A_b: body frame to global, per body.
    pub body_rot: Vec<Matrix3<f64>>,
    /// r_b: body origin, global, per body.
    pub body_pos: Vec<Vector3<f64>>,
    /// Parent-side joint origin `r_i + A_i s'_ij`, per joint (for a cut joint: P_i).
    pub origin_parent: Vec<Vector3<f64>>,
    /// Parent-side joint frame `A_i C_ij`, per joint, written only for the cut joints whose
    /// equations use it (not spherical ones): the tree joints' Jacobian columns take their axes
    /// from [`Workspace::axes`]. Other entries are stale.
    pub(crate) frame_parent: Vec<Matrix3<f64>>,
    /// Child-side joint origin `r_j + A_j s'_ji`, per joint (for a cut joint: P_j).
    pub origin_child: Vec<Vector3<f64>>,
    /// Child-side joint frame `A_j C_ji`, per joint, written as [`Workspace::frame_parent`].
    pub(crate) frame_child: Vec<Matrix3<f64>>,
    /// The global axis of every joint coordinate's motion (a rotation's, through the child-side
    /// joint origin, or a translation's), at
    /// [`Joint::q_offset`](crate::model::Joint::q_offset): the columns of `H` (Eq. 35).
    pub axes: Vec<Vector3<f64>>,
    /// `Phi`: the cut-joint equations at the last evaluation.
    pub residual: DVector<f64>,
    /// The Jacobian of `Phi` over the unknowns last asked for.
    pub jacobian: DMatrix<f64>,
    /// [`residual`]'s skips ([`visit_skips`]), found at every call.
    skips: Vec<u8>,
    /// The sine and cosine of each angle among the joint coordinates, at
    /// [`Joint::q_offset`](crate::model::Joint::q_offset) (entries of lengths unused), as
    /// forward kinematics took them (a solve's evaluations take the angles it moves only, see
    /// [`forward_with`]).
    turns: Vec<(f64, f64)>,
    /// The angle each entry of [`Workspace::turns`] is the sine and cosine of, and whether they
    /// are `sincos`'s (not [`turned`]).
    turned_at: Vec<(f64, bool)>,
}

impl Workspace {
    /// The workspace for `model`: every buffer sized once.
    pub fn new(model: &Mechanism) -> Workspace {
        let (nb, nj) = (model.bodies.len(), model.joints.len());
        Workspace {
            body_rot: vec![Matrix3::identity(); nb],
            body_pos: vec![Vector3::zeros(); nb],
            origin_parent: vec![Vector3::zeros(); nj],
            frame_parent: vec![Matrix3::identity(); nj],
            origin_child: vec![Vector3::zeros(); nj],
            frame_child: vec![Matrix3::identity(); nj],
            axes: vec![Vector3::zeros(); model.nq],
            residual: DVector::zeros(model.nrows),
            jacobian: DMatrix::zeros(model.nrows, 0),
            skips: vec![0; model.visits.len()],
            turns: vec![(0.0, 1.0); model.nq],
            turned_at: vec![(0.0, true); model.nq],
        }
    }
}

/// The residual `Phi` of the cut-joint equations at `design`, into `ws.residual`, by forward
/// kinematics: the poses of every body along the tree (left in `ws.body_rot`, `ws.body_pos`),
/// then the geometry of every cut joint and its equations. Point equations are resolved in the frame of the
/// loop's junction body, which a motion common to both chains does not change.
///
/// Products with the ground's pose (the identity) and with identity joint frames or zero
/// attachment vectors, common in mechanism files, are skipped: the results are the same to the
/// last bit (a product with the identity is exact), and a residual costs less.
pub fn residual(model: &Mechanism, design: &Design, ws: &mut Workspace) {
    let mut skips = std::mem::take(&mut ws.skips);
    skips.resize(model.visits.len(), 0);
    visit_skips(model, design, |_, _| false, &mut skips);
    forward_with(model, design, ws, &skips, &model.angles, false);
    ws.skips = skips;
}

/// What a visit of forward kinematics skips (bits of [`visit_skips`]): the product with its
/// child-side joint frame, the identity.
const SKIP_FRAME_CHILD: u8 = 1;
/// The product with its child-side attachment vector, zero.
const SKIP_S_CHILD: u8 = 2;

/// For each visit of forward kinematics (`Mechanism::visits`), the products with the child-side
/// joint frame and attachment vector of its joint that `design` lets it skip (an identity frame,
/// a zero vector), leaving out the parameters that `varies(joint, field)` says may change: a
/// solve finds them once for the evaluations of its iteration.
pub(crate) fn visit_skips(model: &Mechanism, design: &Design, varies: impl Fn(usize, Field) -> bool, out: &mut [u8]) {
    for (st, skip) in model.visits.iter().zip(out) {
        let p = &design.joints[st.joint];
        let frame = is_identity(&p.frame_child) && !varies(st.joint, Field::FrameChild);
        let s = is_zero(&p.s_child) && !varies(st.joint, Field::SChild);
        *skip = if frame { SKIP_FRAME_CHILD } else { 0 } | if s { SKIP_S_CHILD } else { 0 };
    }
}

/// [`residual`] with the skips of [`visit_skips`] for `design`, taking the sines and cosines of
/// the angles that `turning` marks only (a solve's evaluations after the first of an iteration
/// leave out the angles it holds: theirs from the first are in the workspace). With `rotate`,
/// an angle within [`SMALL_TURN`] of the one its sine and cosine in the workspace were taken at
/// gets them by [`turned`] from those (a solve's evaluations after the first: its Newton steps
/// are small), the others by `sincos`.
pub(crate) fn forward_with(
    model: &Mechanism,
    design: &Design,
    ws: &mut Workspace,
    skips: &[u8],
    turning: &[bool],
    rotate: bool,
) {
    debug_assert_eq!(skips.len(), model.visits.len(), "a skip for every visit");
    let Workspace {
        body_rot,
        body_pos,
        origin_parent,
        frame_parent,
        origin_child,
        frame_child,
        axes,
        turns,
        turned_at,
        residual,
        ..
    } = ws;
    // The vectors indexed alike cut to one length (the one they have), so that a single bounds
    // test of an index serves all of them.
    let nb = body_rot.len();
    let body_pos = &mut body_pos[..nb];
    let nj = design.joints.len();
    let (joints, params) = (&model.joints[..nj], &design.joints[..nj]);
    let (origin_parent, origin_child) = (&mut origin_parent[..nj], &mut origin_child[..nj]);
    let (frame_parent, frame_child) = (&mut frame_parent[..nj], &mut frame_child[..nj]);
    let nq = design.q.len();
    let (turns, axes) = (&mut turns[..nq], &mut axes[..nq]);
    // The sines and cosines first, a loop with nothing else live across the calls of `sincos`
    // (which costs fewer instructions than taking each where the visit turns its frame).
    // An angle whose sine and cosine in the workspace are `sincos`'s of its very bits is not
    // taken again (a held angle at a solve's first evaluation, a coordinate a step leaves).
    for (((t, (at, exact)), &a), &turn) in turns.iter_mut().zip(&mut turned_at[..nq]).zip(&design.q).zip(turning) {
        if turn && !(*exact && a.to_bits() == at.to_bits()) {
            let d = a - *at;
            let small = rotate && d.abs() <= SMALL_TURN;
            *t = if small { turned(*t, d) } else { libm::sincos(a) };
            (*at, *exact) = (a, !small);
        }
    }
    if !rotate {
        // The ground's pose (no visit's child, so nothing else writes it): an evaluation that
        // turns sines follows one of the same solve that did not, and wrote it.
        body_rot[model.ground] = Matrix3::identity();
        body_pos[model.ground] = Vector3::zeros();
    }
    for (st, &skip) in model.visits.iter().zip(skips) {
        let p = &params[st.joint];
        if st.reversed {
            reversed_visit(st, p, &design.q, turns, axes, body_rot, body_pos, origin_parent, origin_child);
            continue;
        }
        let (o, f) = match st.parent {
            None => (p.s_parent, p.frame_parent),
            Some(b) => {
                let (ai, ri) = (&body_rot[b], &body_pos[b]);
                (ri + ai * p.s_parent, ai * p.frame_parent)
            }
        };
        // A_j C_ji = A_i C_ij A''(q)
        let (fa, fd) = st.kind.pose_in(&f, &design.q, turns, axes, st.q);
        let point = o + fd;
        let aj = if skip & SKIP_FRAME_CHILD != 0 { fa } else { fa * p.frame_child.transpose() };
        body_pos[st.child] = if skip & SKIP_S_CHILD != 0 { point } else { point - aj * p.s_child };
        body_rot[st.child] = aj;
        origin_parent[st.joint] = o;
        origin_child[st.joint] = point;
    }
    // The cut joints' geometry and their equations' residual, in the same loop (one pass over
    // the cuts and the vectors they read; a residual of its own cost a call and its set-up).
    let out = residual.as_mut_slice();
    for c in &model.cuts {
        let k = c.joint;
        let (j, p) = (&joints[k], &params[k]);
        let (aa, ab) = (&body_rot[j.parent], &body_rot[j.child]);
        let (pi, pj) = (body_pos[j.parent] + aa * p.s_parent, body_pos[j.child] + ab * p.s_child);
        origin_parent[k] = pi;
        origin_child[k] = pj;
        let d = pj - pi;
        if c.spherical {
            out[c.row..c.row + 3].copy_from_slice(in_frame_of(model, body_rot, c.junction, &d).as_slice());
            continue;
        }
        let (fp, fc) = (times(aa, &p.frame_parent), times(ab, &p.frame_child));
        frame_parent[k] = fp;
        frame_child[k] = fc;
        let junction = &body_rot[c.junction];
        for (v, eq) in out[c.row..c.row + c.equations.len()].iter_mut().zip(c.equations) {
            *v = match *eq {
                Equation::Point(i) => junction.column(i).dot(&d),
                Equation::AxisPoint(a) => fp.column(a as usize).dot(&d),
                Equation::Dot(a, b) => fp.column(a as usize).dot(&fc.column(b as usize)),
            };
        }
    }
}

/// A tree joint crossed from its child `j` (placed) to its parent `i`: with `F_j = A_j C_ji`
/// and the joint's motion `A''(q)`, `d''(q)`, the parent side is `F_i = F_j A''^T` at
/// `P_i = P_j - F_i d''`, so `A_i = F_i C_ij^T`, `r_i = P_i - A_i s'_ij`. The bodies beyond it
/// turn with the parent relative to the child, so the axes of its coordinates are the joint
/// axes negated (`q` keeps its meaning, the child's motion relative to the parent).
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn reversed_visit(
    st: &crate::model::Visit,
    p: &crate::model::JointParams,
    q: &[f64],
    turns: &[(f64, f64)],
    axes: &mut [Vector3<f64>],
    body_rot: &mut [Matrix3<f64>],
    body_pos: &mut [Vector3<f64>],
    origin_parent: &mut [Vector3<f64>],
    origin_child: &mut [Vector3<f64>],
) {
    let (aj, rj) = match st.parent {
        None => (Matrix3::identity(), Vector3::zeros()),
        Some(b) => (body_rot[b], body_pos[b]),
    };
    let pj = rj + aj * p.s_child;
    let fj = aj * p.frame_child;
    // The motion in the parent-side joint frame (its axes there, written into `axes`).
    let (local, d) = st.kind.pose_in(&Matrix3::identity(), q, turns, axes, st.q);
    let fi = fj * local.transpose();
    for a in &mut axes[st.q..st.q + st.kind.nq()] {
        *a = -(fi * *a);
    }
    let pi = pj - fi * d;
    let ai = fi * p.frame_parent.transpose();
    body_rot[st.child] = ai;
    body_pos[st.child] = pi - ai * p.s_parent;
    origin_parent[st.joint] = pi;
    origin_child[st.joint] = pj;
}

/// The largest change of an angle for which [`turned`] is used.
pub const SMALL_TURN: f64 = 1.0;

/// The largest change of an angle for which [`turned`] takes its shortest polynomials.
pub const TINY_TURN: f64 = 1e-3;

/// The largest change of an angle for which [`turned`] takes its middle polynomials.
const MEDIUM_TURN: f64 = 0.25;

/// The Taylor coefficients of `(sin d - d) / d^3` and `(1 - cos d) / d^2` in powers of `d^2`.
const SIN_TERMS: [f64; 9] = [
    -1.0 / 6.0,
    1.0 / 120.0,
    -1.0 / 5040.0,
    1.0 / 362_880.0,
    -1.0 / 39_916_800.0,
    1.0 / 6_227_020_800.0,
    -1.0 / 1_307_674_368_000.0,
    1.0 / 355_687_428_096_000.0,
    -1.0 / 121_645_100_408_832_000.0,
];
const VERSINE_TERMS: [f64; 10] = [
    0.5,
    -1.0 / 24.0,
    1.0 / 720.0,
    -1.0 / 40_320.0,
    1.0 / 3_628_800.0,
    -1.0 / 479_001_600.0,
    1.0 / 87_178_291_200.0,
    -1.0 / 20_922_789_888_000.0,
    1.0 / 6_402_373_705_728_000.0,
    -1.0 / 2_432_902_008_176_640_000.0,
];

/// `c[0] + z (c[1] + z (c[2] + ...))`, Horner's rule from the last coefficient (on a slice of
/// constant length, whose loop the compiler unrolls); 0 for no coefficients.
#[inline(always)]
fn horner(z: f64, c: &[f64]) -> f64 {
    match c.split_last() {
        Some((&last, rest)) => rest.iter().rev().fold(last, |p, &k| k + z * p),
        None => 0.0,
    }
}

/// `(sin(b + d), cos(b + d))` from `t = (sin b, cos b)`, for `|d| <= SMALL_TURN`: `t` turned by
/// `d`, with `sin d` and `1 - cos d` from their Taylor polynomials, as long as `|d|` needs for
/// their first terms left out to stay below 1e-17: to `d^3` and `d^4` within [`TINY_TURN`] (the
/// late steps of a Newton iteration), to `d^11` and `d^12` within 0.25, to `d^19` and `d^20`
/// beyond. It costs fewer instructions than a `sincos` and adds a few units of 1e-16 at most to
/// the error of `t` (the absolute error, which is what the poses see): a solve takes `sincos`
/// again at its first evaluation of an iteration and after a few turned ones in a row (the
/// solver's `MAX_ROTATIONS`).
#[inline]
pub fn turned(t: (f64, f64), d: f64) -> (f64, f64) {
    let z = d * d;
    let a = d.abs();
    // The first terms left out are below 8.4e-18 and 1.4e-21 within TINY_TURN, 2.4e-18 and
    // 4.3e-20 within 0.25, 2e-20 and 9e-22 (1/21! and 1/22!) within 1.
    let (sin, versine) = if a <= TINY_TURN {
        (horner(z, &SIN_TERMS[..1]), horner(z, &VERSINE_TERMS[..2]))
    } else if a <= MEDIUM_TURN {
        (horner(z, &SIN_TERMS[..5]), horner(z, &VERSINE_TERMS[..6]))
    } else {
        (horner(z, &SIN_TERMS), horner(z, &VERSINE_TERMS))
    };
    let (sin, versine) = (d + d * z * sin, z * versine);
    let (s, c) = t;
    (s + (c * sin - s * versine), c - (s * sin + c * versine))
}

/// Whether `a` and `b` hold the same bits: the differences are or-ed, one test in all instead
/// of a compare and branch per entry.
#[inline]
fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0, |d, (x, y)| d | (x.to_bits() ^ y.to_bits())) == 0
}

const IDENTITY: [f64; 9] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];

/// Whether `m` is exactly the identity (a -0.0 entry does not count: the product is taken, which
/// gives the same result).
#[inline]
fn is_identity(m: &Matrix3<f64>) -> bool {
    same_bits(m.as_slice(), &IDENTITY)
}

#[inline]
fn is_zero(v: &Vector3<f64>) -> bool {
    same_bits(v.as_slice(), &[0.0; 3])
}

/// `a b`, without the product when `b` is the identity.
#[inline]
fn times(a: &Matrix3<f64>, b: &Matrix3<f64>) -> Matrix3<f64> {
    if is_identity(b) { *a } else { a * b }
}

fn axis(m: &Matrix3<f64>, a: Axis) -> Vector3<f64> {
    m.column(a as usize).into_owned()
}

/// A global vector `v` in the frame of body `b` (`v` itself when `b` is the ground, whose
/// rotation is the identity: the product would give the same bits).
#[inline]
fn in_frame_of(model: &Mechanism, body_rot: &[Matrix3<f64>], b: usize, v: &Vector3<f64>) -> Vector3<f64> {
    if b == model.ground { *v } else { body_rot[b].tr_mul(v) }
}

/// A first-order variation of the geometry of one cut joint: how its two points move and how its
/// two joint frames rotate (global vectors).
#[derive(Clone, Copy, Default)]
struct Variation {
    d_parent_point: Vector3<f64>,
    rot_parent_frame: Vector3<f64>,
    d_child_point: Vector3<f64>,
    rot_child_frame: Vector3<f64>,
}

/// The linearised equations of cut `c` (the rows of the Cartesian constraint Jacobian applied to
/// a variation), given to `put(row offset, value)`.
#[inline]
fn cut_variation(model: &Mechanism, c: &Cut, ws: &Workspace, v: &Variation, mut put: impl FnMut(usize, f64)) {
    let k = c.joint;
    let dd = v.d_child_point - v.d_parent_point;
    if c.spherical {
        // The common cut (the paper's): the three point equations at once.
        let rows = in_frame_of(model, &ws.body_rot, c.junction, &dd);
        for e in 0..3 {
            put(e, rows[e]);
        }
        return;
    }
    let junction = &ws.body_rot[c.junction];
    for (e, eq) in c.equations.iter().enumerate() {
        let value = match *eq {
            Equation::Point(i) => junction.column(i).dot(&dd),
            Equation::AxisPoint(a) => {
                let u = axis(&ws.frame_parent[k], a);
                let d = ws.origin_child[k] - ws.origin_parent[k];
                v.rot_parent_frame.cross(&u).dot(&d) + u.dot(&dd)
            }
            Equation::Dot(a, b) => {
                let u = axis(&ws.frame_parent[k], a);
                let w = axis(&ws.frame_child[k], b);
                v.rot_parent_frame.cross(&u).dot(&w) + u.dot(&v.rot_child_frame.cross(&w))
            }
        };
        put(e, value);
    }
}

/// The state variation `dz~ = (v, omega)` that a unit change of a tree joint's unknown gives the
/// bodies beyond it: a column of B (Eq. 35), M (Eq. 36) or N (Eq. 37).
#[inline(always)]
fn tree_column(model: &Mechanism, ws: &Workspace, u: &Unknown, source: Source) -> (Vector3<f64>, Vector3<f64>) {
    let rotation_about = |point: Vector3<f64>, axis: Vector3<f64>| (point.cross(&axis), axis);
    match source {
        Source::Rotation { axis, joint } => return rotation_about(ws.origin_child[joint], ws.axes[axis]),
        Source::Translation { axis } => return (ws.axes[axis], Vector3::zeros()),
        Source::Design => {}
    }
    let k = u.joint;
    let j = &model.joints[k];
    let l = u.component;
    // A joint crossed from its child moves the bodies on its parent's side: the opposite motion.
    let sign = if j.reversed { -1.0 } else { 1.0 };
    let (lin, ang) = match u.field {
        Field::Q => unreachable!("joint coordinates have their source"),
        Field::SParent => (ws.body_rot[j.parent].column(l).into_owned(), Vector3::zeros()),
        Field::SChild => (-ws.body_rot[j.child].column(l).into_owned(), Vector3::zeros()),
        Field::FrameParent => rotation_about(ws.origin_parent[k], ws.body_rot[j.parent].column(l).into_owned()),
        Field::FrameChild => rotation_about(ws.origin_child[k], -ws.body_rot[j.child].column(l).into_owned()),
    };
    (lin * sign, ang * sign)
}

/// How a tree joint's unknown moves the bodies beyond it, resolved once for a column.
#[derive(Clone, Copy, Debug)]
enum Source {
    /// A rotation coordinate: about `Workspace::axes[axis]` through the child-side origin of
    /// `joint`.
    Rotation { axis: usize, joint: usize },
    /// A translation coordinate: along `Workspace::axes[axis]`.
    Translation { axis: usize },
    /// A design parameter (attachment vector or joint frame).
    Design,
}

impl Source {
    fn of(model: &Mechanism, u: &Unknown) -> Source {
        let j = &model.joints[u.joint];
        match u.field {
            Field::Q if j.kind.is_angle(u.component) => {
                Source::Rotation { axis: j.q_offset + u.component, joint: u.joint }
            }
            Field::Q => Source::Translation { axis: j.q_offset + u.component },
            _ => Source::Design,
        }
    }
}

/// The joint-space Jacobian of every cut equation with respect to `unknowns`, into
/// `ws.jacobian` (rows: cut equations in order; columns: unknowns in order), at the design
/// [`residual`] last ran on. Prepares its [`Columns`] on every call; a caller
/// that evaluates the same unknowns again and again prepares them once and calls
/// [`jacobian_into`].
pub fn jacobian(model: &Mechanism, ws: &mut Workspace, unknowns: &[Unknown]) {
    let mut j = std::mem::replace(&mut ws.jacobian, DMatrix::zeros(0, 0));
    if j.ncols() != unknowns.len() || j.nrows() != model.nrows {
        j = DMatrix::zeros(model.nrows, unknowns.len());
    } else {
        j.fill(0.0);
    }
    let columns = Columns::new(model, unknowns, |c| Some(model.cuts[c].row));
    jacobian_into(model, ws, &columns, |r, c, v| j.view_mut((r, c), (v.len(), 1)).copy_from_slice(v));
    ws.jacobian = j;
}

/// The columns of a Jacobian, prepared once for a list of unknowns: each unknown with the cut
/// equations it moves (which cut, on which side, and the row where the caller wants the cut's
/// first equation). Lets a solver assemble one block of a block-diagonal Jacobian alone, in the
/// layout it wants, without looking the structure up at every evaluation.
#[derive(Clone, Debug, Default)]
pub struct Columns {
    /// The entries of a joint coordinate on a spherical cut (the common case: every entry of
    /// the paper's four-bar), each resolved to the workspace vectors it is made of.
    points: Vec<PointEntry>,
    /// The columns with other entries, each with those entries only.
    columns: Vec<Column>,
    effects: Vec<Effect>,
}

/// One column with entries that are not [`PointEntry`]s: its index, its unknown, how the
/// unknown moves the bodies, and those entries, `Columns::effects[start..end]`.
#[derive(Clone, Copy, Debug)]
struct Column {
    index: usize,
    unknown: Unknown,
    source: Source,
    start: usize,
    end: usize,
}

/// A tree joint coordinate's entry on a spherical cut: the motion of one cut point,
/// `+-(o x a + a x P)` for a rotation about the axis `a` through `o` or `+-a` for a translation
/// along it, in the junction's frame.
#[derive(Clone, Copy, Debug)]
struct PointEntry {
    column: usize,
    row: usize,
    /// [`Workspace::axes`] index of the coordinate's axis.
    axis: usize,
    /// The coordinate's joint, whose child-side origin `o` the rotation's axis goes through;
    /// `None` for a translation.
    rotation: Option<usize>,
    point: SphericalEffect,
}

/// One cut that a column's unknown moves.
#[derive(Clone, Copy, Debug)]
struct Effect {
    cut: usize,
    /// The side a tree joint moves; `None` for a design parameter of the cut joint itself.
    side: Option<Side>,
    row: usize,
    /// For a tree joint's effect on a spherical cut, resolved once: the cut point that moves.
    spherical: Option<SphericalEffect>,
}

/// A tree joint's effect on a spherical cut: only the cut point of one side moves, and the rows
/// are that point's motion (negated on the parent side) in the junction's frame.
#[derive(Clone, Copy, Debug)]
struct SphericalEffect {
    /// The cut joint (whose origins the workspace holds).
    joint: usize,
    /// Whether the point is the child side's (`P_j`, +) rather than the parent's (`P_i`, -).
    child: bool,
    /// The junction body, `None` when it is the ground (no rotation to apply).
    junction: Option<usize>,
}

impl Columns {
    /// The columns of `unknowns` for the cuts whose first row `first_row(cut)` gives (`None`:
    /// the cut is left out).
    pub fn new(model: &Mechanism, unknowns: &[Unknown], first_row: impl Fn(usize) -> Option<usize>) -> Columns {
        let mut all = Columns::default();
        for (index, u) in unknowns.iter().enumerate() {
            let start = all.effects.len();
            let source = Source::of(model, u);
            if model.joints[u.joint].cut {
                let cut = model.cut_index(u.joint);
                if let Some(row) = first_row(cut) {
                    all.effects.push(Effect { cut, side: None, row, spherical: None });
                }
            } else {
                for &(cut, side) in &model.effects[u.joint] {
                    let Some(row) = first_row(cut) else { continue };
                    let c = &model.cuts[cut];
                    let spherical = c.spherical.then(|| SphericalEffect {
                        joint: c.joint,
                        child: side == Side::Child,
                        junction: (c.junction != model.ground).then_some(c.junction),
                    });
                    let coordinate = match source {
                        Source::Rotation { axis, joint } => Some((axis, Some(joint))),
                        Source::Translation { axis } => Some((axis, None)),
                        Source::Design => None,
                    };
                    match (spherical, coordinate) {
                        (Some(point), Some((axis, rotation))) => {
                            all.points.push(PointEntry { column: index, row, axis, rotation, point })
                        }
                        _ => all.effects.push(Effect { cut, side: Some(side), row, spherical }),
                    }
                }
            }
            if all.effects.len() > start {
                all.columns.push(Column { index, unknown: *u, source, start, end: all.effects.len() });
            }
        }
        all
    }
}

/// The non-zero entries of the Jacobian columns `columns`, a cut's rows of a column at a time,
/// given to `put(first row, column, values)` (`values[i]` is the entry of row `first row + i`;
/// the entries it does not give are zero, and the same for the same `columns`: a caller's matrix
/// holds zeros there), at the design the last evaluation ran on.
pub fn jacobian_into(model: &Mechanism, ws: &Workspace, columns: &Columns, mut put: impl FnMut(usize, usize, &[f64])) {
    for e in &columns.points {
        let a = ws.axes[e.axis];
        // A rotation about `a` through `o` moves the cut point `P` by `a x (P - o)` (the state
        // variation `(o x a, a)` of Eq. 32 in one cross product), a translation along `a` by `a`.
        let rows = match e.rotation {
            Some(joint) => spherical_rows(ws, &e.point, |p| a.cross(&(p - ws.origin_child[joint]))),
            None => spherical_rows(ws, &e.point, |_| a),
        };
        put(e.row, e.column, rows.as_slice());
    }
    for &Column { index: col, unknown: ref u, source, start, end } in &columns.columns {
        let effects = &columns.effects[start..end];
        let Some(first) = effects.first() else { continue };
        if first.side.is_none() {
            // A design parameter of the cut joint itself: Phi_s and Phi_xi of Eqs. 20-21.
            let joint = &model.joints[u.joint];
            let c = &model.cuts[first.cut];
            let l = u.component;
            let (aa, ab) = (ws.body_rot[joint.parent], ws.body_rot[joint.child]);
            let mut v = Variation::default();
            match u.field {
                Field::SParent => v.d_parent_point = aa.column(l).into_owned(),
                Field::SChild => v.d_child_point = ab.column(l).into_owned(),
                Field::FrameParent => v.rot_parent_frame = aa.column(l).into_owned(),
                Field::FrameChild => v.rot_child_frame = ab.column(l).into_owned(),
                Field::Q => unreachable!("cut joints have no coordinates"),
            }
            let mut rows = [0.0; 6];
            cut_variation(model, c, ws, &v, |e, value| rows[e] = value);
            put(first.row, col, &rows[..c.equations.len()]);
            continue;
        }
        let (lin, ang) = tree_column(model, ws, u, source);
        for e in effects {
            if let Some(sph) = e.spherical {
                put(e.row, col, spherical_rows(ws, &sph, |p| lin + ang.cross(p)).as_slice());
                continue;
            }
            let Some(side) = e.side else { continue };
            let c = &model.cuts[e.cut];
            let mut rows = [0.0; 6];
            let n = tree_effect(model, c, ws, side, &lin, &ang, &mut rows);
            put(e.row, col, &rows[..n]);
        }
    }
}

/// A spherical cut's three rows for a variation of the bodies on the side of `sph` that moves a
/// point `P` of them by `motion(P)` (`lin + ang x P` for the state variation `(lin, ang)`): only
/// that side's cut point moves, so `d = P_j - P_i` changes by `+-motion(P)`, resolved in the
/// junction's frame (none for the ground).
#[inline(always)]
fn spherical_rows(
    ws: &Workspace,
    sph: &SphericalEffect,
    motion: impl Fn(&Vector3<f64>) -> Vector3<f64>,
) -> Vector3<f64> {
    let (point, sign) =
        if sph.child { (&ws.origin_child[sph.joint], 1.0) } else { (&ws.origin_parent[sph.joint], -1.0) };
    let v = motion(point);
    let v = match sph.junction {
        None => v,
        Some(b) => ws.body_rot[b].tr_mul(&v),
    };
    v * sign
}

/// The rows of cut `c` for the state variation `(lin, ang)` of the bodies on its `side`, into
/// `rows`; returns how many. Kept out of line: the common spherical cut does not need it, and
/// inlined, its set-up would be paid by every column.
#[inline(never)]
fn tree_effect(
    model: &Mechanism,
    c: &Cut,
    ws: &Workspace,
    side: Side,
    lin: &Vector3<f64>,
    ang: &Vector3<f64>,
    rows: &mut [f64; 6],
) -> usize {
    let k = c.joint;
    let mut v = Variation::default();
    match side {
        Side::Parent => {
            v.d_parent_point = lin + ang.cross(&ws.origin_parent[k]);
            v.rot_parent_frame = *ang;
        }
        Side::Child => {
            v.d_child_point = lin + ang.cross(&ws.origin_child[k]);
            v.rot_child_frame = *ang;
        }
    }
    cut_variation(model, c, ws, &v, |e, value| rows[e] = value);
    c.equations.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `turned`'s polynomials are the Taylor series of `sin` and `1 - cos`: each coefficient
    /// `(-1)^(k+1) / (2k+3)!` and `(-1)^k / (2k+2)!`, with the factorials multiplied out (exact in
    /// f64 to 22!), to the bit.
    #[test]
    fn the_turn_polynomials_are_the_taylor_series() {
        let factorial = |n: u32| (1..=n).map(f64::from).product::<f64>();
        for (k, &c) in SIN_TERMS.iter().enumerate() {
            let sign = if k % 2 == 0 { -1.0 } else { 1.0 };
            assert_eq!(c, sign / factorial(2 * k as u32 + 3), "sin term {k}");
        }
        for (k, &c) in VERSINE_TERMS.iter().enumerate() {
            let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
            assert_eq!(c, sign / factorial(2 * k as u32 + 2), "versine term {k}");
        }
    }
}
