//! SDFormat 1.4 to 1.11: one `<model>` (or a `<world>` holding one model that is not static),
//! its `<link>`s, `<joint>`s and (1.7 on) `<frame>`s.
//!
//! Poses: up to 1.6 a link's pose is in the model frame and a joint's in its child link's frame;
//! from 1.7 every pose may name `relative_to` (a link, a joint, a frame or `__model__`; default
//! the model frame for a link, the child for a joint, `attached_to` for a frame). Axes: in the
//! model frame in 1.4, in the joint frame in 1.5 and 1.6 unless `use_parent_model_frame`, in the
//! frame `expressed_in` names from 1.7 (default the joint frame). The ground is `world` when a
//! joint names it as its parent, otherwise the root link (no joint's child; the canonical link
//! when every link is some joint's child).

use std::collections::HashMap;
use std::ops::Range;

use nalgebra::{Matrix3, Vector3};
use roxmltree::{Document, Node};

use super::pose::{self, Pose};
use super::{after_start_tag, at, axis_frame, joint_file, unit_axis};
use crate::model::MechanismFile;

/// The name SDFormat gives the world frame.
pub const WORLD: &str = "world";
const MODEL_FRAME: &str = "__model__";

/// What export needs of the file it was read from.
#[derive(Clone, Debug)]
pub struct SdfSource {
    pub(crate) text: String,
    /// (major, minor) of `<sdf version>`.
    pub(crate) version: (u32, u32),
    /// The ground body's pose in the model frame (the root link's, or the world's).
    pub(crate) ground_in_model: Pose,
    pub(crate) links: Vec<LinkRecord>,
    pub(crate) joints: Vec<JointRecord>,
}

/// Where a link's pose stands in the text.
#[derive(Clone, Debug)]
pub struct LinkRecord {
    pub(crate) name: String,
    /// The `<pose>` element, if the link has one.
    pub(crate) pose: Option<Range<usize>>,
    /// Just after the link's start tag, where a pose is written when it has none.
    pub(crate) insert_at: usize,
}

/// Where a joint's pose and axes stand in the text, and the rotation from its joint frame to
/// the model's joint frame (z on the axis).
#[derive(Clone, Debug)]
pub struct JointRecord {
    pub(crate) name: String,
    pub(crate) child: String,
    pub(crate) pose: Option<Range<usize>>,
    pub(crate) insert_at: usize,
    pub(crate) axes_frame: Matrix3<f64>,
    pub(crate) axes: Vec<AxisRecord>,
}

/// One `<axis>` / `<axis2>` of a joint.
#[derive(Clone, Debug)]
pub struct AxisRecord {
    /// The `<xyz>` element, if there is one.
    pub(crate) xyz: Option<Range<usize>>,
    /// Just after the axis's start tag.
    pub(crate) insert_at: usize,
    /// The axis in the joint frame (unit).
    pub(crate) in_joint: Vector3<f64>,
    /// Whether the file expresses it in the model frame (1.4; `use_parent_model_frame`).
    pub(crate) in_model: bool,
}

fn child<'a, 'i>(n: Node<'a, 'i>, tag: &str) -> Option<Node<'a, 'i>> {
    n.children().find(|c| c.has_tag_name(tag))
}

