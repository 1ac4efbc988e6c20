//! Robot descriptions in: SDFormat (1.4 to 1.11) and URDF (with loop closures beside it) read
//! into the project's mechanism schema ([`MechanismFile`]), so that every entrance (CLI, node,
//! library) treats them as it treats the YAML format; and back out ([`export`]) with a design's
//! changes written into the file's own elements.
//!
//! The contract of an imported model: every joint keeps its file name; a body is a link and its
//! frame the link frame; q = 0 is the file's pose; a joint's frames have their z axis on the
//! joint axis (a universal joint's y axis on its second axis), so that q is the rotation about
//! or the translation along the file's axis; `s_child` / `frame_child` are the joint origin and
//! frame in the child link's frame, `s_parent` / `frame_parent` in the parent link's frame at the
//! file's pose. Lengths stay in the file's unit (metres).
//!
//! XML is read with `roxmltree` (a well-kept, read-only DOM that keeps every node's position):
//! errors name the line, and export rewrites the file's own text at the elements it changes,
//! leaving everything else (inertials, visuals, plugins, comments) as it was. `urdf-rs` is not
//! used for URDF: its data model keeps neither positions nor the elements it does not know
//! (`<transmission>`, `<gazebo>`), which export must keep.
//!
//! What is read, format by format:
//!
//! - SDFormat 1.4 to 1.11: one `<model>` (or the one model of a `<world>` that is not static), its
//!   links, joints and (1.7 on) `<frame>`s. Poses as each version says: up to 1.6 a link's pose in
//!   the model frame and a joint's in its child link's frame; from 1.7 `relative_to` (links,
//!   joints, frames, `__model__`), `<frame attached_to>` chains, `degrees="true"`,
//!   `rotation_format="quat_xyzw"`. Axes in the model frame in 1.4, in the joint frame in 1.5 and
//!   1.6 unless `use_parent_model_frame`, in the frame of `expressed_in` from 1.7. Joint types:
//!   revolute, continuous, prismatic, ball, universal and revolute2 (two axes, perpendicular),
//!   fixed; `gearbox` (not a kinematic joint), `screw` and others are refused, naming the joint. The
//!   ground is `world` when a joint names it as its parent (a joint from the world is a joint like
//!   any other: a fixed one pins its link), otherwise the canonical link (`canonical_link`, else the
//!   first) unless a joint makes it a child, then the link no joint makes a child. `<include>`
//!   and nested models are refused.
//! - URDF plus a loop-closure file, `--loops FILE`: `joints:` in the YAML joint syntax whose
//!   `parent` / `child` are link names, each closing a loop (cut):
//!
//!   ```yaml
//!   joints:
//!     - {name: pin, type: spherical, parent: coupler, child: rocker,
//!        s_parent: [3.5, 0, 0], s_child: [3.0, 0, 0]}
//!   ```
//!
//!   Joint types revolute, continuous, prismatic, fixed (floating and planar are refused);
//!   `<axis>` defaults to `1 0 0` and may have any length (an all-zero axis is refused). A link
//!   that is the child of two joints is refused, naming both (urdfdom keeps the last one
//!   silently). `<loop_joint>` and `<constraint>` elements are not read.
//! - What an imported model means: every joint keeps its file name (JSON `joints`, JointState
//!   names; a 1-coordinate joint's JointState name is the joint name); a body is a link, its frame
//!   the link frame; a joint's frames have z on its axis (a universal joint's y on its second axis),
//!   so q is the rotation about / translation along the file's axis, in radians / metres, and a
//!   ball joint in the tree has Z-Y-X angles in the joint frame; q = 0 is the file's pose. An
//!   SDFormat file's pose closes every loop exactly (the file states each joint's position
//!   once); a URDF's loop-closure joints are stated apart from its pose, and q = 0 closes them
//!   only if the loop-closure file was written for it: the initial assembly then solves for a
//!   closed configuration, from the starting values of the loop-closure file's `initial:`
//!   section (joint name: coordinates) or `--initial`, where given. `s_child` /
//!   `frame_child` are the joint origin and frame in the child link's frame (SDFormat: the joint's
//!   pose; URDF: zero and the axis frame, the child link's frame is the joint's), `s_parent` /
//!   `frame_parent` in the parent link's frame at the file's pose (URDF: the `<origin>`). A `--set`
//!   of any of them is a design change as for YAML. Lengths stay in the file's unit.

pub mod export;
mod pose;
pub mod sdf;
pub mod urdf;

use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Vector3};

use crate::model::{Frame, JointFile, MechanismFile};

