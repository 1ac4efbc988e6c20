//! Real robot files, as the package that ships them has them (example-robot-data on PyPI:
//! `bash tests/robots/setup.sh` installs it and prints the folder, which `REASSEMBLY_ROBOTS`
//! names; by default target/robots). Every check of a solved configuration is made with
//! kinematics written here from the SDF text itself (4x4 transforms of the file's poses), not
//! with the library's.

use std::collections::HashMap;
use std::path::PathBuf;
use std::process::Command;

use nalgebra::{Matrix3, Matrix4, Rotation3, Unit, Vector3, Vector4};

fn robots() -> PathBuf {
    let dir = std::env::var_os("REASSEMBLY_ROBOTS").map(PathBuf::from).unwrap_or_else(|| {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("target/robots/example-robot-data-6.0.0/cmeel.prefix/share/example-robot-data/robots")
    });
    assert!(
        dir.join("cassie_description").is_dir(),
        "the robot files are not at {}: run `bash tests/robots/setup.sh` (example-robot-data from PyPI) or set REASSEMBLY_ROBOTS",
        dir.display()
    );
    dir
}

fn cassie(file: &str) -> PathBuf {
    robots().join("cassie_description/robots").join(file)
}

fn run(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_reassembly")).args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

fn nums(s: &str) -> Vec<f64> {
    s.split_whitespace().map(|t| t.parse().unwrap()).collect()
}

/// `x y z roll pitch yaw` as a 4x4 transform, `R = Rz(yaw) Ry(pitch) Rx(roll)`.
fn pose(text: Option<&str>) -> Matrix4<f64> {
    let v = text.map(nums).unwrap_or_default();
    if v.is_empty() {
        return Matrix4::identity();
    }
    let r = Rotation3::from_axis_angle(&Vector3::z_axis(), v[5])
        * Rotation3::from_axis_angle(&Vector3::y_axis(), v[4])
        * Rotation3::from_axis_angle(&Vector3::x_axis(), v[3]);
    transform(r.into_inner(), Vector3::new(v[0], v[1], v[2]))
}

fn transform(r: Matrix3<f64>, t: Vector3<f64>) -> Matrix4<f64> {
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&t);
    m
}

fn point(m: &Matrix4<f64>, p: &Vector3<f64>) -> Vector3<f64> {
    (m * Vector4::new(p.x, p.y, p.z, 1.0)).xyz()
}

fn rotation(m: &Matrix4<f64>) -> Matrix3<f64> {
    m.fixed_view::<3, 3>(0, 0).into_owned()
}

/// An SDFormat 1.6 model as its text says (links in the model frame, a joint's pose in its
/// child link's frame, axes in the joint frame unless use_parent_model_frame).
struct Sdf {
    links: HashMap<String, Matrix4<f64>>,
    joints: Vec<SdfJoint>,
}

#[derive(Clone)]
struct SdfJoint {
    name: String,
    kind: String,
    parent: String,
    child: String,
    /// The joint frame in the parent's and in the child's frame at the file's pose.
    in_parent: Matrix4<f64>,
    in_child: Matrix4<f64>,
    /// The axis in the joint frame.
    axis: Vector3<f64>,
}

fn read_sdf(path: &PathBuf) -> Sdf {
    let text = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    let model = doc.descendants().find(|n| n.has_tag_name("model")).unwrap();
    let child_text = |n: roxmltree::Node, tag: &str| {
        n.children().find(|c| c.has_tag_name(tag)).and_then(|c| c.text()).map(str::to_string)
    };
    let mut links = HashMap::new();
    links.insert("world".to_string(), Matrix4::identity());
    for l in model.children().filter(|c| c.has_tag_name("link")) {
        links.insert(l.attribute("name").unwrap().to_string(), pose(child_text(l, "pose").as_deref()));
    }
    let mut joints = Vec::new();
    for j in model.children().filter(|c| c.has_tag_name("joint")) {
        let (parent, child) = (child_text(j, "parent").unwrap(), child_text(j, "child").unwrap());
        let in_child = pose(child_text(j, "pose").as_deref());
        let in_model = links[&child] * in_child;
        let in_parent = links[&parent].try_inverse().unwrap() * in_model;
        let axis_node = j.children().find(|c| c.has_tag_name("axis"));
        let mut axis = axis_node
            .and_then(|a| child_text(a, "xyz"))
            .map(|t| {
                let v = nums(&t);
                Vector3::new(v[0], v[1], v[2]).normalize()
            })
            .unwrap_or(Vector3::z());
        if axis_node
            .and_then(|a| child_text(a, "use_parent_model_frame"))
            .is_some_and(|u| u.trim() == "1" || u.trim() == "true")
        {
            axis = rotation(&in_model).transpose() * axis;
        }
        joints.push(SdfJoint {
            name: j.attribute("name").unwrap().into(),
            kind: j.attribute("type").unwrap().into(),
            parent,
            child,
            in_parent,
            in_child,
            axis,
        });
    }
    Sdf { links, joints }
}

