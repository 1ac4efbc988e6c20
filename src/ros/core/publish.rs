//! What the node publishes of the held design: joint states, the design, /tf, markers,
//! /diagnostics.

use super::*;

impl NodeCore {
    /// Everything to publish for the held design.
    pub fn outputs(&mut self, stamp: Time) -> Outputs {
        Outputs {
            joint_state: Some(self.joint_state_of(&self.design, stamp)),
            design: Some(self.design_msg()),
            tf: self.settings.publish_tf.then(|| self.tf(stamp)),
            markers: Some(self.markers(stamp)),
            robot_description: self.description(&self.design).and_then(Result::ok),
        }
    }

    /// visualization_msgs/MarkerArray of the held design, in the ground body's frame: one
    /// LINE_LIST (every body drawn as lines between the joint points on it), one SPHERE_LIST (the
    /// joints) and a TEXT_VIEW_FACING label a joint. Sizes follow the mechanism's extent.
    pub fn markers(&mut self, stamp: Time) -> MarkerArray {
        let layer = crate::render::layer(&self.model, &mut self.ws.kinematics, &self.design, "");
        let point = |p: &nalgebra::Vector3<f64>| Point { x: p.x, y: p.y, z: p.z };
        // The held design is assembled: both ends of every joint coincide.
        let extent = layer.bounds().map_or(0.0, |(lo, hi)| (hi - lo).max());
        let extent = if extent > 0.0 { extent } else { 1.0 };
        let header = Header { stamp, frame_id: self.frame(self.model.ground) };
        let identity = Pose { position: Point::default(), orientation: Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 } };
        let base = |ns: &str, id: i32, kind: i32, size: f64, color: ColorRgba| Marker {
            header: header.clone(),
            ns: ns.to_string(),
            id,
            kind,
            action: marker::ADD,
            pose: identity,
            scale: Vector3 { x: size, y: size, z: size },
            color,
            ..Default::default()
        };
        let mut lines =
            base("links", 0, marker::LINE_LIST, extent / 120.0, ColorRgba { r: 0.75, g: 0.22, b: 0.17, a: 1.0 });
        for outline in layer.outlines() {
            for segment in outline.windows(2) {
                lines.points.extend([point(segment[0]), point(segment[1])]);
            }
        }
        let mut spheres =
            base("joints", 0, marker::SPHERE_LIST, extent / 25.0, ColorRgba { r: 0.14, g: 0.44, b: 0.64, a: 1.0 });
        spheres.points = layer.joints.iter().map(|(_, p, _)| point(p)).collect();
        let mut markers = vec![lines, spheres];
        for (k, (name, p, _)) in layer.joints.iter().enumerate() {
            let mut label = base(
                "labels",
                k as i32,
                marker::TEXT_VIEW_FACING,
                extent / 20.0,
                ColorRgba { r: 0.1, g: 0.1, b: 0.1, a: 1.0 },
            );
            label.pose.position = point(p);
            label.text = name.clone();
            markers.push(label);
        }
        MarkerArray { markers }
    }

    /// joint_states for the periodic publication: the held design's configuration, or the last
    /// one completed from `joint_states_in`.
    pub fn joint_state(&self, stamp: Time) -> JointState {
        self.joint_state_of(&self.tracked, stamp)
    }

    /// /diagnostics: the completions since the last call (`period` seconds ago) and the held
    /// design's residual and mobility.
    pub fn diagnostics(&mut self, stamp: Time, period: f64) -> DiagnosticArray {
        if self.held_mobility.is_none() {
            let free = crate::params::group(&self.model, "q").unwrap_or_default();
            let m = (self.model.nq <= crate::analysis::MOBILITY_MAX_UNKNOWNS).then(|| {
                let m = crate::analysis::mobility(
                    &self.model,
                    &mut self.ws.kinematics,
                    &self.design,
                    &free,
                    SolveOptions::default().rank_tolerance,
                );
                (m.dof, m.redundant)
            });
            self.held_mobility = Some(m);
        }
        let c = &mut self.completions;
        let (done, failed) = (c.completed - c.reported.0, c.failed - c.reported.1);
        c.reported = (c.completed, c.failed);
        let rate = |n: u64| if period > 0.0 { n as f64 / period } else { 0.0 };
        let (level, message) = match (done, failed) {
            (0, 0) => (level::OK, "no joint_states_in input".to_string()),
            (_, 0) => (level::OK, format!("{:.1} joint states completed per second", rate(done))),
            _ => (level::WARN, format!("{failed} of {} inputs not completed", done + failed)),
        };
        let kv = |key: &str, value: String| KeyValue { key: key.into(), value };
        let mut values = vec![
            kv("completed per second", format!("{:.1}", rate(done))),
            kv("failed per second", format!("{:.1}", rate(failed))),
            kv("completed", c.completed.to_string()),
            kv("failed", c.failed.to_string()),
            kv("last residual", c.last_residual.map_or_else(String::new, |r| format!("{r:.3e}"))),
            kv("worst cut joint", c.worst_cut.as_ref().map_or_else(String::new, |w| w.0.clone())),
            kv("worst cut residual", c.worst_cut.as_ref().map_or_else(String::new, |w| format!("{:.3e}", w.1))),
            kv("last failure", c.last_failure.clone().unwrap_or_default()),
            kv("held design residual", format!("{:.3e}", self.residual_norm)),
        ];
        let (dof, redundant) = match self.held_mobility.flatten() {
            Some((d, r)) => (d.to_string(), r.to_string()),
            None => (String::new(), String::new()),
        };
        values.push(kv("degrees of freedom", dof));
        values.push(kv("redundant equations", redundant));
        let status = DiagnosticStatus {
            level,
            name: format!("reassembly: {}", self.model.name),
            message,
            hardware_id: self.model.name.clone(),
            values,
        };
        DiagnosticArray { header: Header { stamp, frame_id: String::new() }, status: vec![status] }
    }

    fn frame(&self, body: usize) -> String {
        format!("{}{}", self.settings.frame_prefix, self.model.bodies[body])
    }

    /// Every tree joint coordinate: the joint name for one coordinate, `<joint>_1`, ... for more
    /// (or the file's coordinate_names).
    pub fn joint_state_of(&self, design: &Design, stamp: Time) -> JointState {
        let mut js =
            JointState { header: Header { stamp, frame_id: self.frame(self.model.ground) }, ..Default::default() };
        for (k, j) in self.model.joints.iter().enumerate() {
            if j.cut {
                continue;
            }
            js.name.extend(j.coordinate_names.iter().cloned());
            js.position.extend_from_slice(self.model.q_of(design, k));
        }
        js
    }

    /// Each joint's design as the `design` topic carries it (attachment vectors, frames as quaternions).
    pub fn joint_designs(&self, design: &Design) -> Vec<JointDesign> {
        let quat = |m: &nalgebra::Matrix3<f64>| {
            let e = euler_from_matrix(m);
            Quaternion { x: e[1], y: e[2], z: e[3], w: e[0] }
        };
        let v3 = |v: &nalgebra::Vector3<f64>| Vector3 { x: v.x, y: v.y, z: v.z };
        self.model
            .joints
            .iter()
            .zip(&design.joints)
            .enumerate()
            .map(|(k, (j, p))| JointDesign {
                name: j.name.clone(),
                kind: j.kind.name().into(),
                q: self.model.q_of(design, k).to_vec(),
                s_parent: v3(&p.s_parent),
                s_child: v3(&p.s_child),
                frame_parent: quat(&p.frame_parent),
                frame_child: quat(&p.frame_child),
                cut: j.cut,
            })
            .collect()
    }

    /// The held design, stamped when it was accepted.
    pub fn design_msg(&self) -> MechanismDesign {
        MechanismDesign {
            header: Header { stamp: self.accepted_at, frame_id: self.frame(self.model.ground) },
            joints: self.joint_designs(&self.design),
            residual_norm: self.residual_norm,
            mechanism: self.model.name.clone(),
        }
    }

    /// Every body's pose in the ground body's frame, at the configuration joint_states reports.
    pub fn tf(&mut self, stamp: Time) -> TfMessage {
        crate::kinematics::residual(&self.model, &self.tracked, &mut self.ws.kinematics);
        let parent = self.frame(self.model.ground);
        let transforms = (0..self.model.bodies.len())
            .filter(|&b| b != self.model.ground)
            .map(|b| {
                let (r, a) = (self.ws.kinematics.body_pos[b], self.ws.kinematics.body_rot[b]);
                let e = euler_from_matrix(&a);
                TransformStamped {
                    header: Header { stamp, frame_id: parent.clone() },
                    child_frame_id: self.frame(b),
                    transform: Transform {
                        translation: Vector3 { x: r.x, y: r.y, z: r.z },
                        rotation: Quaternion { x: e[1], y: e[2], z: e[3], w: e[0] },
                    },
                }
            })
            .collect();
        TfMessage { transforms }
    }
}
