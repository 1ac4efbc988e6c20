//! From the file to the validated model: names, values, spanning tree, cuts and loops.
//!
//! [`build`] runs the steps in order: [`index_bodies`], [`parse_joint`] for each joint,
//! [`SpanningTree::grow`], [`cut_closing_joints`], [`number_coordinates`], [`close_loops`] and
//! [`visits`].

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};

use nalgebra::{Matrix3, Vector3};

use super::{Cut, Design, Joint, JointFile, JointKind, JointParams, Mechanism, MechanismFile, Side, Visit};
use crate::rotation::{RotationError, rotation_from_values};

/// Bounds on the size of a mechanism, so that a hostile file cannot exhaust memory.
pub const MAX_BODIES: usize = 200_000;
/// Most joints a mechanism file may have.
pub const MAX_JOINTS: usize = 400_000;

/// Why a mechanism file is not a mechanism. Each variant names the joint or body, the field and
/// the counts where they matter; the text is one line.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum ModelError {
    /// The mechanism's name is empty.
    NoName,
    /// More bodies than [`MAX_BODIES`] or joints than [`MAX_JOINTS`].
    TooLarge {
        /// Bodies in the file.
        bodies: usize,
        /// Joints in the file.
        joints: usize,
    },
    /// A body's name is empty.
    EmptyBodyName,
    /// Two bodies have this name.
    DuplicateBody {
        /// The name.
        body: String,
    },
    /// The ground is not one of the bodies.
    UnknownGround {
        /// The ground's name as given.
        ground: String,
    },
    /// A joint's name is empty or has '.', ',' or '=' (the separators of a request).
    JointName {
        /// The name.
        joint: String,
    },
    /// Two joints have this name.
    DuplicateJoint {
        /// The name.
        joint: String,
    },
    /// A joint's type is none of the six.
    UnknownType {
        /// The joint.
        joint: String,
        /// The type as given.
        kind: String,
    },
    /// A joint names a body that is not in the file.
    UnknownBody {
        /// The joint.
        joint: String,
        /// The body as given.
        body: String,
    },
    /// A joint's parent and child are one body.
    SameBody {
        /// The joint.
        joint: String,
    },
    /// An attachment vector without 3 values.
    Values {
        /// The joint.
        joint: String,
        /// `s_parent` or `s_child`.
        field: &'static str,
        /// How many were given.
        given: usize,
    },
    /// A value that is NaN or infinite.
    NotFinite {
        /// The joint.
        joint: String,
        /// `s_parent`, `s_child` or `q`.
        field: &'static str,
    },
    /// A frame matrix that is not 3 rows of 3 entries.
    FrameShape {
        /// The joint.
        joint: String,
        /// `frame_parent` or `frame_child`.
        field: &'static str,
    },
    /// A frame that is no rotation.
    Rotation {
        /// The joint.
        joint: String,
        /// `frame_parent` or `frame_child`.
        field: &'static str,
        /// Why not.
        error: RotationError,
    },
    /// Both `q` and `q_deg` are given.
    QAndQDeg {
        /// The joint.
        joint: String,
    },
    /// Estimates whose count is not the joint's number of coordinates.
    Coordinates {
        /// The joint.
        joint: String,
        /// Its type.
        kind: JointKind,
        /// How many were given.
        given: usize,
    },
    /// `coordinate_names` whose count is not the joint's number of coordinates.
    CoordinateNames {
        /// The joint.
        joint: String,
        /// The joint's number of coordinates.
        expected: usize,
        /// How many were given.
        given: usize,
    },
    /// No chain of joints leads from the ground to this body.
    NotConnected {
        /// The body.
        body: String,
    },
}