pub use pose::Pose;

/// The formats a mechanism file may be in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// The project's own schema (`config/*.yaml`).
    Yaml,
    /// SDFormat: `<sdf>` with one `<model>`, or a `<world>` holding one.
    Sdf,
    /// URDF: `<robot>`, a tree; loops come from a loop-closure file beside it.
    Urdf,
}

impl Format {
    /// The format's name on the command line (`yaml`, `sdf`, `urdf`).
    pub fn name(self) -> &'static str {
        match self {
            Format::Yaml => "yaml",
            Format::Sdf => "sdf",
            Format::Urdf => "urdf",
        }
    }

    /// The format of that name.
    pub fn parse(s: &str) -> Option<Format> {
        [Format::Yaml, Format::Sdf, Format::Urdf].into_iter().find(|f| f.name() == s)
    }

    /// The format of a file: by its extension (`.sdf`, `.world`, `.urdf`, `.yaml`, `.yml`), else
    /// by its XML root element (`<sdf>`, `<robot>`), else YAML.
    pub fn detect(path: Option<&Path>, text: &str) -> Format {
        let ext = path.and_then(|p| p.extension()).and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("sdf" | "world") => return Format::Sdf,
            Some("urdf") => return Format::Urdf,
            Some("yaml" | "yml") => return Format::Yaml,
            _ => {}
        }
        let body = strip_xml_prolog(text);
        if body.starts_with("<sdf") {
            Format::Sdf
        } else if body.starts_with("<robot") {
            Format::Urdf
        } else {
            Format::Yaml
        }
    }
}

/// The text after the XML declaration, comments and white space that may precede the root.
fn strip_xml_prolog(mut text: &str) -> &str {
    loop {
        text = text.trim_start();
        let end = if text.starts_with("<?") {
            text.find("?>").map(|i| i + 2)
        } else if text.starts_with("<!--") {
            text.find("-->").map(|i| i + 3)
        } else if text.starts_with("<!DOCTYPE") {
            text.find('>').map(|i| i + 1)
        } else {
            return text;
        };
        match end {
            Some(i) => text = &text[i..],
            None => return text,
        }
    }
}

/// A mechanism file read from any format: the schema every entrance builds its model from, and
/// what [`export`] needs to write a design back in the same format.
#[derive(Clone, Debug)]
pub struct Imported {
    /// The file in the project's schema.
    pub file: MechanismFile,
    /// What [`export`] needs to write a design back in the file's own format.
    pub source: Source,
}

/// Where a model came from, for writing it back.
#[derive(Clone, Debug)]
pub enum Source {
    /// The project's YAML schema.
    Yaml,
    /// An SDFormat file, its text and where each joint's pose is in it.
    Sdf(sdf::SdfSource),
    /// A URDF and its loop-closure file, with where each joint is in them.
    Urdf(urdf::UrdfSource),
}

impl Source {
    /// The file's format.
    pub fn format(&self) -> Format {
        match self {
            Source::Yaml => Format::Yaml,
            Source::Sdf(_) => Format::Sdf,
            Source::Urdf(_) => Format::Urdf,
        }
    }
}

/// Reads a mechanism file in any format; `loops` is the loop-closure file of a URDF (joints in
/// the YAML joint syntax whose bodies are link names). `path` names the file in errors and gives
/// its extension; the text is `text`.
pub fn import(path: Option<&Path>, text: &str, loops: Option<&str>) -> crate::Result<Imported> {
    let name = path.map(|p| p.display().to_string()).unwrap_or_else(|| "mechanism file".into());
    let limit = crate::model::file::MAX_FILE_BYTES;
    if text.len() > limit {
        return Err(crate::Error::Parse(format!("{name}: file is larger than {limit} bytes")));
    }
    let format = Format::detect(path, text);
    if loops.is_some() && format != Format::Urdf {
        return Err(crate::Error::Parse(format!(
            "{name}: a loop-closure file goes with a URDF (SDFormat states its loops itself, YAML too)"
        )));
    }
    match format {
        Format::Yaml => {
            let file = crate::model::file::parse(text)?;
            Ok(Imported { file, source: Source::Yaml })
        }
        Format::Sdf => sdf::import(&name, text)
            .map(|(file, s)| Imported { file, source: Source::Sdf(s) })
            .map_err(crate::Error::Parse),
        Format::Urdf => urdf::import(&name, text, loops)
            .map(|(file, s)| Imported { file, source: Source::Urdf(s) })
            .map_err(crate::Error::Parse),
    }
}

