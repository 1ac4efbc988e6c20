//! Design parameters by name (`U12.s_parent`, `R41.q`), the free unknowns of a solve (the paper's
//! "methods" q, s, p, or single parameters), design changes, and the updates that move a design
//! along a step while keeping every joint frame a rotation.

use std::fmt;

use nalgebra::{Matrix3, Vector3};

use crate::model::{Design, Mechanism};
use crate::rotation::{exp, log, rotation_from_values};
use crate::{Error, Result};

/// Which value of a joint a parameter is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Field {
    /// Joint coordinates (tree joints).
    Q,
    /// s'_ij, the attachment on the parent.
    SParent,
    /// s'_ji, the attachment on the child.
    SChild,
    /// C_ij, varied as a virtual rotation in the parent body frame (Eq. 7).
    FrameParent,
    /// C_ji, varied as a virtual rotation in the child body frame.
    FrameChild,
}

impl Field {
    /// Every field.
    pub const ALL: [Field; 5] = [Field::Q, Field::SParent, Field::SChild, Field::FrameParent, Field::FrameChild];

    /// The field's name in `JOINT.FIELD`.
    pub fn name(self) -> &'static str {
        match self {
            Field::Q => "q",
            Field::SParent => "s_parent",
            Field::SChild => "s_child",
            Field::FrameParent => "frame_parent",
            Field::FrameChild => "frame_child",
        }
    }
}

/// One named design parameter: a field of a joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Param {
    /// The joint (index into [`Mechanism::joints`]).
    pub joint: usize,
    /// Which of its values.
    pub field: Field,
}

impl Param {
    /// Parses `JOINT.FIELD`.
    pub fn parse(model: &Mechanism, s: &str) -> Result<Param> {
        let (joint, field) = s.rsplit_once('.').ok_or_else(|| Error::NotAParameter(s.to_string()))?;
        let j = model
            .joint_index(joint)
            .ok_or_else(|| Error::UnknownJoint { joint: joint.to_string(), text: s.to_string() })?;
        let field = Field::ALL
            .into_iter()
            .find(|f| f.name() == field)
            .ok_or_else(|| Error::UnknownField { field: field.to_string(), text: s.to_string() })?;
        if field == Field::Q && model.joints[j].nq() == 0 {
            return Err(Error::NoCoordinates { joint: joint.to_string(), cut: model.joints[j].cut });
        }
        Ok(Param { joint: j, field })
    }

    /// Number of scalar unknowns the parameter contributes.
    pub fn dim(self, model: &Mechanism) -> usize {
        match self.field {
            Field::Q => model.joints[self.joint].nq(),
            _ => 3,
        }
    }

    /// `JOINT.FIELD`, for people.
    pub fn display<'a>(self, model: &'a Mechanism) -> ParamName<'a> {
        ParamName(model, self)
    }
}

/// A parameter's `JOINT.FIELD` name (its `Display`).
pub struct ParamName<'a>(&'a Mechanism, Param);
impl fmt::Display for ParamName<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{}", self.0.joints[self.1.joint].name, self.1.field.name())
    }
}

/// One scalar unknown of a solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Unknown {
    /// The joint (index into [`Mechanism::joints`]).
    pub joint: usize,
    /// Which of its values.
    pub field: Field,
    /// Which scalar of it: a coordinate, a vector component, a rotation-vector component.
    pub component: usize,
}

/// The groups of the free list.
pub fn group(model: &Mechanism, name: &str) -> Option<Vec<Param>> {
    let js = 0..model.joints.len();
    let p = |joint, field| Param { joint, field };
    match name {
        "q" => Some(js.filter(|&j| model.joints[j].nq() > 0).map(|j| p(j, Field::Q)).collect()),
        "s" => Some(
            js.clone()
                .map(|j| p(j, Field::SParent))
                .chain(js.filter(|&j| model.joints[j].cut).map(|j| p(j, Field::SChild)))
                .collect(),
        ),
        "p" => Some(
            js.clone()
                .map(|j| p(j, Field::FrameParent))
                .chain(js.filter(|&j| model.joints[j].cut).map(|j| p(j, Field::FrameChild)))
                .collect(),
        ),
        _ => None,
    }
}