impl std::fmt::Display for ModelError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        use ModelError::*;
        match self {
            NoName => write!(f, "name must not be empty"),
            TooLarge { bodies, joints } => {
                write!(
                    f,
                    "{bodies} bodies and {joints} joints exceed the limits ({MAX_BODIES} bodies, {MAX_JOINTS} joints)"
                )
            }
            EmptyBodyName => write!(f, "body names must not be empty"),
            DuplicateBody { body } => write!(f, "duplicate body name '{body}'"),
            UnknownGround { ground } => write!(f, "ground '{ground}' is not one of the bodies"),
            JointName { joint } => write!(f, "joint name '{joint}' must be non-empty without '.', ',' or '='"),
            DuplicateJoint { joint } => write!(f, "duplicate joint name '{joint}'"),
            UnknownType { joint, kind } => {
                write!(
                    f,
                    "joint {joint}: unknown type '{kind}' (fixed, revolute, prismatic, cylindrical, universal or spherical)"
                )
            }
            UnknownBody { joint, body } => write!(f, "joint {joint}: unknown body '{body}'"),
            SameBody { joint } => write!(f, "joint {joint}: parent and child are the same body"),
            Values { joint, field, given } => write!(f, "joint {joint}: {field} needs 3 values, not {given}"),
            NotFinite { joint, field } => write!(f, "joint {joint}: {field} has a non-finite value"),
            FrameShape { joint, field } => {
                write!(f, "joint {joint}: {field}: a frame matrix must have 3 rows of 3 entries")
            }
            Rotation { joint, field, error } => write!(f, "joint {joint}: {field}: {error}"),
            QAndQDeg { joint } => write!(f, "joint {joint}: give q or q_deg, not both"),
            Coordinates { joint, kind, given } => {
                write!(f, "joint {joint}: a {} joint has {} coordinates, {given} given", kind.name(), kind.nq())
            }
            CoordinateNames { joint, expected, given } => {
                write!(f, "joint {joint}: coordinate_names needs {expected} names, not {given}")
            }
            NotConnected { body } => write!(f, "body '{body}' is not connected to the ground"),
        }
    }
}

impl std::error::Error for ModelError {}

pub(super) fn build(file: MechanismFile) -> Result<Mechanism, ModelError> {
    let mut warnings = Vec::new();
    if file.name.trim().is_empty() {
        return Err(ModelError::NoName);
    }
    if file.bodies.len() > MAX_BODIES || file.joints.len() > MAX_JOINTS {
        return Err(ModelError::TooLarge { bodies: file.bodies.len(), joints: file.joints.len() });
    }
    let body_index = index_bodies(&file.bodies)?;
    let ground = *body_index
        .get(file.ground.as_str())
        .ok_or_else(|| ModelError::UnknownGround { ground: file.ground.clone() })?;

    let mut joints = Vec::with_capacity(file.joints.len());
    let mut params = Vec::with_capacity(file.joints.len());
    let mut q_estimates = Vec::with_capacity(file.joints.len());
    let mut joint_names = HashMap::new();
    for jf in &file.joints {
        if joint_names.insert(jf.name.as_str(), joints.len()).is_some() {
            return Err(ModelError::DuplicateJoint { joint: jf.name.clone() });
        }
        let parsed = parse_joint(jf, &body_index, &mut warnings)?;
        joints.push(parsed.joint);
        params.push(parsed.params);
        q_estimates.push(parsed.q);
    }

    let tree = SpanningTree::grow(&mut joints, file.bodies.len(), ground);
    if let Some(b) = tree.reached.iter().position(|r| !r) {
        return Err(ModelError::NotConnected { body: file.bodies[b].clone() });
    }
    cut_closing_joints(&mut joints, &tree.in_tree, &mut warnings);
    let (nq, q) = number_coordinates(&mut joints, &q_estimates, &mut warnings);
    let loops = close_loops(&joints, &tree);

    let joint_by_name = joints.iter().enumerate().map(|(k, j)| (j.name.clone(), k)).collect();
    let mut angles = vec![false; nq];
    for &k in &tree.order {
        let j = &joints[k];
        for c in 0..j.kind.nq() {
            angles[j.q_offset + c] = j.kind.is_angle(c);
        }
    }
    Ok(Mechanism {
        visits: visits(&joints, &tree.order, ground),
        angles,
        name: file.name.clone(),
        bodies: file.bodies.clone(),
        ground,
        joints,
        tree: tree.order,
        body_joint: tree.body_joint,
        joint_by_name,
        cuts: loops.cuts,
        cut_of_joint: loops.cut_of_joint,
        effects: loops.effects,
        nq,
        nrows: loops.rows,
        nominal: Design { q, joints: params },
        warnings,
        source: file,
    })
}