impl Sdf {
    fn joint(&self, name: &str) -> &SdfJoint {
        self.joints.iter().find(|j| j.name == name).unwrap()
    }
}

/// The joint's motion at q in its joint frame, from the joint types' definitions.
fn motion(j: &SdfJoint, q: &[f64]) -> Matrix4<f64> {
    let about = |a: &Vector3<f64>, t: f64| Rotation3::from_axis_angle(&Unit::new_normalize(*a), t).into_inner();
    match j.kind.as_str() {
        "revolute" | "continuous" => transform(about(&j.axis, q[0]), Vector3::zeros()),
        "prismatic" => transform(Matrix3::identity(), j.axis * q[0]),
        "ball" => transform(
            about(&Vector3::z(), q[0]) * about(&Vector3::y(), q[1]) * about(&Vector3::x(), q[2]),
            Vector3::zeros(),
        ),
        "fixed" => Matrix4::identity(),
        k => panic!("joint kind {k}"),
    }
}

/// Every link's pose in the model frame at the configuration of a `solve --json` section (its joints' q and cut
/// flags), with the joints of `joints` (the file's, with any change the test made).
fn world(sdf: &Sdf, joints: &[SdfJoint], section: &serde_json::Value) -> HashMap<String, Matrix4<f64>> {
    let ground = ground_of(sdf);
    let mut at = HashMap::new();
    at.insert(ground.clone(), sdf.links[&ground]);
    loop {
        let mut progress = false;
        for j in joints {
            let jj = &section["joints"][&j.name];
            if jj["cut"].as_bool().unwrap() || at.contains_key(&j.child) || !at.contains_key(&j.parent) {
                continue;
            }
            let q: Vec<f64> = jj["q"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
            let t = at[&j.parent] * j.in_parent * motion(j, &q) * j.in_child.try_inverse().unwrap();
            at.insert(j.child.clone(), t);
            progress = true;
        }
        if !progress {
            return at;
        }
    }
}

/// The largest violation of a cut joint's condition (its two origins apart; for a revolute
/// joint, its two axes apart too).
fn worst_cut(joints: &[SdfJoint], at: &HashMap<String, Matrix4<f64>>, section: &serde_json::Value) -> (f64, usize) {
    let mut worst: f64 = 0.0;
    let mut cuts = 0;
    for j in joints {
        if !section["joints"][&j.name]["cut"].as_bool().unwrap() {
            continue;
        }
        cuts += 1;
        let (p, c) = (at[&j.parent] * j.in_parent, at[&j.child] * j.in_child);
        worst = worst.max((point(&p, &Vector3::zeros()) - point(&c, &Vector3::zeros())).norm());
        if j.kind == "revolute" {
            worst = worst.max((rotation(&p) * j.axis - rotation(&c) * j.axis).norm());
        }
    }
    (worst, cuts)
}

fn ground_of(sdf: &Sdf) -> String {
    if sdf.joints.iter().any(|j| j.parent == "world") {
        return "world".into();
    }
    sdf.links.keys().find(|l| *l != "world" && !sdf.joints.iter().any(|j| &j.child == *l)).unwrap().clone()
}

fn solve_json(args: &[&str]) -> serde_json::Value {
    let (code, out, err) = run(args);
    assert_eq!(code, 0, "{args:?}: {err}");
    serde_json::from_str(&out).unwrap()
}

const KINEMATIC: [&str; 4] =
    ["cassie_simple.sdf", "cassie_reduced.sdf", "cassie_v2.sdf", "cassie_wo_gearbox_spring.sdf"];

#[test]
fn cassie_with_gearboxes_is_refused_in_one_line() {
    let (code, out, err) = run(&["solve", "--config", cassie("cassie.sdf").to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(out.is_empty());
    assert_eq!(err.lines().count(), 1, "{err}");
    // The first gearbox of the file, its line and its type.
    let text = std::fs::read_to_string(cassie("cassie.sdf")).unwrap();
    let line = text.lines().position(|l| l.contains("type=\"gearbox\"")).unwrap() + 1;
    let name = text.lines().nth(line - 1).unwrap().split('"').nth(1).unwrap().to_string();
    assert!(err.contains(&format!("cassie.sdf:{line}:")), "{err}");
    assert!(err.contains(&format!("'{name}'")) && err.contains("gearbox"), "{err}");
}

#[test]
fn cassie_files_load_with_both_loops_of_each_leg_closed_at_the_file_pose() {
    for f in KINEMATIC {
        let path = cassie(f);
        let v = solve_json(&["solve", "--config", path.to_str().unwrap(), "--json"]);
        let sdf = read_sdf(&path);
        let init = &v["initial_assembly"];
        assert_eq!(init["converged"], true, "{f}");
        assert_eq!(init["iterations"], 0, "{f}: the file's pose assembles as it is");
        // Every joint of the file under its own name, q = 0 at the file's pose.
        for j in &sdf.joints {
            for q in init["joints"][&j.name]["q"].as_array().unwrap() {
                assert_eq!(q.as_f64().unwrap(), 0.0, "{f} {}", j.name);
            }
        }
        let at = world(&sdf, &sdf.joints, init);
        assert_eq!(at.len(), sdf.links.len() - usize::from(ground_of(&sdf) != "world"), "{f}: every link placed");
        // The independent transforms agree with the file's link poses.
        for (l, t) in &at {
            assert!((t - sdf.links[l]).norm() < 1e-12, "{f}: {l} {}", (t - sdf.links[l]).norm());
        }
        let (worst, cuts) = worst_cut(&sdf.joints, &at, init);
        assert_eq!(cuts, 4, "{f}: two loops a leg");
        assert!(worst < 1e-12, "{f}: {worst}");
        // Each leg's two loops: one through the achilles rod, one through the plantar rod.
        let loops = v["loops"].as_array().unwrap();
        for side in ["left", "right"] {
            for rod in ["achilles-rod", "plantar-rod"] {
                let link = format!("{side}-{rod}");
                let through = loops.iter().filter(|l| {
                    let cut = sdf.joint(l["cut"].as_str().unwrap());
                    let chains: Vec<&SdfJoint> = ["parent_chain", "child_chain"]
                        .iter()
                        .flat_map(|c| l[*c].as_array().unwrap().iter().map(|n| sdf.joint(n.as_str().unwrap())))
                        .collect();
                    [cut].into_iter().chain(chains).any(|j| j.parent == link || j.child == link)
                });
                assert_eq!(through.count(), 1, "{f}: one loop through {link}");
            }
        }
    }
}

/// The joints with a change applied as `--set` does (the joint origin moved in the parent's or
/// child's frame).
fn changed(sdf: &Sdf, joint: &str, field: &str, value: Vector3<f64>) -> Vec<SdfJoint> {
    let mut joints = sdf.joints.clone();
    let j = joints.iter_mut().find(|j| j.name == joint).unwrap();
    let m = if field == "s_parent" { &mut j.in_parent } else { &mut j.in_child };
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&value);
    joints
}

fn set(joint: &str, field: &str, v: &Vector3<f64>) -> String {
    format!("{joint}.{field}={},{},{}", v.x, v.y, v.z)
}

#[test]
fn cassie_rod_length_changes_reassemble() {
    for f in ["cassie_simple.sdf", "cassie_v2.sdf"] {
        let path = cassie(f);
        let sdf = read_sdf(&path);
        for side in ["left", "right"] {
            // The achilles rod 1 cm longer: its far joint's origin on the rod moved along the rod
            // (x); the plantar rod 5 mm shorter at its ball joint on the rod (the file's pose
            // has it almost straight with the crank, at its longest reach: longer does not
            // assemble).
            let spring = sdf.joint(&format!("{side}-achilles-spring-joint"));
            let (spring_field, spring_origin) = if spring.child.ends_with("achilles-rod") {
                ("s_child", spring.in_child)
            } else {
                ("s_parent", spring.in_parent)
            };
            let plantar = sdf.joint(&format!("{side}-plantar-foot-joint"));
            assert!(plantar.parent.ends_with("plantar-rod"));
            for (joint, field, origin, by) in [
                (spring.name.as_str(), spring_field, spring_origin, 0.01),
                (plantar.name.as_str(), "s_parent", plantar.in_parent, -0.005),
            ] {
                let old = origin.fixed_view::<3, 1>(0, 3).into_owned();
                let new = old + Vector3::new(by, 0.0, 0.0);
                let v = solve_json(&[
                    "solve",
                    "--config",
                    path.to_str().unwrap(),
                    "--set",
                    &set(joint, field, &new),
                    "--json",
                ]);
                let result = &v["result"];
                assert_eq!(result["converged"], true, "{f} {joint}");
                let reported: Vec<f64> =
                    result["joints"][joint][field].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
                assert!(
                    (Vector3::from_column_slice(&reported) - new).norm() < 1e-15,
                    "{f} {joint}: the change is the design"
                );
                let joints = changed(&sdf, joint, field, new);
                let at = world(&sdf, &joints, result);
                let (worst, _) = worst_cut(&joints, &at, result);
                assert!(worst < 1e-9, "{f} {joint}: loops closed to {worst}");
                // The loops moved: the configuration is not the file's.
                let moved = at.iter().map(|(l, t)| (t - sdf.links[l]).norm()).fold(0.0, f64::max);
                assert!(moved > 1e-3, "{f} {joint}: {moved}");
            }
        }
    }
}

#[test]
fn cassie_knee_driven_closes_its_loops() {
    let path = cassie("cassie_simple.sdf");
    let sdf = read_sdf(&path);
    for side in ["left", "right"] {
        let knee = format!("{side}-knee-op");
        let v = solve_json(&["solve", "--config", path.to_str().unwrap(), "--set", &format!("{knee}.q=0.3"), "--json"]);
        let result = &v["result"];
        assert_eq!(result["converged"], true);
        assert!((result["joints"][&knee]["q"][0].as_f64().unwrap() - 0.3).abs() < 1e-15);
        let at = world(&sdf, &sdf.joints, result);
        let (worst, _) = worst_cut(&sdf.joints, &at, result);
        assert!(worst < 1e-9, "{knee}: {worst}");
    }
}

#[test]
fn cassie_export_keeps_the_file_and_carries_a_change_into_it() {
    let path = cassie("cassie_simple.sdf");
    let dir = super::common::Scratch::new();
    let (same, changed_file) = (dir.join("same.sdf"), dir.join("changed.sdf"));
    let original = std::fs::read_to_string(&path).unwrap();
    // Without a change: the same design read back.
    let (code, _, err) = run(&["export", "--config", path.to_str().unwrap(), "-o", same.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(std::fs::read_to_string(&same).unwrap() == original, "unchanged, the file comes out byte for byte");
    let a = solve_json(&["solve", "--config", path.to_str().unwrap(), "--json"]);
    let b = solve_json(&["solve", "--config", same.to_str().unwrap(), "--json"]);
    let vals =
        |v: &serde_json::Value| -> Vec<f64> { v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect() };
    for (name, j) in a["initial_assembly"]["joints"].as_object().unwrap() {
        for f in ["s_parent", "s_child", "frame_parent", "frame_child", "q"] {
            let (x, y) = (vals(&j[f]), vals(&b["initial_assembly"]["joints"][name][f]));
            let d = x.iter().zip(&y).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
            assert!(d < 1e-12, "{name}.{f}: {d}");
        }
    }
    // The achilles rod 1 cm longer: the exported file's pose closes its loops as it stands.
    let sdf = read_sdf(&path);
    let spring = sdf.joint("left-achilles-spring-joint");
    assert!(spring.child.ends_with("achilles-rod"));
    let new = spring.in_child.fixed_view::<3, 1>(0, 3).into_owned() + Vector3::new(0.01, 0.0, 0.0);
    let change = set(&spring.name, "s_child", &new);
    let (code, _, err) =
        run(&["export", "--config", path.to_str().unwrap(), "--set", &change, "-o", changed_file.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(&changed_file).unwrap();
    // Only the left leg's links and joints moved: every line of the right leg is the file's.
    let mut element = String::new();
    assert_eq!(text.lines().count(), original.lines().count());
    for (was, now) in original.lines().zip(text.lines()) {
        if let Some(at) = was.find(" name=\"")
            && (was.contains("<link") || was.contains("<joint"))
        {
            element = was[at..].to_string();
        }
        assert!(was == now || element.contains("left-"), "{element}: {was} -> {now}");
    }
    for element in ["<inertial>", "<visual", "<collision", "<limit>", "<mesh>"] {
        assert_eq!(text.matches(element).count(), original.matches(element).count(), "{element} kept");
    }
    let exported = read_sdf(&changed_file);
    let rest = solve_json(&["solve", "--config", changed_file.to_str().unwrap(), "--json"]);
    assert_eq!(rest["initial_assembly"]["iterations"], 0);
    let at = world(&exported, &exported.joints, &rest["initial_assembly"]);
    let (worst, cuts) = worst_cut(&exported.joints, &at, &rest["initial_assembly"]);
    assert_eq!(cuts, 4);
    assert!(worst < 1e-9, "{worst}");
    let moved = exported.joint("left-achilles-spring-joint").in_child.fixed_view::<3, 1>(0, 3).into_owned();
    assert!((moved - new).norm() < 1e-12, "{moved:?}");
    // The rod moved against the pelvis (the file's pose is the re-assembled one).
    let rod = "left-achilles-rod";
    assert!((exported.links[rod] - sdf.links[rod]).norm() > 1e-3);
}

/// Cassie's left achilles rod 1 cm longer, and its knee driven by 0.3 rad (free q, where the legs'
/// loops move): the answer is the configuration next to the start, and the tool says it is in
/// the start's assembly mode. The judgement here is the test's own: the change made in 400
/// small steps, each solved from the last configuration and closed (checked by the suite's
/// independent kinematics), each moving the coordinates little, ends next to the answer.
#[test]
fn cassie_small_changes_are_in_the_start_mode() {
    use reassembly::{Change, SolveOptions, SolverWorkspace, params, solver};
    let path = cassie("cassie_simple.sdf");
    let text = std::fs::read_to_string(&path).unwrap();
    let model =
        reassembly::Mechanism::from_file(reassembly::import::import(Some(&path), &text, None).unwrap().file).unwrap();
    for (joint, field, value) in [
        ("left-achilles-spring-joint", "s_child", vec![0.511187, 0.00132298, 0.00170128]),
        ("left-knee-op", "q", vec![0.3]),
    ] {
        let list = value.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(",");
        let v = solve_json(&[
            "solve",
            "--config",
            path.to_str().unwrap(),
            "--set",
            &format!("{joint}.{field}={list}"),
            "--json",
        ]);
        let result = &v["result"];
        assert_eq!(result["converged"], true, "{joint}");
        assert_eq!(result["mode_changed"], false, "{joint}: {}", result["mode_note"]);
        // The path of small steps.
        let opts = SolveOptions { continuation: false, ..SolveOptions::default() };
        let mut ws = SolverWorkspace::new(&model);
        let mut x = solver::assemble(&model, &mut ws, &opts).design;
        let param = reassembly::Param::parse(&model, &format!("{joint}.{field}")).unwrap();
        let from = params::get(&model, &x, param).numbers();
        let free = params::free_params(&model, &["q".into()], &[param]).unwrap();
        let steps = 400;
        for k in 1..=steps {
            let at: Vec<f64> = from.iter().zip(&value).map(|(a, b)| a + (b - a) * k as f64 / steps as f64).collect();
            let (change, _) = Change::parse(&model, &format!("{joint}.{field}"), &at).unwrap();
            let o = solver::solve(&model, &mut ws, &x, &[change], &free, &opts);
            assert!(o.report.converged, "{joint} step {k}: {}", o.report.message);
            let moved = o.design.q.iter().zip(&x.q).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(moved < 0.01, "{joint} step {k}: a move of {moved}");
            assert!(super::common::independent_violation(&model, &o.design) < 1e-9, "{joint} step {k}");
            x = o.design;
        }
        let mut apart: f64 = 0.0;
        for (k, j) in model.joints.iter().enumerate().filter(|(_, j)| !j.cut) {
            for (i, q) in model.q_of(&x, k).iter().enumerate() {
                apart = apart.max((result["joints"][&j.name]["q"][i].as_f64().unwrap() - q).abs());
            }
        }
        // The legs move with their coordinates free: two ways of taking minimum-norm steps end a
        // little apart along that motion (2e-3 rad for the rod), far less than a leg's other
        // assembly (a loop folded the other way, tenths of a radian and more).
        assert!(apart < 1e-2, "{joint}: the path of small steps ends {apart} rad from the answer");
    }
}
