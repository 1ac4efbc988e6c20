//! From the file to the validated model: names, values, spanning tree, cuts and loops.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};

use nalgebra::{Matrix3, Vector3};

use super::{Cut, Design, Joint, JointKind, JointParams, Mechanism, MechanismFile, Side, Visit};
use crate::rotation::rotation_from_values;

/// Bounds on the size of a mechanism, so that a hostile file cannot exhaust memory.
pub const MAX_BODIES: usize = 200_000;
/// Most joints a mechanism file may have.
pub const MAX_JOINTS: usize = 400_000;

pub(super) fn build(file: MechanismFile) -> Result<Mechanism, String> {
    let mut warnings = Vec::new();
    if file.name.trim().is_empty() {
        return Err("name must not be empty".into());
    }
    if file.bodies.len() > MAX_BODIES || file.joints.len() > MAX_JOINTS {
        return Err(format!(
            "{} bodies and {} joints exceed the limits ({MAX_BODIES} bodies, {MAX_JOINTS} joints)",
            file.bodies.len(),
            file.joints.len()
        ));
    }
    let mut body_index = HashMap::new();
    for (i, b) in file.bodies.iter().enumerate() {
        if b.trim().is_empty() {
            return Err("body names must not be empty".into());
        }
        if body_index.insert(b.as_str(), i).is_some() {
            return Err(format!("duplicate body name '{b}'"));
        }
    }
    let ground = *body_index
        .get(file.ground.as_str())
        .ok_or_else(|| format!("ground '{}' is not one of the bodies", file.ground))?;

    let mut joints = Vec::with_capacity(file.joints.len());
    let mut params = Vec::with_capacity(file.joints.len());
    let mut q_estimates = Vec::with_capacity(file.joints.len());
    let mut joint_names = HashMap::new();
    for jf in &file.joints {
        let n = &jf.name;
        if n.trim().is_empty() || n.contains('.') || n.contains(',') || n.contains('=') {
            return Err(format!("joint name '{n}' must be non-empty without '.', ',' or '='"));
        }
        if joint_names.insert(n.as_str(), joints.len()).is_some() {
            return Err(format!("duplicate joint name '{n}'"));
        }
        let kind = JointKind::parse(&jf.kind).ok_or_else(|| {
            format!(
                "joint {n}: unknown type '{}' (fixed, revolute, prismatic, cylindrical, universal or spherical)",
                jf.kind
            )
        })?;
        let body = |b: &str| {
            body_index
                .get(b)
                .copied()
                .ok_or_else(|| format!("joint {n}: unknown body '{b}'"))
        };
        let (parent, child) = (body(&jf.parent)?, body(&jf.child)?);
        if parent == child {
            return Err(format!("joint {n}: parent and child are the same body"));
        }
        let vec3 = |v: &Option<Vec<f64>>, what: &str| -> Result<Vector3<f64>, String> {
            match v {
                None => Ok(Vector3::zeros()),
                Some(v) if v.len() != 3 => {
                    Err(format!("joint {n}: {what} needs 3 values, not {}", v.len()))
                }
                Some(v) if v.iter().any(|x| !x.is_finite()) => {
                    Err(format!("joint {n}: {what} has a non-finite value"))
                }
                Some(v) => Ok(Vector3::new(v[0], v[1], v[2])),
            }
        };
        let mut frame = |f: &Option<super::Frame>, what: &str| -> Result<Matrix3<f64>, String> {
            let Some(f) = f else { return Ok(Matrix3::identity()) };
            let values = f.values().map_err(|e| format!("joint {n}: {what}: {e}"))?;
            let (r, warning) =
                rotation_from_values(&values).map_err(|e| format!("joint {n}: {what}: {e}"))?;
            if let Some(w) = warning {
                warnings.push(format!("joint {n}: {what}: {w}"));
            }
            Ok(r)
        };
        params.push(JointParams {
            s_parent: vec3(&jf.s_parent, "s_parent")?,
            s_child: vec3(&jf.s_child, "s_child")?,
            frame_parent: frame(&jf.frame_parent, "frame_parent")?,
            frame_child: frame(&jf.frame_child, "frame_child")?,
        });
        let q = match (&jf.q, &jf.q_deg) {
            (Some(_), Some(_)) => return Err(format!("joint {n}: give q or q_deg, not both")),
            (Some(q), None) => Some(q.clone()),
            (None, Some(qd)) => Some(
                qd.iter()
                    .enumerate()
                    .map(|(k, v)| if kind.is_angle(k) { v.to_radians() } else { *v })
                    .collect(),
            ),
            (None, None) => None,
        };
        if let Some(q) = &q {
            if q.len() != kind.nq() {
                return Err(format!(
                    "joint {n}: a {} joint has {} coordinates, {} given",
                    kind.name(),
                    kind.nq(),
                    q.len()
                ));
            }
            if q.iter().any(|x| !x.is_finite()) {
                return Err(format!("joint {n}: q has a non-finite value"));
            }
        }
        q_estimates.push(q.unwrap_or_else(|| vec![0.0; kind.nq()]));
        let coordinate_names = match &jf.coordinate_names {
            Some(names) if names.len() != kind.nq() => {
                return Err(format!(
                    "joint {n}: coordinate_names needs {} names, not {}",
                    kind.nq(),
                    names.len()
                ));
            }
            Some(names) => names.clone(),
            None if kind.nq() == 1 => vec![n.clone()],
            None => (1..=kind.nq()).map(|k| format!("{n}_{k}")).collect(),
        };
        joints.push(Joint {
            name: n.clone(),
            kind,
            parent,
            child,
            cut: jf.cut,
            auto_cut: false,
            reversed: false,
            q_offset: 0,
            coordinate_names,
        });
    }

    // Spanning tree from the ground (Prim's order): among the joints leading from a reached body
    // to a new one, take the one least preferred as a cut first; joints closing a loop are cut.
    // A joint is traversed from its parent to its child, or, when no such joint is left, from
    // its child to its parent (a joint written pointing towards the ground): a file whose joints
    // all point away from the ground gets the tree it would get without the second direction.
    let nb = file.bodies.len();
    let mut outgoing: Vec<Vec<(bool, usize)>> = vec![Vec::new(); nb];
    for (k, j) in joints.iter().enumerate() {
        if !j.cut {
            outgoing[j.parent].push((false, k));
            outgoing[j.child].push((true, k));
        }
    }
    let preference: Vec<u8> = joints.iter().map(|j| j.kind.cut_preference()).collect();
    let mut reached = vec![false; nb];
    let mut body_joint = vec![None; nb];
    let mut tree_parent = vec![ground; nb];
    let mut in_tree = vec![false; joints.len()];
    let mut tree = Vec::new();
    // The bodies in the order the tree places them.
    let mut placed = Vec::new();
    let mut heap = BinaryHeap::new();
    reached[ground] = true;
    let push = |heap: &mut BinaryHeap<_>, body: usize| {
        for &(reversed, k) in &outgoing[body] {
            heap.push(Reverse((reversed, preference[k], k)));
        }
    };
    push(&mut heap, ground);
    while let Some(Reverse((reversed, _, k))) = heap.pop() {
        let (from, to) = if reversed { (joints[k].child, joints[k].parent) } else { (joints[k].parent, joints[k].child) };
        if reached[to] {
            continue;
        }
        reached[to] = true;
        body_joint[to] = Some(k);
        tree_parent[to] = from;
        in_tree[k] = true;
        joints[k].reversed = reversed;
        tree.push(k);
        placed.push(to);
        push(&mut heap, to);
    }
    if let Some(b) = (0..nb).find(|&b| !reached[b]) {
        return Err(format!("body '{}' is not connected to the ground", file.bodies[b]));
    }
    for (k, j) in joints.iter_mut().enumerate() {
        if !j.cut && !in_tree[k] {
            j.cut = true;
            j.auto_cut = true;
            warnings.push(format!("joint {} cut automatically to close a loop", j.name));
        }
    }
    let mut nq = 0;
    let mut q = Vec::new();
    for (j, est) in joints.iter_mut().zip(&q_estimates) {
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

    // Loops: the chains from the junction body to the two bodies of each cut joint.
    let mut depth = vec![0usize; nb];
    for &to in &placed {
        depth[to] = depth[tree_parent[to]] + 1;
    }
    let mut cuts = Vec::new();
    let mut effects = vec![Vec::new(); joints.len()];
    let mut row = 0;
    let mut cut_of_joint = vec![None; joints.len()];
    for (k, j) in joints.iter().enumerate() {
        if !j.cut {
            continue;
        }
        let (mut a, mut b) = (j.parent, j.child);
        let (mut chain_a, mut chain_b) = (Vec::new(), Vec::new());
        while a != b {
            if depth[a] >= depth[b] {
                let t = body_joint[a].expect("non-ground body has a tree joint");
                chain_a.push(t);
                a = tree_parent[a];
            } else {
                let t = body_joint[b].expect("non-ground body has a tree joint");
                chain_b.push(t);
                b = tree_parent[b];
            }
        }
        chain_a.reverse();
        chain_b.reverse();
        let c = cuts.len();
        cut_of_joint[k] = Some(c);
        for &t in &chain_a {
            effects[t].push((c, Side::Parent));
        }
        for &t in &chain_b {
            effects[t].push((c, Side::Child));
        }
        let equations = j.kind.cut_equations();
        cuts.push(Cut {
            joint: k,
            row,
            equations,
            spherical: j.kind == JointKind::Spherical,
            junction: a,
            parent_chain: chain_a,
            child_chain: chain_b,
        });
        row += equations.len();
    }

    let joint_by_name = joints.iter().enumerate().map(|(k, j)| (j.name.clone(), k)).collect();
    let visits = tree
        .iter()
        .map(|&k| {
            let j = &joints[k];
            let (from, to) = if j.reversed { (j.child, j.parent) } else { (j.parent, j.child) };
            Visit { joint: k, parent: (from != ground).then_some(from), child: to, q: j.q_offset, kind: j.kind, reversed: j.reversed }
        })
        .collect();
    let mut angles = vec![false; nq];
    for &k in &tree {
        let j = &joints[k];
        for c in 0..j.kind.nq() {
            angles[j.q_offset + c] = j.kind.is_angle(c);
        }
    }
    Ok(Mechanism {
        visits,
        angles,
        name: file.name.clone(),
        bodies: file.bodies.clone(),
        ground,
        joints,
        tree,
        body_joint,
        joint_by_name,
        cuts,
        cut_of_joint,
        effects,
        nq,
        nrows: row,
        nominal: Design { q, joints: params },
        warnings,
        source: file,
    })
}