fn children<'a, 'i>(n: Node<'a, 'i>, tag: &'a str) -> impl Iterator<Item = Node<'a, 'i>> + 'a {
    n.children().filter(move |c| c.has_tag_name(tag))
}

fn text<'a>(n: Node<'a, '_>) -> &'a str {
    n.text().unwrap_or("")
}

fn truthy(s: &str) -> bool {
    matches!(s.trim(), "true" | "1")
}

struct Reader<'a, 'i> {
    name: &'a str,
    doc: &'a Document<'i>,
    version: (u32, u32),
}

impl<'a, 'i> Reader<'a, 'i> {
    fn err(&self, n: Node, what: String) -> String {
        format!("{}: {what}", at(self.name, self.doc, n))
    }

    /// A `<pose>` child's value, with its `relative_to` (1.7 on).
    fn pose_of(&self, owner: Node, what: &str) -> Result<(Pose, Option<String>), String> {
        let Some(p) = child(owner, "pose") else { return Ok((Pose::identity(), None)) };
        if let Some(f) = p.attribute("frame").filter(|f| !f.is_empty()) {
            return Err(
                self.err(p, format!("{what}: pose frame=\"{f}\" is not supported (SDFormat 1.7's relative_to is)"))
            );
        }
        let rel = p.attribute("relative_to").filter(|r| !r.is_empty()).map(str::to_string);
        if rel.is_some() && self.version < (1, 7) {
            return Err(self.err(
                p,
                format!(
                    "{what}: relative_to needs SDFormat 1.7 or later (this file is {}.{})",
                    self.version.0, self.version.1
                ),
            ));
        }
        let value = pose::parse(text(p), p.attribute("rotation_format"), p.attribute("degrees"))
            .map_err(|e| self.err(p, format!("{what}: {e}")))?;
        Ok((value, rel))
    }
}

/// A frame of the model's frame graph (1.7 on).
#[derive(Clone, Copy)]
enum Named {
    Model,
    Link(usize),
    Joint(usize),
    Frame(usize),
}

struct JointIn<'a, 'i> {
    node: Node<'a, 'i>,
    name: String,
    kind: String,
    parent: String,
    child: String,
    pose: Pose,
    relative_to: Option<String>,
}

struct FrameIn<'a, 'i> {
    node: Node<'a, 'i>,
    attached_to: Option<String>,
    pose: Pose,
    relative_to: Option<String>,
}

/// The model frame's graph: each frame's pose in the model frame, found once.
struct Graph<'a, 'i, 'r> {
    reader: &'r Reader<'a, 'i>,
    names: HashMap<String, Named>,
    links: Vec<(Node<'a, 'i>, Pose, Option<String>)>,
    joints: &'r [JointIn<'a, 'i>],
    frames: Vec<FrameIn<'a, 'i>>,
    resolved: HashMap<String, Pose>,
    visiting: Vec<String>,
}

impl Graph<'_, '_, '_> {
    fn named(&self, name: &str, by: Node) -> Result<Named, String> {
        if name == MODEL_FRAME {
            return Ok(Named::Model);
        }
        self.names
            .get(name)
            .copied()
            .ok_or_else(|| self.reader.err(by, format!("no link, joint or frame named '{name}'")))
    }

    /// The pose in the model frame of the frame `name`.
    fn in_model(&mut self, name: &str, by: Node) -> Result<Pose, String> {
        if let Some(p) = self.resolved.get(name) {
            return Ok(*p);
        }
        let named = self.named(name, by)?;
        if self.visiting.iter().any(|v| v == name) {
            return Err(self.reader.err(
                by,
                format!("the poses of {} are relative to each other in a cycle", self.visiting.join(" -> ")),
            ));
        }
        self.visiting.push(name.to_string());
        let pose = match named {
            Named::Model => Pose::identity(),
            Named::Link(k) => {
                let (node, p, rel) = self.links[k].clone();
                match rel {
                    None => p,
                    Some(r) => self.in_model(&r, node)? * p,
                }
            }
            Named::Joint(k) => {
                let j = &self.joints[k];
                let (node, p, base) = (j.node, j.pose, j.relative_to.clone().unwrap_or_else(|| j.child.clone()));
                self.in_model(&base, node)? * p
            }
            Named::Frame(k) => {
                let f = &self.frames[k];
                let (node, p) = (f.node, f.pose);
                let base =
                    f.relative_to.clone().or_else(|| f.attached_to.clone()).unwrap_or_else(|| MODEL_FRAME.into());
                self.in_model(&base, node)? * p
            }
        };
        self.visiting.pop();
        self.resolved.insert(name.to_string(), pose);
        Ok(pose)
    }

    /// The link a frame name stands for (a joint's parent or child may name a frame).
    fn link_of(&self, name: &str, by: Node, canonical: usize) -> Result<usize, String> {
        let mut name = name.to_string();
        for _ in 0..=self.names.len() {
            match self.named(&name, by)? {
                Named::Link(k) => return Ok(k),
                Named::Model => return Ok(canonical),
                Named::Joint(k) => name = self.joints[k].child.clone(),
                Named::Frame(k) => name = self.frames[k].attached_to.clone().unwrap_or_else(|| MODEL_FRAME.into()),
            }
        }
        Err(self.reader.err(by, format!("frame '{name}' is attached to itself through a cycle")))
    }
}