/// The free parameters of a solve from a list of groups (`q`, `s`, `p`) and names, in order and
/// without repeats. Parameters in `held` (those a request just set) are left out of the groups;
/// naming one explicitly frees it. An empty list means `q`.
pub fn free_params(model: &Mechanism, list: &[String], held: &[Param]) -> Result<Vec<Param>> {
    let default = ["q".to_string()];
    let list = if list.iter().all(|s| s.trim().is_empty()) { &default[..] } else { list };
    let held: std::collections::HashSet<Param> = held.iter().copied().collect();
    let mut seen = std::collections::HashSet::new();
    let mut out: Vec<Param> = Vec::new();
    for item in list {
        let item = item.trim();
        if item.is_empty() {
            continue;
        }
        let params = match group(model, item) {
            Some(g) => g.into_iter().filter(|p| !held.contains(p)).collect(),
            None => vec![Param::parse(model, item)?],
        };
        for p in params {
            if seen.insert(p) {
                out.push(p);
            }
        }
    }
    Ok(out)
}

/// The scalar unknowns of a list of parameters.
pub fn unknowns(model: &Mechanism, params: &[Param]) -> Vec<Unknown> {
    params
        .iter()
        .flat_map(|p| (0..p.dim(model)).map(move |component| Unknown { joint: p.joint, field: p.field, component }))
        .collect()
}

/// The coordinates of one joint (at most three: a spherical joint's), kept inline so that a
/// value is copied without allocating (the continuation keeps where each change started).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Coordinates {
    values: [f64; 3],
    len: usize,
}

impl Coordinates {
    /// Panics if there are more than three.
    pub fn new(q: &[f64]) -> Coordinates {
        let mut values = [0.0; 3];
        values[..q.len()].copy_from_slice(q);
        Coordinates { values, len: q.len() }
    }
}

impl std::ops::Deref for Coordinates {
    type Target = [f64];
    fn deref(&self) -> &[f64] {
        &self.values[..self.len]
    }
}

impl std::ops::DerefMut for Coordinates {
    fn deref_mut(&mut self) -> &mut [f64] {
        &mut self.values[..self.len]
    }
}

/// A value for a parameter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    /// Joint coordinates (radians, lengths).
    Q(Coordinates),
    /// An attachment vector.
    Vector(Vector3<f64>),
    /// A joint frame (a rotation).
    Frame(Matrix3<f64>),
}

impl Value {
    /// The numbers a change of the parameter is written with (`--set`, a request's
    /// DesignChange): coordinates, the vector's three, or the frame's four Euler parameters.
    pub fn numbers(&self) -> Vec<f64> {
        match self {
            Value::Q(q) => q.to_vec(),
            Value::Vector(v) => v.iter().copied().collect(),
            Value::Frame(m) => crate::rotation::euler_from_matrix(m).to_vec(),
        }
    }
}

/// A design change: set one parameter.
#[derive(Clone, Debug, PartialEq)]
pub struct Change {
    /// The parameter set.
    pub param: Param,
    /// Its new value.
    pub value: Value,
}

impl Change {
    /// Parses a change of `parameter` (`JOINT.FIELD`) to `values`: one per coordinate for q
    /// (radians, lengths), 3 for vectors, 4 Euler parameters or 9 row-major entries for frames.
    /// Returns a warning when a near-rotation was projected.
    pub fn parse(model: &Mechanism, parameter: &str, values: &[f64]) -> Result<(Change, Option<String>)> {
        let param = Param::parse(model, parameter)?;
        if values.iter().any(|v| !v.is_finite()) {
            return Err(Error::NotFinite { parameter: parameter.to_string() });
        }
        let mut warning = None;
        let value = match param.field {
            Field::Q => {
                let n = param.dim(model);
                if values.len() != n {
                    return Err(Error::Count { parameter: parameter.to_string(), expected: n, given: values.len() });
                }
                Value::Q(Coordinates::new(values))
            }
            Field::SParent | Field::SChild => {
                if values.len() != 3 {
                    return Err(Error::Count { parameter: parameter.to_string(), expected: 3, given: values.len() });
                }
                Value::Vector(Vector3::new(values[0], values[1], values[2]))
            }
            Field::FrameParent | Field::FrameChild => {
                let (r, w) = rotation_from_values(values)
                    .map_err(|error| Error::Rotation { parameter: parameter.to_string(), error })?;
                warning = w.map(|w| format!("{parameter}: {w}"));
                Value::Frame(r)
            }
        };
        Ok((Change { param, value }, warning))
    }
}

/// The current value of a parameter.
pub fn get(model: &Mechanism, design: &Design, p: Param) -> Value {
    let jp = &design.joints[p.joint];
    match p.field {
        Field::Q => Value::Q(Coordinates::new(model.q_of(design, p.joint))),
        Field::SParent => Value::Vector(jp.s_parent),
        Field::SChild => Value::Vector(jp.s_child),
        Field::FrameParent => Value::Frame(jp.frame_parent),
        Field::FrameChild => Value::Frame(jp.frame_child),
    }
}