/// Each body's index by name; names non-empty and unique.
fn index_bodies(bodies: &[String]) -> Result<HashMap<&str, usize>, ModelError> {
    let mut body_index = HashMap::new();
    for (i, b) in bodies.iter().enumerate() {
        if b.trim().is_empty() {
            return Err(ModelError::EmptyBodyName);
        }
        if body_index.insert(b.as_str(), i).is_some() {
            return Err(ModelError::DuplicateBody { body: b.clone() });
        }
    }
    Ok(body_index)
}

/// One joint as the file gives it, checked: the joint (not yet placed in the tree), its design
/// parameters and its coordinates' estimates (zeros where the file gives none).
struct ParsedJoint {
    joint: Joint,
    params: JointParams,
    q: Vec<f64>,
}

fn parse_joint(
    jf: &JointFile,
    body_index: &HashMap<&str, usize>,
    warnings: &mut Vec<String>,
) -> Result<ParsedJoint, ModelError> {
    let n = &jf.name;
    if n.trim().is_empty() || n.contains('.') || n.contains(',') || n.contains('=') {
        return Err(ModelError::JointName { joint: n.clone() });
    }
    let kind = JointKind::parse(&jf.kind)
        .ok_or_else(|| ModelError::UnknownType { joint: n.clone(), kind: jf.kind.clone() })?;
    let body = |b: &str| {
        body_index.get(b).copied().ok_or_else(|| ModelError::UnknownBody { joint: n.clone(), body: b.to_string() })
    };
    let (parent, child) = (body(&jf.parent)?, body(&jf.child)?);
    if parent == child {
        return Err(ModelError::SameBody { joint: n.clone() });
    }
    let vec3 = |v: &Option<Vec<f64>>, field: &'static str| -> Result<Vector3<f64>, ModelError> {
        match v {
            None => Ok(Vector3::zeros()),
            Some(v) if v.len() != 3 => Err(ModelError::Values { joint: n.clone(), field, given: v.len() }),
            Some(v) if v.iter().any(|x| !x.is_finite()) => Err(ModelError::NotFinite { joint: n.clone(), field }),
            Some(v) => Ok(Vector3::new(v[0], v[1], v[2])),
        }
    };
    let mut frame = |f: &Option<super::Frame>, field: &'static str| -> Result<Matrix3<f64>, ModelError> {
        let Some(f) = f else { return Ok(Matrix3::identity()) };
        let values = f.values().map_err(|_| ModelError::FrameShape { joint: n.clone(), field })?;
        let (r, warning) =
            rotation_from_values(&values).map_err(|error| ModelError::Rotation { joint: n.clone(), field, error })?;
        if let Some(w) = warning {
            warnings.push(format!("joint {n}: {field}: {w}"));
        }
        Ok(r)
    };
    let params = JointParams {
        s_parent: vec3(&jf.s_parent, "s_parent")?,
        s_child: vec3(&jf.s_child, "s_child")?,
        frame_parent: frame(&jf.frame_parent, "frame_parent")?,
        frame_child: frame(&jf.frame_child, "frame_child")?,
    };
    let q = estimates(jf, kind)?;
    let coordinate_names = match &jf.coordinate_names {
        Some(names) if names.len() != kind.nq() => {
            return Err(ModelError::CoordinateNames { joint: n.clone(), expected: kind.nq(), given: names.len() });
        }
        Some(names) => names.clone(),
        None if kind.nq() == 1 => vec![n.clone()],
        None => (1..=kind.nq()).map(|k| format!("{n}_{k}")).collect(),
    };
    let joint = Joint {
        name: n.clone(),
        kind,
        parent,
        child,
        cut: jf.cut,
        auto_cut: false,
        reversed: false,
        q_offset: 0,
        coordinate_names,
    };
    Ok(ParsedJoint { joint, params, q })
}