/// Reads an SDFormat file into the schema. `name` names the file in errors.
pub(crate) fn import(name: &str, source: &str) -> Result<(MechanismFile, SdfSource), String> {
    let doc = Document::parse(source).map_err(|e| format!("{name}: not well-formed XML: {e}"))?;
    let root = doc.root_element();
    if !root.has_tag_name("sdf") {
        return Err(format!("{name}: the root element is <{}>, not <sdf>", root.tag_name().name()));
    }
    let version = parse_version(root.attribute("version")).ok_or_else(|| {
        format!(
            "{}: <sdf version=\"{}\"> is not SDFormat 1.4 to 1.11",
            at(name, &doc, root),
            root.attribute("version").unwrap_or("")
        )
    })?;
    let reader = Reader { name, doc: &doc, version };
    let model = find_model(&reader, root)?;
    for tag in ["include", "model"] {
        if let Some(n) = child(model, tag) {
            return Err(
                reader.err(n, format!("<{tag}> inside a model is not supported (write the model out in one file)"))
            );
        }
    }
    let model_name = model.attribute("name").unwrap_or("model").to_string();

    // Links, joints and frames with their own poses.
    let mut links = Vec::new();
    let mut names = HashMap::new();
    for l in children(model, "link") {
        let n = l.attribute("name").ok_or_else(|| reader.err(l, "a link without a name".into()))?;
        if n == WORLD {
            return Err(reader.err(l, format!("a link may not be named '{WORLD}'")));
        }
        let (p, rel) = reader.pose_of(l, &format!("link '{n}'"))?;
        if names.insert(n.to_string(), Named::Link(links.len())).is_some() {
            return Err(reader.err(l, format!("two frames named '{n}'")));
        }
        links.push((l, p, rel));
    }
    if links.is_empty() {
        return Err(reader.err(model, format!("model '{model_name}' has no link")));
    }
    let mut joints = Vec::new();
    for j in children(model, "joint") {
        let n = j.attribute("name").ok_or_else(|| reader.err(j, "a joint without a name".into()))?.to_string();
        let kind = j.attribute("type").unwrap_or("").to_string();
        let end = |tag: &str| {
            child(j, tag)
                .map(|c| text(c).trim().to_string())
                .filter(|t| !t.is_empty())
                .ok_or_else(|| reader.err(j, format!("joint '{n}' has no <{tag}>")))
        };
        let (parent, child_name) = (end("parent")?, end("child")?);
        let (p, rel) = reader.pose_of(j, &format!("joint '{n}'"))?;
        if names.insert(n.clone(), Named::Joint(joints.len())).is_some() {
            return Err(reader.err(j, format!("two frames named '{n}'")));
        }
        joints.push(JointIn { node: j, name: n, kind, parent, child: child_name, pose: p, relative_to: rel });
    }
    let mut frames = Vec::new();
    for f in children(model, "frame") {
        let n = f.attribute("name").ok_or_else(|| reader.err(f, "a frame without a name".into()))?;
        if version < (1, 7) {
            return Err(reader.err(f, format!("frame '{n}': <frame> elements are read from SDFormat 1.7 on")));
        }
        let (p, rel) = reader.pose_of(f, &format!("frame '{n}'"))?;
        if names.insert(n.to_string(), Named::Frame(frames.len())).is_some() {
            return Err(reader.err(f, format!("two frames named '{n}'")));
        }
        let attached_to = f.attribute("attached_to").filter(|a| !a.is_empty()).map(str::to_string);
        frames.push(FrameIn { node: f, attached_to, pose: p, relative_to: rel });
    }
    let canonical = model
        .attribute("canonical_link")
        .and_then(|c| match names.get(c) {
            Some(Named::Link(k)) => Some(*k),
            _ => None,
        })
        .unwrap_or(0);
    let mut graph = Graph {
        reader: &reader,
        names,
        links,
        joints: &joints,
        frames,
        resolved: HashMap::new(),
        visiting: Vec::new(),
    };

    // Every joint's ends as links (or the world) and its pose in the model frame.
    let link_name = |k: usize, g: &Graph| g.links[k].0.attribute("name").unwrap_or("").to_string();
    let mut ends = Vec::new();
    for j in &joints {
        if j.child == WORLD {
            return Err(reader.err(j.node, format!("joint '{}': the world cannot be a joint's child", j.name)));
        }
        let parent = if j.parent == WORLD { None } else { Some(graph.link_of(&j.parent, j.node, canonical)?) };
        let child_link = graph.link_of(&j.child, j.node, canonical)?;
        if parent == Some(child_link) {
            return Err(reader.err(j.node, format!("joint '{}': parent and child are the same link", j.name)));
        }
        ends.push((parent, child_link));
    }
    let uses_world = ends.iter().any(|(p, _)| p.is_none());
    let model_pose =
        if uses_world { reader.pose_of(model, &format!("model '{model_name}'"))?.0 } else { Pose::identity() };
    let ground_link = if uses_world {
        None
    } else {
        let is_child: Vec<bool> = (0..graph.links.len()).map(|k| ends.iter().any(|&(_, c)| c == k)).collect();
        Some(if is_child[canonical] {
            (0..graph.links.len()).find(|&k| !is_child[k]).unwrap_or(canonical)
        } else {
            canonical
        })
    };
    let ground_in_model = match ground_link {
        None => model_pose.inverse(),
        Some(k) => graph.in_model(&link_name(k, &graph), graph.links[k].0)?,
    };

    let mut bodies = Vec::new();
    if uses_world {
        bodies.push(WORLD.to_string());
    }
    bodies.extend((0..graph.links.len()).map(|k| link_name(k, &graph)));
    let ground = match ground_link {
        None => WORLD.to_string(),
        Some(k) => link_name(k, &graph),
    };

    let mut out_joints = Vec::new();
    let mut records = Vec::new();
    for (j, &(parent, child_link)) in joints.iter().zip(&ends) {
        let kind = match j.kind.as_str() {
            "revolute" | "continuous" => "revolute",
            "prismatic" => "prismatic",
            "ball" => "spherical",
            "universal" | "revolute2" => "universal",
            "fixed" => "fixed",
            other => {
                let why = match other {
                    "gearbox" => {
                        ": a gearbox couples the motions of two joints and is no kinematic joint of its own (remove it, or use a model without gearboxes)"
                    }
                    "screw" => ": a screw joint couples a rotation and a translation, which no joint kind here does",
                    "" => ": the joint has no type",
                    _ => "",
                };
                return Err(reader.err(j.node, format!("joint '{}': type '{other}' is not supported{why}", j.name)));
            }
        };
        let joint_in_model = graph.in_model(&j.name, j.node)?;
        let parent_in_model = match parent {
            None => ground_in_model,
            Some(k) => graph.in_model(&link_name(k, &graph), graph.links[k].0)?,
        };
        let child_in_model = graph.in_model(&link_name(child_link, &graph), graph.links[child_link].0)?;
        let axes = read_axes(&reader, &mut graph, j, kind, &joint_in_model, source)?;
        let directions: Vec<Vector3<f64>> = axes.iter().map(|a| a.in_joint).collect();
        let axes_frame = match kind {
            "revolute" | "prismatic" => axis_frame(&directions[0], None),
            "universal" => {
                let (a, b) = (directions[0], directions[1]);
                if a.dot(&b).abs() > 1e-9 {
                    return Err(reader.err(
                        j.node,
                        format!(
                            "joint '{}': a universal joint's axes must be perpendicular (their cosine is {:.3e})",
                            j.name,
                            a.dot(&b)
                        ),
                    ));
                }
                axis_frame(&a, Some(&(b - a * a.dot(&b)).normalize()))
            }
            _ => Matrix3::identity(),
        };
        let parent_name = match parent {
            None => WORLD.to_string(),
            Some(k) => link_name(k, &graph),
        };
        let child_name = link_name(child_link, &graph);
        out_joints.push(joint_file(
            &j.name,
            kind,
            &parent_name,
            &child_name,
            &(parent_in_model.inverse() * joint_in_model),
            &(child_in_model.inverse() * joint_in_model),
            &axes_frame,
        ));
        records.push(JointRecord {
            name: j.name.clone(),
            child: child_name,
            pose: child(j.node, "pose").map(|p| p.range()),
            insert_at: after_start_tag(source, j.node),
            axes_frame,
            axes,
        });
    }
    let link_records = graph
        .links
        .iter()
        .map(|(l, _, _)| LinkRecord {
            name: l.attribute("name").unwrap_or("").to_string(),
            pose: child(*l, "pose").map(|p| p.range()),
            insert_at: after_start_tag(source, *l),
        })
        .collect();
    let file = MechanismFile { name: model_name, ground, bodies, joints: out_joints };
    Ok((file, SdfSource { text: source.to_string(), version, ground_in_model, links: link_records, joints: records }))
}