impl Imported {
    /// Sets starting values of tree joints' coordinates (`(joint name, values)`, radians and
    /// lengths): where the initial assembly starts, instead of the file's own.
    pub fn with_initial(mut self, initial: &[(String, Vec<f64>)]) -> crate::Result<Imported> {
        for (name, q) in initial {
            set_initial(&mut self.file.joints, name, q).map_err(|e| crate::Error::Request(format!("initial: {e}")))?;
        }
        Ok(self)
    }
}

/// Sets the starting values `q` of the tree joint `name` among `joints`.
pub(crate) fn set_initial(joints: &mut [crate::model::file::JointFile], name: &str, q: &[f64]) -> Result<(), String> {
    let j = joints.iter_mut().find(|j| j.name == name).ok_or_else(|| format!("no joint '{name}'"))?;
    if j.cut {
        return Err(format!("joint '{name}' is a loop-closure joint, whose coordinates are not starting values"));
    }
    if let Some(bad) = q.iter().find(|v| !v.is_finite()) {
        return Err(format!("joint '{name}': {bad} is not a finite value"));
    }
    j.q = Some(q.to_vec());
    j.q_deg = None;
    Ok(())
}

/// `file:LINE:` for a node of a parsed document.
pub(crate) fn at(name: &str, doc: &roxmltree::Document, node: roxmltree::Node) -> String {
    let pos = doc.text_pos_at(node.range().start);
    format!("{name}:{}", pos.row)
}

/// Just after the start tag of element `n` (its `>`, quotes respected).
pub(crate) fn after_start_tag(source: &str, n: roxmltree::Node) -> usize {
    let r = n.range();
    let bytes = source.as_bytes();
    let mut quote = None;
    for i in r.start..r.end {
        match (quote, bytes[i]) {
            (None, b'"' | b'\'') => quote = Some(bytes[i]),
            (Some(q), b) if b == q => quote = None,
            (None, b'>') => return i + 1,
            _ => {}
        }
    }
    r.end
}

/// The rotation whose z axis is `axis` (unit) and, when given, whose y axis is `second` (unit,
/// perpendicular to `axis`): a joint frame's orientation in the frame the axes are expressed in.
/// Without a second axis it is the smallest rotation taking z to `axis`.
pub(crate) fn axis_frame(axis: &Vector3<f64>, second: Option<&Vector3<f64>>) -> Matrix3<f64> {
    let z = Vector3::z();
    if let Some(y) = second {
        let x = y.cross(axis);
        return Matrix3::from_columns(&[x, *y, *axis]);
    }
    let c = z.dot(axis);
    let w = z.cross(axis);
    let s = w.norm();
    if s < 1e-15 {
        return if c > 0.0 { Matrix3::identity() } else { crate::rotation::rot_x(std::f64::consts::PI) };
    }
    // Rodrigues with the unnormalised axis w = z x a (|w| = sin): R = I + [w] + [w]^2 (1 - c) / s^2.
    let k = crate::rotation::skew(&w);
    Matrix3::identity() + k + k * k * ((1.0 - c) / (s * s))
}

/// A unit axis from an element's text: three finite numbers, not all zero, of any length
/// (scaled by the largest first, so that neither a very long nor a very short one overflows).
pub(crate) fn unit_axis(v: Vector3<f64>) -> Result<Vector3<f64>, String> {
    let largest = v.amax();
    if !(largest > 0.0 && largest.is_finite()) {
        return Err(format!("axis ({} {} {}) has no direction", v.x, v.y, v.z));
    }
    let u = v / largest;
    Ok(u / u.norm())
}

/// A joint of the schema with its attachments and frames from the joint's pose in the parent and
/// child frames and the rotation from the joint frame to the axis frame.
pub(crate) fn joint_file(
    name: &str,
    kind: &str,
    parent: &str,
    child: &str,
    in_parent: &Isometry3<f64>,
    in_child: &Isometry3<f64>,
    axes: &Matrix3<f64>,
) -> JointFile {
    let mut j = JointFile::new(name, kind, parent, child);
    let rows = |m: Matrix3<f64>| Frame::Matrix((0..3).map(|r| (0..3).map(|c| m[(r, c)]).collect()).collect());
    let vec = |v: &Vector3<f64>| Some(vec![v.x, v.y, v.z]);
    j.s_parent = vec(&in_parent.translation.vector);
    j.s_child = vec(&in_child.translation.vector);
    j.frame_parent = Some(rows(in_parent.rotation.to_rotation_matrix().into_inner() * axes));
    j.frame_child = Some(rows(in_child.rotation.to_rotation_matrix().into_inner() * axes));
    j
}
