//! URDF: a tree of `<link>`s and `<joint>`s, with the loops a URDF cannot state given beside it
//! in a loop-closure file: `joints:` in the YAML joint syntax, whose `parent` and `child` are link
//! names (each such joint is cut: it closes a loop).
//!
//! A joint's `<origin>` is the joint frame in the parent link's frame, and the child link's frame
//! is the joint frame; `<axis xyz>` (default `1 0 0`) is in the joint frame. The ground is the
//! root link. A link that is the child of two joints is refused (urdfdom keeps the last).
//! `<loop_joint>` and urdfdom's `<constraint>` are not read: neither is in the URDF
//! specification nor written by the tools that make URDFs.

use std::collections::HashMap;
use std::ops::Range;

use nalgebra::{Matrix3, Vector3};
use roxmltree::{Document, Node};
use serde::{Deserialize, Serialize};

use super::pose::{self, Pose};
use super::{after_start_tag, at, axis_frame, joint_file, unit_axis};
use crate::model::{JointFile, MechanismFile};

/// What export needs of the file it was read from.
#[derive(Clone, Debug)]
pub struct UrdfSource {
    pub(crate) text: String,
    pub(crate) joints: Vec<JointRecord>,
    /// The loop-closure joints (cut), by name, in the order of the loop-closure file.
    pub(crate) loops: Vec<String>,
}

/// Where a joint's origin stands in the text, and the rotation from its joint frame to the
/// model's joint frame (z on the axis).
#[derive(Clone, Debug)]
pub struct JointRecord {
    pub(crate) name: String,
    /// The `<origin>` element, if the joint has one.
    pub(crate) origin: Option<Range<usize>>,
    pub(crate) insert_at: usize,
    pub(crate) axes_frame: Matrix3<f64>,
}

/// The loop-closure file.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LoopsFile {
    pub(crate) joints: Vec<JointFile>,
    /// Starting values of the tree joints' coordinates (radians, lengths) by joint name: where
    /// the initial assembly starts instead of the URDF's q = 0, which may not close the loops
    /// (or be a stationary point of their residual). `export` writes the design's here.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub(crate) initial: std::collections::BTreeMap<String, Vec<f64>>,
}

fn attr_vector(reader: &(&str, &Document), n: Node, key: &str, default: Vector3<f64>) -> Result<Vector3<f64>, String> {
    match n.attribute(key) {
        None => Ok(default),
        Some(t) => {
            pose::vector(t).map_err(|e| format!("{}: <{} {key}>: {e}", at(reader.0, reader.1, n), n.tag_name().name()))
        }
    }
}

/// Reads a URDF and its loop-closure file (YAML text) into the schema.
pub(crate) fn import(name: &str, source: &str, loops: Option<&str>) -> Result<(MechanismFile, UrdfSource), String> {
    let doc = Document::parse(source).map_err(|e| format!("{name}: not well-formed XML: {e}"))?;
    let reader = (name, &doc);
    let err = |n: Node, what: String| format!("{}: {what}", at(name, &doc, n));
    let robot = doc.root_element();
    if !robot.has_tag_name("robot") {
        return Err(format!("{name}: the root element is <{}>, not <robot>", robot.tag_name().name()));
    }
    let mut bodies = Vec::new();
    let mut links = HashMap::new();
    for l in robot.children().filter(|c| c.has_tag_name("link")) {
        let n = l.attribute("name").ok_or_else(|| err(l, "a link without a name".into()))?;
        if links.insert(n.to_string(), l).is_some() {
            return Err(err(l, format!("two links named '{n}'")));
        }
        bodies.push(n.to_string());
    }
    let mut joints = Vec::new();
    let mut records = Vec::new();
    let mut parent_joint: HashMap<String, (String, Node)> = HashMap::new();
    for j in robot.children().filter(|c| c.has_tag_name("joint")) {
        let n = j.attribute("name").ok_or_else(|| err(j, "a joint without a name".into()))?;
        let t = j.attribute("type").unwrap_or("");
        let kind = match t {
            "revolute" | "continuous" => "revolute",
            "prismatic" => "prismatic",
            "fixed" => "fixed",
            _ => {
                return Err(err(
                    j,
                    format!(
                        "joint '{n}': type '{t}' is not supported (revolute, continuous, prismatic, fixed; a floating or planar joint has no fixed axis to re-assemble about)"
                    ),
                ));
            }
        };
        let end = |tag: &str| -> Result<String, String> {
            let e = j
                .children()
                .find(|c| c.has_tag_name(tag))
                .ok_or_else(|| err(j, format!("joint '{n}' has no <{tag}>")))?;
            let l = e.attribute("link").ok_or_else(|| err(e, format!("joint '{n}': <{tag}> has no link")))?;
            if !links.contains_key(l) {
                return Err(err(e, format!("joint '{n}': no link named '{l}'")));
            }
            Ok(l.to_string())
        };
        let (parent, child) = (end("parent")?, end("child")?);
        if let Some((other, _)) = parent_joint.get(&child) {
            return Err(err(
                j,
                format!(
                    "link '{child}' is the child of two joints, '{other}' and '{n}' (a URDF is a tree: state the loop in a loop-closure file, --loops)"
                ),
            ));
        }
        parent_joint.insert(child.clone(), (n.to_string(), j));
        let origin = j.children().find(|c| c.has_tag_name("origin"));
        let in_parent = match origin {
            None => Pose::identity(),
            Some(o) => pose::from_xyz_rpy(
                &attr_vector(&reader, o, "xyz", Vector3::zeros())?,
                &attr_vector(&reader, o, "rpy", Vector3::zeros())?,
            ),
        };
        let axes_frame = match kind {
            "fixed" => Matrix3::identity(),
            _ => {
                let a = j.children().find(|c| c.has_tag_name("axis"));
                let v = match a {
                    None => Vector3::x(),
                    Some(a) => attr_vector(&reader, a, "xyz", Vector3::x())?,
                };
                axis_frame(&unit_axis(v).map_err(|e| err(j, format!("joint '{n}': {e}")))?, None)
            }
        };
        joints.push(joint_file(n, kind, &parent, &child, &in_parent, &Pose::identity(), &axes_frame));
        records.push(JointRecord {
            name: n.to_string(),
            origin: origin.map(|o| o.range()),
            insert_at: after_start_tag(source, j),
            axes_frame,
        });
    }
    let roots: Vec<&String> = bodies.iter().filter(|b| !parent_joint.contains_key(*b)).collect();
    let ground = match roots.as_slice() {
        [] => return Err(format!("{name}: no root link (every link is some joint's child)")),
        [r] => (*r).clone(),
        [a, b, ..] => {
            return Err(format!("{name}: links '{a}' and '{b}' are both roots (no joint's child): a URDF has one"));
        }
    };
    let mut loop_names = Vec::new();
    if let Some(text) = loops {
        let parsed: LoopsFile = crate::model::file::parse_as(text).map_err(|e| format!("loop-closure file: {e}"))?;
        for mut j in parsed.joints {
            j.cut = true;
            loop_names.push(j.name.clone());
            joints.push(j);
        }
        for (name, q) in &parsed.initial {
            super::set_initial(&mut joints, name, q).map_err(|e| format!("loop-closure file: initial: {e}"))?;
        }
    }
    let robot_name = robot.attribute("name").unwrap_or("robot").to_string();
    let file = MechanismFile { name: robot_name, ground, bodies, joints };
    Ok((file, UrdfSource { text: source.to_string(), joints: records, loops: loop_names }))
}