fn parse_version(v: Option<&str>) -> Option<(u32, u32)> {
    let (a, b) = v?.trim().split_once('.')?;
    let v = (a.parse().ok()?, b.parse().ok()?);
    ((1, 4)..=(1, 11)).contains(&v).then_some(v)
}

/// The one model of the file: `<sdf><model>`, or the `<world>`'s model that is not static.
fn find_model<'a, 'i>(reader: &Reader<'a, 'i>, root: Node<'a, 'i>) -> Result<Node<'a, 'i>, String> {
    let mut models: Vec<Node> = children(root, "model").collect();
    for w in children(root, "world") {
        if let Some(i) = child(w, "include") {
            return Err(reader.err(i, "<include> is not supported (write the model into the file)".into()));
        }
        models.extend(children(w, "model").filter(|m| !child(*m, "static").is_some_and(|s| truthy(text(s)))));
    }
    match models.len() {
        1 => Ok(models[0]),
        0 => Err(format!(
            "{}: no model (a model that is not static, in <sdf> or in a <world>)",
            at(reader.name, reader.doc, root)
        )),
        _ => Err(reader.err(models[1], format!("{} models that are not static: one mechanism a file", models.len()))),
    }
}

/// A joint's axes (`axis`, and `axis2` for a universal joint), each in the joint frame.
fn read_axes(
    reader: &Reader,
    graph: &mut Graph,
    j: &JointIn,
    kind: &str,
    joint_in_model: &Pose,
    source: &str,
) -> Result<Vec<AxisRecord>, String> {
    let tags: &[&str] = match kind {
        "revolute" | "prismatic" => &["axis"],
        "universal" => &["axis", "axis2"],
        _ => &[],
    };
    let mut out = Vec::new();
    for tag in tags {
        let Some(a) = child(j.node, tag) else {
            return Err(reader.err(j.node, format!("joint '{}' ({}) has no <{tag}>", j.name, j.kind)));
        };
        let xyz = child(a, "xyz");
        let value = match xyz {
            None => Vector3::z(),
            Some(x) => {
                pose::vector(text(x)).map_err(|e| reader.err(x, format!("joint '{}': <{tag}><xyz>: {e}", j.name)))?
            }
        };
        let value = unit_axis(value).map_err(|e| reader.err(a, format!("joint '{}': <{tag}>: {e}", j.name)))?;
        let to_joint = joint_in_model.rotation.inverse();
        let (in_joint, in_model) = if reader.version < (1, 5) {
            (to_joint * value, true)
        } else if reader.version < (1, 7) {
            let model = child(a, "use_parent_model_frame").is_some_and(|u| truthy(text(u)));
            (if model { to_joint * value } else { value }, model)
        } else {
            match xyz.and_then(|x| x.attribute("expressed_in")).filter(|e| !e.is_empty()) {
                None => (value, false),
                Some(frame) => {
                    let f = graph.in_model(frame, xyz.unwrap_or(a))?;
                    (to_joint * (f.rotation * value), false)
                }
            }
        };
        out.push(AxisRecord { xyz: xyz.map(|x| x.range()), insert_at: after_start_tag(source, a), in_joint, in_model });
    }
    Ok(out)
}