/// Sets a parameter. The value must be of the parameter's kind (as [`Change::parse`] makes it).
pub fn set(model: &Mechanism, design: &mut Design, p: Param, value: &Value) {
    let jp = &mut design.joints[p.joint];
    match (p.field, value) {
        (Field::Q, Value::Q(q)) => {
            let off = model.joints[p.joint].q_offset;
            design.q[off..off + q.len()].copy_from_slice(q);
        }
        (Field::SParent, Value::Vector(v)) => jp.s_parent = *v,
        (Field::SChild, Value::Vector(v)) => jp.s_child = *v,
        (Field::FrameParent, Value::Frame(m)) => jp.frame_parent = *m,
        (Field::FrameChild, Value::Frame(m)) => jp.frame_child = *m,
        _ => panic!("value of the wrong kind for {:?}", p.field),
    }
}

/// Sets a parameter to the value a fraction `t` of the way from `from` to `to`: linear for
/// coordinates and vectors, along the geodesic for frames.
pub fn set_between(model: &Mechanism, design: &mut Design, p: Param, from: &Value, to: &Value, t: f64) {
    let jp = &mut design.joints[p.joint];
    match (p.field, from, to) {
        (Field::Q, Value::Q(a), Value::Q(b)) => {
            let off = model.joints[p.joint].q_offset;
            for (k, y) in b.iter().enumerate() {
                design.q[off + k] = a[k] + t * (y - a[k]);
            }
        }
        (Field::SParent, Value::Vector(a), Value::Vector(b)) => jp.s_parent = a + (b - a) * t,
        (Field::SChild, Value::Vector(a), Value::Vector(b)) => jp.s_child = a + (b - a) * t,
        (Field::FrameParent | Field::FrameChild, Value::Frame(a), Value::Frame(b)) => {
            let m = exp(&(log(&(b * a.transpose())) * t)) * a;
            if p.field == Field::FrameParent {
                jp.frame_parent = m;
            } else {
                jp.frame_child = m;
            }
        }
        _ => panic!("values of different kinds for {:?}", p.field),
    }
}

/// Moves the design by `step` (one entry per unknown, in order): coordinates and vectors add,
/// frames turn by the rotation vector of their three components (`C <- exp(dxi) C`). A caller
/// that steps the same unknowns again and again resolves their [`Places`] once.
pub fn apply_step(model: &Mechanism, design: &mut Design, unknowns: &[Unknown], step: &[f64]) {
    Places::new(model, unknowns).apply(design, step);
}

/// Where each of a list of unknowns is in a design, resolved once (the coordinates' offsets,
/// the components of a frame taken together): what [`apply_step`] looks up.
#[derive(Clone, Debug, Default)]
pub struct Places {
    /// The joint coordinates (the common unknowns, in a loop of their own): the index of each
    /// in the step and in `Design::q`.
    q: Vec<(usize, usize)>,
    /// Each other place with the index of its first entry in the step.
    places: Vec<(usize, Place)>,
}

#[derive(Clone, Copy, Debug)]
enum Place {
    /// `Design::q[i]`.
    Q(usize),
    /// A component of a joint's `s_parent`.
    SParent { joint: usize, component: usize },
    /// A component of a joint's `s_child`.
    SChild { joint: usize, component: usize },
    /// A joint's frame, turned by the rotation vector whose `components` are the `n` step
    /// entries from the place's first.
    Frame { joint: usize, child: bool, n: usize, components: [usize; 3] },
}

impl Places {
    /// The places of `unknowns` in a design of `model`.
    pub fn new(model: &Mechanism, unknowns: &[Unknown]) -> Places {
        let (mut q, mut places) = (Vec::new(), Vec::new());
        let mut i = 0;
        while i < unknowns.len() {
            let u = unknowns[i];
            let place = match u.field {
                Field::Q => Place::Q(coordinate_index(model, &u)),
                Field::SParent => Place::SParent { joint: u.joint, component: u.component },
                Field::SChild => Place::SChild { joint: u.joint, component: u.component },
                Field::FrameParent | Field::FrameChild => {
                    // The three components of one frame are consecutive (see `unknowns`).
                    let mut components = [0; 3];
                    let mut n = 0;
                    while n < 3
                        && i + n < unknowns.len()
                        && unknowns[i + n].joint == u.joint
                        && unknowns[i + n].field == u.field
                    {
                        components[n] = unknowns[i + n].component;
                        n += 1;
                    }
                    Place::Frame { joint: u.joint, child: u.field == Field::FrameChild, n, components }
                }
            };
            match place {
                Place::Q(at) => q.push((i, at)),
                _ => places.push((i, place)),
            }
            i += match place {
                Place::Frame { n, .. } => n,
                _ => 1,
            };
        }
        Places { q, places }
    }