/// A joint's coordinate estimates, from `q` or `q_deg` (angles converted), zeros if neither.
fn estimates(jf: &JointFile, kind: JointKind) -> Result<Vec<f64>, ModelError> {
    let n = &jf.name;
    let q = match (&jf.q, &jf.q_deg) {
        (Some(_), Some(_)) => return Err(ModelError::QAndQDeg { joint: n.clone() }),
        (Some(q), None) => q.clone(),
        (None, Some(qd)) => {
            qd.iter().enumerate().map(|(k, v)| if kind.is_angle(k) { v.to_radians() } else { *v }).collect()
        }
        (None, None) => return Ok(vec![0.0; kind.nq()]),
    };
    if q.len() != kind.nq() {
        return Err(ModelError::Coordinates { joint: n.clone(), kind, given: q.len() });
    }
    if q.iter().any(|x| !x.is_finite()) {
        return Err(ModelError::NotFinite { joint: n.clone(), field: "q" });
    }
    Ok(q)
}

/// The spanning tree from the ground: which joint places each body, from which body, in which
/// order.
struct SpanningTree {
    /// Whether the tree reaches each body.
    reached: Vec<bool>,
    /// The tree joint that places each body (none for the ground).
    body_joint: Vec<Option<usize>>,
    /// The body each body is placed from (the ground for the ground).
    tree_parent: Vec<usize>,
    /// Whether each joint is in the tree.
    in_tree: Vec<bool>,
    /// The tree joints in the order they are traversed.
    order: Vec<usize>,
    /// The bodies in the order the tree places them.
    placed: Vec<usize>,
}

impl SpanningTree {
    /// Prim's order from the ground: among the joints leading from a reached body to a new one,
    /// take the one least preferred as a cut first; joints closing a loop stay out of the tree.
    /// A joint is traversed from its parent to its child, or, when no such joint is left, from
    /// its child to its parent (a joint written pointing towards the ground, marked `reversed`):
    /// a file whose joints all point away from the ground gets the tree it would get without the
    /// second direction.
    fn grow(joints: &mut [Joint], nb: usize, ground: usize) -> SpanningTree {
        let mut outgoing: Vec<Vec<(bool, usize)>> = vec![Vec::new(); nb];
        for (k, j) in joints.iter().enumerate() {
            if !j.cut {
                outgoing[j.parent].push((false, k));
                outgoing[j.child].push((true, k));
            }
        }
        let preference: Vec<u8> = joints.iter().map(|j| j.kind.cut_preference()).collect();
        let mut t = SpanningTree {
            reached: vec![false; nb],
            body_joint: vec![None; nb],
            tree_parent: vec![ground; nb],
            in_tree: vec![false; joints.len()],
            order: Vec::new(),
            placed: Vec::new(),
        };
        let mut heap = BinaryHeap::new();
        t.reached[ground] = true;
        let push = |heap: &mut BinaryHeap<_>, body: usize| {
            for &(reversed, k) in &outgoing[body] {
                heap.push(Reverse((reversed, preference[k], k)));
            }
        };
        push(&mut heap, ground);
        while let Some(Reverse((reversed, _, k))) = heap.pop() {
            let (from, to) =
                if reversed { (joints[k].child, joints[k].parent) } else { (joints[k].parent, joints[k].child) };
            if t.reached[to] {
                continue;
            }
            t.reached[to] = true;
            t.body_joint[to] = Some(k);
            t.tree_parent[to] = from;
            t.in_tree[k] = true;
            joints[k].reversed = reversed;
            t.order.push(k);
            t.placed.push(to);
            push(&mut heap, to);
        }
        t
    }
}

