//! A design written back in the format its model was read from, into the file's own text: only
//! the elements that carry the design (poses, origins, axes) are rewritten, everything else
//! (inertials, visuals, collisions, plugins, comments) stays as it was.
//!
//! - SDFormat states a configuration: every link's pose is written at the design's configuration
//!   (so the exported file's q = 0 is the design as solved, and its loops close there), every
//!   joint's pose from `s_child` / `frame_child`, and an axis the file expresses in the model
//!   frame turned with its joint.
//! - URDF states the design at q = 0 (the configuration is the joint state): every joint's
//!   `<origin>` from `s_parent` / `frame_parent`; its child link's frame is the joint frame, so
//!   `s_child` and `frame_child` of a tree joint cannot change. The loop-closure joints go to
//!   the loop-closure file.
//! - YAML: the project's schema ([`Mechanism::to_file`]), from any format.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::pose::{self, Pose};
use super::urdf::LoopsFile;
use super::{Format, Source};
use crate::kinematics::{self, Workspace};
use crate::model::{Design, Mechanism};

/// Which configuration an SDFormat export writes its link poses at (URDF always states the
/// design at q = 0).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Placement {
    /// At the design's configuration: the written file's q = 0 is the solved design, and its
    /// loops close at its own pose (`reassembly export`).
    Solved,
    /// At q = 0 of the design: the file's joint coordinates keep their zero, so the design's q
    /// (the joint state published beside it) places the links (the node's `robot_description`).
    Reference,
}

/// The files an export writes: the description, and for a URDF with loops its loop-closure file.
#[derive(Clone, Debug, PartialEq)]
pub struct Exported {
    /// The file, in the format asked for.
    pub text: String,
    /// A URDF's loop-closure file (YAML), to be written beside it.
    pub loops: Option<String>,
}

fn rotation(m: &Matrix3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*m))
}

fn iso(t: &Vector3<f64>, r: &Matrix3<f64>) -> Pose {
    Isometry3::from_parts(Translation3::from(*t), rotation(r))
}

/// Replaces the byte ranges of `text` by their new text (ranges do not overlap; an empty range
/// inserts).
fn splice(text: &str, mut edits: Vec<(std::ops::Range<usize>, String)>) -> String {
    edits.sort_by_key(|(r, _)| (r.start, r.end));
    let mut out = String::with_capacity(text.len() + 256);
    let mut at = 0;
    for (r, new) in edits {
        out.push_str(&text[at..r.start]);
        out.push_str(&new);
        at = r.end;
    }
    out.push_str(&text[at..]);
    out
}

/// The design in `format` (the model's own format, or YAML from any), its SDFormat link poses at
/// `placement`.
pub fn export(
    model: &Mechanism,
    source: &Source,
    design: &Design,
    format: Format,
    placement: Placement,
) -> crate::Result<Exported> {
    let refuse = |m: String| crate::Error::Request(m);
    match (format, source) {
        (Format::Yaml, _) => {
            let text = crate::model::file::to_yaml(&model.to_file(design))?;
            Ok(Exported { text, loops: None })
        }
        (Format::Sdf, Source::Sdf(s)) => Ok(Exported { text: sdf(model, s, design, placement)?, loops: None }),
        (Format::Urdf, Source::Urdf(u)) => urdf(model, u, design),
        (f, s) => Err(refuse(format!(
            "export: a model read from {} is written as {} or yaml, not {}",
            s.format().name(),
            s.format().name(),
            f.name()
        ))),
    }
}

fn joint(model: &Mechanism, name: &str) -> crate::Result<usize> {
    model.joint_index(name).ok_or_else(|| crate::Error::Request(format!("export: joint '{name}' is not in the model")))
}

/// How far (relative to the link's distance from the origin, and in rotation-matrix entries) a
/// link may be from the file's placement and keep the file's text: the round-off a solve leaves
/// in loops it did not change (Newton's minimum-norm steps on closed loops near a singular
/// configuration move them by up to about 1e-12), far below any design change.
const UNMOVED: f64 = 1e-10;