    /// What [`Places::apply`] changes, from `from` into `to` (a design of the same mechanism),
    /// so that a step applied to `to` after the copy is taken back by copying the other way:
    /// the joint coordinates alone when they are all the places (a few entries), otherwise the
    /// whole design (one copy of a few hundred bytes is cheaper than entry by entry).
    pub fn copy(&self, from: &Design, to: &mut Design) {
        if !self.places.is_empty() {
            to.clone_from(from);
            return;
        }
        for &(_, at) in &self.q {
            to.q[at] = from.q[at];
        }
    }

    /// Moves `design` by `step` (one entry per unknown of the list the places were made for);
    /// returns the largest change of an unknown, `max |step[i]|` (a NaN entry left out, as
    /// `f64::max` does).
    pub fn apply(&self, design: &mut Design, step: &[f64]) -> f64 {
        let mut largest = 0.0;
        for &(i, at) in &self.q {
            let v = step[i];
            design.q[at] += v;
            largest = larger(largest, v);
        }
        if self.places.is_empty() {
            // Joint coordinates alone: the largest change found in their loop.
            return largest;
        }
        self.apply_others(design, step);
        step.iter().fold(0.0, |m, &v| larger(m, v))
    }

    /// [`Places::apply`] for the places other than joint coordinates; out of line, so that a
    /// step of joint coordinates alone does not set up the registers and stack a frame's turn
    /// needs.
    #[inline(never)]
    fn apply_others(&self, design: &mut Design, step: &[f64]) {
        for &(i, place) in &self.places {
            match place {
                Place::Q(_) => unreachable!("joint coordinates are kept in Places::q"),
                Place::SParent { joint, component } => design.joints[joint].s_parent[component] += step[i],
                Place::SChild { joint, component } => design.joints[joint].s_child[component] += step[i],
                Place::Frame { joint, child, n, components } => {
                    let mut w = Vector3::zeros();
                    for (k, &c) in components[..n].iter().enumerate() {
                        w[c] = step[i + k];
                    }
                    let p = &mut design.joints[joint];
                    let m = if child { &mut p.frame_child } else { &mut p.frame_parent };
                    *m = exp(&w) * *m;
                }
            }
        }
    }
}

/// Where a joint coordinate unknown (`Field::Q`) is in `Design::q`.
pub(crate) fn coordinate_index(model: &Mechanism, u: &Unknown) -> usize {
    model.joints[u.joint].q_offset + u.component
}

/// The larger of `m` and `|v|`, `m` when `v` is a NaN (`a > m` ignores a NaN as `f64::max`
/// does, without its NaN tests).
#[inline(always)]
pub(crate) fn larger(m: f64, v: f64) -> f64 {
    if v.abs() > m { v.abs() } else { m }
}

/// Most design changes one request may carry.
pub const MAX_CHANGES: usize = 100_000;

/// A validated request: the changes and the free parameters they leave.
#[derive(Clone, Debug, PartialEq)]
pub struct Request {
    /// The changes, checked.
    pub changes: Vec<Change>,
    /// The free unknowns (the changed parameters held unless named).
    pub free: Vec<Param>,
    /// Near-rotations projected and the like.
    pub warnings: Vec<String>,
}

impl Request {
    /// Validates `(parameter, values)` pairs and a free list. Setting one parameter twice is an
    /// error; the changed parameters are held fixed unless the free list names them.
    pub fn parse(model: &Mechanism, changes: &[(String, Vec<f64>)], free: &[String]) -> Result<Request> {
        if changes.len() > MAX_CHANGES || free.len() > MAX_CHANGES {
            return Err(Error::TooManyEntries { limit: MAX_CHANGES });
        }
        let mut out = Vec::with_capacity(changes.len());
        let mut seen = std::collections::HashSet::new();
        let mut warnings = Vec::new();
        for (name, values) in changes {
            let (c, w) = Change::parse(model, name, values)?;
            if !seen.insert(c.param) {
                return Err(Error::SetTwice { parameter: name.clone() });
            }
            warnings.extend(w);
            out.push(c);
        }
        let held: Vec<Param> = out.iter().map(|c| c.param).collect();
        let free = free_params(model, free, &held)?;
        Ok(Request { changes: out, free, warnings })
    }
}