/// Cuts every joint the file did not cut that the tree left out (it closes a loop).
fn cut_closing_joints(joints: &mut [Joint], in_tree: &[bool], warnings: &mut Vec<String>) {
    for (k, j) in joints.iter_mut().enumerate() {
        if !j.cut && !in_tree[k] {
            j.cut = true;
            j.auto_cut = true;
            warnings.push(format!("joint {} cut automatically to close a loop", j.name));
        }
    }
}

/// Numbers the tree joints' coordinates in file order: each joint's offset, the number of
/// coordinates and their estimates.
fn number_coordinates(joints: &mut [Joint], q_estimates: &[Vec<f64>], warnings: &mut Vec<String>) -> (usize, Vec<f64>) {
    let mut nq = 0;
    let mut q = Vec::new();
    for (j, est) in joints.iter_mut().zip(q_estimates) {
        if j.cut {
            if est.iter().any(|v| *v != 0.0) {
                warnings.push(format!("joint {}: is cut, its q estimates are ignored", j.name));
            }
            continue;
        }
        j.q_offset = nq;
        nq += j.kind.nq();
        q.extend_from_slice(est);
    }
    (nq, q)
}

/// The loops the cut joints close: each cut's chains, which cuts each tree joint moves, and the
/// rows of the residual.
struct Loops {
    cuts: Vec<Cut>,
    cut_of_joint: Vec<Option<usize>>,
    effects: Vec<Vec<(usize, Side)>>,
    rows: usize,
}

/// For each cut joint, the chains of tree joints from the junction body (the deepest body
/// common to both paths to the ground) to its two bodies.
fn close_loops(joints: &[Joint], tree: &SpanningTree) -> Loops {
    let mut depth = vec![0usize; tree.reached.len()];
    for &to in &tree.placed {
        depth[to] = depth[tree.tree_parent[to]] + 1;
    }
    let mut loops = Loops {
        cuts: Vec::new(),
        cut_of_joint: vec![None; joints.len()],
        effects: vec![Vec::new(); joints.len()],
        rows: 0,
    };
    for (k, j) in joints.iter().enumerate() {
        if !j.cut {
            continue;
        }
        let (mut a, mut b) = (j.parent, j.child);
        let (mut chain_a, mut chain_b) = (Vec::new(), Vec::new());
        while a != b {
            if depth[a] >= depth[b] {
                chain_a.push(tree.body_joint[a].expect("non-ground body has a tree joint"));
                a = tree.tree_parent[a];
            } else {
                chain_b.push(tree.body_joint[b].expect("non-ground body has a tree joint"));
                b = tree.tree_parent[b];
            }
        }
        chain_a.reverse();
        chain_b.reverse();
        let c = loops.cuts.len();
        loops.cut_of_joint[k] = Some(c);
        for &t in &chain_a {
            loops.effects[t].push((c, Side::Parent));
        }
        for &t in &chain_b {
            loops.effects[t].push((c, Side::Child));
        }
        let equations = j.kind.cut_equations();
        loops.cuts.push(Cut {
            joint: k,
            row: loops.rows,
            equations,
            spherical: j.kind == JointKind::Spherical,
            junction: a,
            parent_chain: chain_a,
            child_chain: chain_b,
        });
        loops.rows += equations.len();
    }
    loops
}

/// The tree joints as the kinematics visit them: from the body placed earlier to the one it
/// places (the ground as no body).
fn visits(joints: &[Joint], order: &[usize], ground: usize) -> Vec<Visit> {
    order
        .iter()
        .map(|&k| {
            let j = &joints[k];
            let (from, to) = if j.reversed { (j.child, j.parent) } else { (j.parent, j.child) };
            Visit {
                joint: k,
                parent: (from != ground).then_some(from),
                child: to,
                q: j.q_offset,
                kind: j.kind,
                reversed: j.reversed,
            }
        })
        .collect()
}