fn sdf(model: &Mechanism, s: &super::sdf::SdfSource, design: &Design, placement: Placement) -> crate::Result<String> {
    let mut ws = Workspace::new(model);
    match placement {
        Placement::Solved => kinematics::residual(model, design, &mut ws),
        Placement::Reference => {
            let mut at_zero = design.clone();
            at_zero.q.iter_mut().for_each(|q| *q = 0.0);
            kinematics::residual(model, &at_zero, &mut ws);
        }
    }
    // The file's own pose (q = 0 of the file's design), to keep the text of what did not move.
    let mut file_pose = model.nominal.clone();
    file_pose.q.iter_mut().for_each(|q| *q = 0.0);
    let mut ws0 = Workspace::new(model);
    kinematics::residual(model, &file_pose, &mut ws0);
    let index = |name: &str| {
        model
            .bodies
            .iter()
            .position(|b| b == name)
            .ok_or_else(|| crate::Error::Request(format!("export: link '{name}' is not in the model")))
    };
    let body = |name: &str| -> crate::Result<Pose> {
        let b = index(name)?;
        Ok(s.ground_in_model * iso(&ws.body_pos[b], &ws.body_rot[b]))
    };
    // A link placed where the file places it, to round-off: its text stays.
    let unmoved = |name: &str| -> crate::Result<bool> {
        let b = index(name)?;
        let scale = ws0.body_pos[b].amax().max(1.0);
        Ok((ws.body_pos[b] - ws0.body_pos[b]).amax() <= UNMOVED * scale
            && (ws.body_rot[b] - ws0.body_rot[b]).amax() <= UNMOVED)
    };
    let new = s.version >= (1, 7);
    let pose_element = |relative_to: &str, p: &Pose| {
        if new {
            format!("<pose relative_to=\"{relative_to}\">{}</pose>", pose::format(p))
        } else {
            format!("<pose>{}</pose>", pose::format(p))
        }
    };
    let mut edits = Vec::new();
    for l in &s.links {
        if unmoved(&l.name)? {
            continue;
        }
        let element = pose_element("__model__", &body(&l.name)?);
        match &l.pose {
            Some(r) => edits.push((r.clone(), element)),
            None => edits.push((l.insert_at..l.insert_at, element)),
        }
    }
    for j in &s.joints {
        let k = joint(model, &j.name)?;
        let (p, f) = (&design.joints[k], &file_pose.joints[k]);
        let same_pose = p.s_child == f.s_child && p.frame_child == f.frame_child;
        if same_pose && unmoved(&j.child)? {
            continue;
        }
        let in_child = iso(&p.s_child, &(p.frame_child * j.axes_frame.transpose()));
        let element = pose_element(&j.child, &in_child);
        match &j.pose {
            Some(r) => edits.push((r.clone(), element)),
            None => edits.push((j.insert_at..j.insert_at, element)),
        }
        let joint_in_model = body(&j.child)? * in_child;
        for a in &j.axes {
            let written = if a.in_model { joint_in_model.rotation * a.in_joint } else { a.in_joint };
            let element = format!("<xyz>{}</xyz>", pose::format_vector(&written));
            match &a.xyz {
                Some(r) => edits.push((r.clone(), element)),
                // No <xyz>: the default z, in the joint frame from 1.5 on, which does not turn.
                None if a.in_model => edits.push((a.insert_at..a.insert_at, element)),
                None => {}
            }
        }
    }
    Ok(splice(&s.text, edits))
}

fn urdf(model: &Mechanism, u: &super::urdf::UrdfSource, design: &Design) -> crate::Result<Exported> {
    let mut edits = Vec::new();
    for j in &u.joints {
        let k = joint(model, &j.name)?;
        let p = &design.joints[k];
        // An origin the design did not change keeps its text.
        let f = &model.nominal.joints[k];
        if p.s_parent == f.s_parent
            && p.frame_parent == f.frame_parent
            && p.s_child == f.s_child
            && p.frame_child == f.frame_child
        {
            continue;
        }
        if p.s_child.norm() > 1e-12 || (p.frame_child - j.axes_frame).norm() > 1e-12 {
            return Err(crate::Error::Request(format!(
                "export: joint '{}': a URDF puts the child link's frame at the joint, so its s_child and frame_child cannot change (change s_parent or frame_parent)",
                j.name
            )));
        }
        let origin = iso(&p.s_parent, &(p.frame_parent * j.axes_frame.transpose()));
        let element = format!(
            "<origin xyz=\"{}\" rpy=\"{}\"/>",
            pose::format_vector(&origin.translation.vector),
            pose::format_vector(&pose::rpy(&origin.rotation.to_rotation_matrix().into_inner()))
        );
        match &j.origin {
            Some(r) => edits.push((r.clone(), element)),
            None => edits.push((j.insert_at..j.insert_at, element)),
        }
    }
    let loops = if u.loops.is_empty() {
        None
    } else {
        let all = model.to_file(design);
        let joints = all.joints.into_iter().filter(|j| u.loops.contains(&j.name)).collect();
        // The configuration, where solving the export starts (the URDF itself states q = 0).
        let initial = model
            .joints
            .iter()
            .enumerate()
            .filter(|(k, j)| !j.cut && model.q_of(design, *k).iter().any(|&q| q != 0.0))
            .map(|(k, j)| (j.name.clone(), model.q_of(design, k).to_vec()))
            .collect();
        Some(
            serde_saphyr::to_string(&LoopsFile { joints, initial })
                .map_err(|e| crate::Error::Request(format!("export: {e}")))?,
        )
    };
    Ok(Exported { text: splice(&u.text, edits), loops })
}
