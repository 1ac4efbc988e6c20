//! SDFormat and URDF read as their specifications say, and designs written back: small files
//! written here, each checked against values worked out from the file by hand or by 4x4
//! transforms in the test.

use std::process::Command;

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use super::common::Scratch;

fn run(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_reassembly")).args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

fn json(args: &[&str]) -> serde_json::Value {
    let (code, out, err) = run(args);
    assert_eq!(code, 0, "{args:?}: {err}");
    serde_json::from_str(&out).unwrap()
}

fn v3(v: &serde_json::Value) -> Vector3<f64> {
    Vector3::new(v[0].as_f64().unwrap(), v[1].as_f64().unwrap(), v[2].as_f64().unwrap())
}

/// A JSON frame (Euler parameters e0 e1 e2 e3) as a matrix.
fn frame(v: &serde_json::Value) -> Matrix3<f64> {
    let e: Vec<f64> = v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(e[0], e[1], e[2], e[3])).to_rotation_matrix().into_inner()
}

fn rpy(r: f64, p: f64, y: f64) -> Matrix3<f64> {
    Rotation3::from_euler_angles(r, p, y).into_inner()
}

/// A planar four-bar in URDF: ground pivots at the origin and at (d, 0, 0), crank a, coupler b,
/// rocker c, all turning about z; the coupler-rocker pin closes the loop in the loop-closure
/// file. The file's pose is the closed one at crank angle `t`, worked out here.
const A: f64 = 1.0;
const B: f64 = 3.5;
const C: f64 = 3.0;
const D: f64 = 4.0;

/// The coupler's and the rocker's angles (global) of the closed four-bar at crank angle `t`
/// (the elbow-up assembly), by intersecting two circles.
fn closed(t: f64) -> (f64, f64) {
    let p = Vector3::new(A * t.cos(), A * t.sin(), 0.0);
    let o = Vector3::new(D, 0.0, 0.0);
    let e = o - p;
    let l = e.norm();
    let x = (B * B - C * C + l * l) / (2.0 * l);
    let h = (B * B - x * x).sqrt();
    let u = e / l;
    let n = Vector3::new(-u.y, u.x, 0.0);
    let j = p + u * x + n * h;
    ((j - p).y.atan2((j - p).x), (j - o).y.atan2((j - o).x))
}

fn fourbar_urdf(t: f64) -> String {
    let (phi, psi) = closed(t);
    format!(
        r#"<?xml version="1.0"?>
<robot name="planar_fourbar">
  <!-- a comment export keeps -->
  <link name="ground"/>
  <link name="crank"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <link name="coupler"/>
  <link name="rocker"/>
  <joint name="crank_joint" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 {t}"/>
    <parent link="ground"/><child link="crank"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/>
  </joint>
  <joint name="coupler_joint" type="continuous">
    <origin xyz="{A} 0 0" rpy="0 0 {}"/>
    <parent link="crank"/><child link="coupler"/><axis xyz="0 0 1"/>
  </joint>
  <joint name="rocker_joint" type="continuous">
    <origin xyz="{D} 0 0" rpy="0 0 {psi}"/>
    <parent link="ground"/><child link="rocker"/><axis xyz="0 0 1"/>
  </joint>
  <transmission name="t1"><type>transmission_interface/SimpleTransmission</type></transmission>
</robot>
"#,
        phi - t
    )
}

const FOURBAR_LOOPS: &str = "joints:\n  - {name: pin, type: spherical, parent: coupler, child: rocker, s_parent: [3.5, 0, 0], s_child: [3.0, 0, 0]}\n";

#[test]
fn urdf_fourbar_with_a_loop_closure_file_follows_its_crank() {
    let dir = Scratch::new();
    let t0 = 0.9;
    let urdf = dir.file("fourbar.urdf", &fourbar_urdf(t0));
    let loops = dir.file("fourbar.loops.yaml", FOURBAR_LOOPS);
    let (u, l) = (urdf.to_str().unwrap(), loops.to_str().unwrap());
    let v = json(&["solve", "--config", u, "--loops", l, "--json"]);
    let init = &v["initial_assembly"];
    assert_eq!(init["iterations"], 0, "the file's pose is closed");
    assert_eq!(v["loops"][0]["cut"], "pin");
    // URDF: the origin is the joint frame in the parent link, the child link's frame the joint's.
    let cj = &init["joints"]["coupler_joint"];
    assert!((v3(&cj["s_parent"]) - Vector3::new(A, 0.0, 0.0)).norm() < 1e-15);
    assert!(v3(&cj["s_child"]).norm() == 0.0);
    // Driven: the crank at t0 + 0.3, the rest from the closed form.
    let t = t0 + 0.3;
    let v = json(&["solve", "--config", u, "--loops", l, "--set", &format!("crank_joint.q={}", t - t0), "--json"]);
    let r = &v["result"];
    assert_eq!(r["converged"], true);
    let q = |n: &str| r["joints"][n]["q"][0].as_f64().unwrap();
    let (phi, psi) = closed(t);
    let (phi0, psi0) = closed(t0);
    assert!((q("crank_joint") - (t - t0)).abs() < 1e-15);
    // Global angles: the coupler's is the crank's plus its own joint's.
    assert!((t + (phi0 - t0) + q("coupler_joint") - phi).abs() < 1e-9, "coupler");
    assert!((psi0 + q("rocker_joint") - psi).abs() < 1e-9, "rocker");
}

#[test]
fn urdf_export_writes_the_design_into_the_file_and_its_loops_beside_it() {
    let dir = Scratch::new();
    let urdf = dir.file("fourbar_export.urdf", &fourbar_urdf(0.9));
    let loops = dir.file("fourbar_export.loops.yaml", FOURBAR_LOOPS);
    let out = dir.join("exported.urdf");
    let (u, l, o) = (urdf.to_str().unwrap(), loops.to_str().unwrap(), out.to_str().unwrap());
    // The coupler's pivot on the crank moved, and the pin on the rocker: a design change.
    let sets = ["--set", "coupler_joint.s_parent=1.1,0,0", "--set", "pin.s_child=2.9,0,0"];
    let (code, _, err) = run(&[&["export", "--config", u, "--loops", l, "-o", o][..], &sets[..]].concat());
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(
        text.contains("<!-- a comment export keeps -->")
            && text.contains("<transmission name=\"t1\">")
            && text.contains("<mass value=\"1\"/>")
    );
    assert!(text.contains("<origin xyz=\"1.1 0 0\""), "{text}");
    let loops_out = format!("{o}.loops.yaml");
    let back = json(&["solve", "--config", o, "--loops", &loops_out, "--json"]);
    let b = &back["initial_assembly"]["joints"];
    assert!((v3(&b["coupler_joint"]["s_parent"]) - Vector3::new(1.1, 0.0, 0.0)).norm() < 1e-12);
    assert!((v3(&b["pin"]["s_child"]) - Vector3::new(2.9, 0.0, 0.0)).norm() < 1e-12);
    // The same design as the export was made of.
    let direct = json(&[&["solve", "--config", u, "--loops", l, "--json"][..], &sets[..]].concat());
    for j in ["crank_joint", "coupler_joint", "rocker_joint", "pin"] {
        for f in ["s_parent", "s_child"] {
            assert!((v3(&b[j][f]) - v3(&direct["result"]["joints"][j][f])).norm() < 1e-12, "{j}.{f}");
        }
        for f in ["frame_parent", "frame_child"] {
            assert!((frame(&b[j][f]) - frame(&direct["result"]["joints"][j][f])).norm() < 1e-12, "{j}.{f}");
        }
    }
}

#[test]
fn urdf_refusals_name_the_link_and_the_joint() {
    let dir = Scratch::new();
    let two_parents = r#"<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
<joint name="j1" type="revolute"><parent link="a"/><child link="c"/></joint>
<joint name="j2" type="revolute"><parent link="b"/><child link="c"/></joint></robot>"#;
    let (code, out, err) = run(&["solve", "--config", dir.file("two.urdf", two_parents).to_str().unwrap()]);
    assert_eq!((code, out.as_str()), (2, ""));
    assert_eq!(err.lines().count(), 1);
    assert!(
        err.contains("two.urdf:3:") && err.contains("'c'") && err.contains("'j1'") && err.contains("'j2'"),
        "{err}"
    );
    let floating = r#"<robot name="r"><link name="a"/><link name="b"/>
<joint name="free" type="floating"><parent link="a"/><child link="b"/></joint></robot>"#;
    let (code, _, err) = run(&["solve", "--config", dir.file("floating.urdf", floating).to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(err.contains("floating.urdf:2:") && err.contains("'free'") && err.contains("floating"), "{err}");
    let (code, _, err) = run(&[
        "solve",
        "--config",
        dir.file("broken.urdf", "<robot name='r'><link name='a'></robot>").to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    assert_eq!(err.lines().count(), 1, "{err}");
}

/// A two-link arm: base, then `arm` 1 m up turned 90 degrees about y, on a revolute joint whose
/// axis the file writes as `axis`, and a child link offset along its own x.
fn arm_sdf(version: &str, axis_element: &str) -> String {
    format!(
        r#"<sdf version="{version}"><model name="arm">
  <link name="base"><pose>0 0 0 0 0 0</pose></link>
  <link name="arm"><pose>0 0 1 0 1.5707963267948966 0</pose></link>
  <joint name="shoulder" type="revolute"><parent>base</parent><child>arm</child>
    <pose>0.5 0 0 0 0 0</pose>{axis_element}</joint>
</model></sdf>"#
    )
}

#[test]
fn sdf_axes_are_read_in_the_frame_each_version_says() {
    let dir = Scratch::new();
    // The arm's frame is turned +90 degrees about y: its x axis is global -z, its z axis global x.
    let arm = rpy(0.0, std::f64::consts::FRAC_PI_2, 0.0);
    let cases = [
        // 1.4: in the model frame; 1.6: in the joint frame, or the model's with use_parent_model_frame.
        ("1.4", "<axis><xyz>1 0 0</xyz></axis>", Vector3::x()),
        ("1.6", "<axis><xyz>1 0 0</xyz></axis>", arm * Vector3::x()),
        ("1.6", "<axis><xyz>1 0 0</xyz><use_parent_model_frame>true</use_parent_model_frame></axis>", Vector3::x()),
        ("1.6", "<axis><xyz>1 0 0</xyz><use_parent_model_frame>1</use_parent_model_frame></axis>", Vector3::x()),
        (
            "1.5",
            "<axis><xyz>1 0 0</xyz><use_parent_model_frame>false</use_parent_model_frame></axis>",
            arm * Vector3::x(),
        ),
        ("1.7", "<axis><xyz>1 0 0</xyz></axis>", arm * Vector3::x()),
        ("1.7", "<axis><xyz expressed_in=\"__model__\">1 0 0</xyz></axis>", Vector3::x()),
        ("1.9", "<axis><xyz expressed_in=\"base\">0 1 0</xyz></axis>", Vector3::y()),
    ];
    for (version, axis, global) in cases {
        let v = json(&["solve", "--config", dir.file("arm.sdf", &arm_sdf(version, axis)).to_str().unwrap(), "--json"]);
        let j = &v["initial_assembly"]["joints"]["shoulder"];
        // The base is the ground at the model frame; the joint frame's z is the axis.
        let z = frame(&j["frame_parent"]) * Vector3::z();
        assert!((z - global).norm() < 1e-12, "{version} {axis}: {z:?}");
        // The joint origin: 0.5 along the arm's x, from the arm's origin 1 m up.
        assert!(
            (v3(&j["s_parent"]) - (Vector3::new(0.0, 0.0, 1.0) + arm * Vector3::new(0.5, 0.0, 0.0))).norm() < 1e-12
        );
        assert!((v3(&j["s_child"]) - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-15);
    }
}

#[test]
fn sdf_1_7_frames_and_relative_poses_mean_what_1_6_poses_do() {
    let dir = Scratch::new();
    // The same arm with its poses chained through a frame and relative_to.
    let v17 = r#"<sdf version="1.8"><model name="arm">
  <frame name="shoulder_mount" attached_to="base"><pose relative_to="base">0 0 0.5 0 0 0</pose></frame>
  <link name="base"/>
  <link name="arm"><pose relative_to="shoulder_mount" degrees="true">0 0 0.5 0 90 0</pose></link>
  <joint name="shoulder" type="revolute"><parent>base</parent><child>arm</child>
    <pose relative_to="arm">0.5 0 0 0 0 0</pose><axis><xyz>1 0 0</xyz></axis></joint>
</model></sdf>"#;
    let a = json(&["solve", "--config", dir.file("arm17.sdf", v17).to_str().unwrap(), "--json"]);
    let b = json(&[
        "solve",
        "--config",
        dir.file("arm16.sdf", &arm_sdf("1.6", "<axis><xyz>1 0 0</xyz></axis>")).to_str().unwrap(),
        "--json",
    ]);
    let (ja, jb) = (&a["initial_assembly"]["joints"]["shoulder"], &b["initial_assembly"]["joints"]["shoulder"]);
    for f in ["s_parent", "s_child"] {
        assert!((v3(&ja[f]) - v3(&jb[f])).norm() < 1e-12, "{f}");
    }
    for f in ["frame_parent", "frame_child"] {
        assert!((frame(&ja[f]) - frame(&jb[f])).norm() < 1e-12, "{f}");
    }
    let cycle = r#"<sdf version="1.7"><model name="m">
  <frame name="f1" attached_to="a"><pose relative_to="f2"/></frame>
  <frame name="f2" attached_to="a"><pose relative_to="f1"/></frame>
  <link name="a"/><link name="b"><pose relative_to="f1"/></link>
  <joint name="j" type="fixed"><parent>a</parent><child>b</child></joint></model></sdf>"#;
    let (code, _, err) = run(&["solve", "--config", dir.file("cycle.sdf", cycle).to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(err.contains("cycle"), "{err}");
    // relative_to is SDFormat 1.7's: read from 1.7 on, refused before.
    let relative = |version: &str| {
        format!(
            r#"<sdf version="{version}"><model name="m"><link name="a"/><link name="b"><pose relative_to="a">1 0 0 0 0 0</pose></link>
  <joint name="j" type="fixed"><parent>a</parent><child>b</child></joint></model></sdf>"#
        )
    };
    let v = json(&["solve", "--config", dir.file("rel17.sdf", &relative("1.7")).to_str().unwrap(), "--json"]);
    assert!((v3(&v["initial_assembly"]["joints"]["j"]["s_parent"]) - Vector3::x()).norm() < 1e-12);
    for version in ["1.6", "1.4"] {
        let (code, _, err) = run(&["solve", "--config", dir.file("rel16.sdf", &relative(version)).to_str().unwrap()]);
        assert_eq!(code, 2, "{version}");
        assert!(err.contains("relative_to needs SDFormat 1.7"), "{version}: {err}");
    }
}

#[test]
fn sdf_world_joint_is_the_ground_and_unsupported_types_are_named() {
    let dir = Scratch::new();
    // A world file: the static model is left out; the joint from world pins the link.
    let world = r#"<?xml version="1.0"?><sdf version="1.6"><world name="w">
  <model name="floor"><static>true</static><link name="plane"/></model>
  <model name="slider"><static>false</static><pose>0 0 2 0 0 0</pose>
    <link name="carriage"><pose>1 0 0 0 0 0</pose></link>
    <joint name="rail" type="prismatic"><parent>world</parent><child>carriage</child><axis><xyz>0 1 0</xyz></axis></joint>
  </model></world></sdf>"#;
    let v = json(&["solve", "--config", dir.file("world.sdf", world).to_str().unwrap(), "--json"]);
    let j = &v["initial_assembly"]["joints"]["rail"];
    // The world's frame is the global one: the carriage is 1 along x of the model, 2 up.
    assert!((v3(&j["s_parent"]) - Vector3::new(1.0, 0.0, 2.0)).norm() < 1e-12);
    assert!((frame(&j["frame_parent"]) * Vector3::z() - Vector3::y()).norm() < 1e-12);
    let screw = r#"<sdf version="1.6"><model name="m"><link name="a"/><link name="b"/>
<joint name="lead" type="screw"><parent>a</parent><child>b</child></joint></model></sdf>"#;
    let (code, _, err) = run(&["solve", "--config", dir.file("screw.sdf", screw).to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(err.contains("screw.sdf:2:") && err.contains("'lead'") && err.contains("screw"), "{err}");
    // No extension: the root element tells.
    let v = json(&["solve", "--config", dir.file("world_no_extension", world).to_str().unwrap(), "--json"]);
    assert_eq!(v["mechanism"], "slider");
}

/// A URDF's `<origin>` as a 4x4 transform, and the motion of its joint about its axis.
struct UrdfJoint {
    name: String,
    parent: String,
    child: String,
    origin: nalgebra::Matrix4<f64>,
    axis: Vector3<f64>,
}

fn iso(r: Matrix3<f64>, t: Vector3<f64>) -> nalgebra::Matrix4<f64> {
    let mut m = nalgebra::Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&t);
    m
}

/// The joints of a URDF as its text says (origin in the parent link, child frame = joint frame).
fn read_urdf(text: &str) -> Vec<UrdfJoint> {
    let doc = roxmltree::Document::parse(text).unwrap();
    let three = |s: Option<&str>| -> Vector3<f64> {
        let v: Vec<f64> = s.unwrap_or("0 0 0").split_whitespace().map(|t| t.parse().unwrap()).collect();
        Vector3::new(v[0], v[1], v[2])
    };
    doc.root_element()
        .children()
        .filter(|n| n.has_tag_name("joint"))
        .map(|j| {
            let o = j.children().find(|c| c.has_tag_name("origin"));
            let (xyz, r) = (three(o.and_then(|o| o.attribute("xyz"))), three(o.and_then(|o| o.attribute("rpy"))));
            let axis =
                three(j.children().find(|c| c.has_tag_name("axis")).and_then(|a| a.attribute("xyz")).or(Some("1 0 0")));
            let link =
                |tag: &str| j.children().find(|c| c.has_tag_name(tag)).unwrap().attribute("link").unwrap().to_string();
            UrdfJoint {
                name: j.attribute("name").unwrap().into(),
                parent: link("parent"),
                child: link("child"),
                origin: iso(rpy(r.x, r.y, r.z), xyz),
                axis,
            }
        })
        .collect()
}

/// Every link's pose at the joint coordinates of a `solve --json` section.
fn urdf_world(
    joints: &[UrdfJoint],
    root: &str,
    section: &serde_json::Value,
) -> std::collections::HashMap<String, nalgebra::Matrix4<f64>> {
    let mut at = std::collections::HashMap::new();
    at.insert(root.to_string(), nalgebra::Matrix4::identity());
    while at.len() <= joints.len() {
        for j in joints {
            if let (Some(p), false) = (at.get(&j.parent).copied(), at.contains_key(&j.child)) {
                let q = section["joints"][&j.name]["q"][0].as_f64().unwrap();
                let turn = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(j.axis), q).into_inner();
                at.insert(j.child.clone(), p * j.origin * iso(turn, Vector3::zeros()));
            }
        }
    }
    at
}

/// A delta robot: three arms on the base, each carrying a parallelogram of two rods (a
/// universal joint at the top, two revolutes, and a ball at the bottom), on one platform. In the
/// URDF the platform hangs from one rod (its ball as three revolutes); the loop-closure file
/// closes the other five rods' balls. The file's pose is closed, worked out here.
struct Delta {
    urdf: String,
    loops: String,
}

const BASE_R: f64 = 1.0;
const ARM: f64 = 1.0;
const ROD: f64 = 2.5;
const WIDTH: f64 = 0.2;
const PLATFORM_R: f64 = 0.3;

fn radial(i: usize) -> (Vector3<f64>, Vector3<f64>) {
    let t = i as f64 * 2.0 * std::f64::consts::PI / 3.0;
    (Vector3::new(t.cos(), t.sin(), 0.0), Vector3::new(-t.sin(), t.cos(), 0.0))
}

fn height() -> f64 {
    let d = BASE_R + ARM - PLATFORM_R;
    (ROD * ROD - d * d).sqrt()
}

/// `roll pitch yaw` of a rotation, for writing a file (accurate away from pitch 90 degrees).
fn angles(r: &Matrix3<f64>) -> String {
    let (a, b, c) = Rotation3::from_matrix_unchecked(*r).euler_angles();
    format!("{a} {b} {c}")
}

fn delta() -> Delta {
    let h = height();
    let mut links = vec!["base".to_string(), "platform".to_string()];
    let mut joints = String::new();
    let mut loops = String::from("joints:\n");
    let mut joint = |name: &str, parent: &str, child: &str, xyz: Vector3<f64>, r: &Matrix3<f64>, axis: &str| {
        joints.push_str(&format!(
            "  <joint name=\"{name}\" type=\"continuous\"><origin xyz=\"{} {} {}\" rpy=\"{}\"/><parent link=\"{parent}\"/><child link=\"{child}\"/><axis xyz=\"{axis}\"/></joint>\n",
            xyz.x, xyz.y, xyz.z, angles(r)
        ));
    };
    for i in 0..3 {
        let (u, t) = radial(i);
        let arm = format!("arm{i}");
        links.push(arm.clone());
        // The arm's frame: x radial, y tangent, z up; it turns about its y.
        let arm_frame = Matrix3::from_columns(&[u, t, Vector3::z()]);
        joint(&format!("shoulder{i}"), "base", &arm, u * BASE_R, &arm_frame, "0 1 0");
        // A rod's frame: x the tangent, z along the rod down to the platform.
        let d = (-u * (BASE_R + ARM - PLATFORM_R) - Vector3::z() * h).normalize();
        let rod_frame = Matrix3::from_columns(&[t, d.cross(&t), d]);
        for (side, offset) in [("a", WIDTH / 2.0), ("b", -WIDTH / 2.0)] {
            let (yoke, rod) = (format!("yoke{i}{side}"), format!("rod{i}{side}"));
            links.extend([yoke.clone(), rod.clone()]);
            let top = Vector3::new(ARM, offset, 0.0);
            joint(&format!("elbow{i}{side}_1"), &arm, &yoke, top, &(arm_frame.transpose() * rod_frame), "1 0 0");
            joint(&format!("elbow{i}{side}_2"), &yoke, &rod, Vector3::zeros(), &Matrix3::identity(), "0 1 0");
            // The ball at the bottom, on the platform (whose frame is at rod 0a's ball, unturned).
            let on_platform = u * PLATFORM_R + t * offset - (radial(0).0 * PLATFORM_R + radial(0).1 * (WIDTH / 2.0));
            if i == 0 && side == "a" {
                links.extend(["wrist1".to_string(), "wrist2".to_string()]);
                joint("ball_x", &rod, "wrist1", Vector3::new(0.0, 0.0, ROD), &Matrix3::identity(), "1 0 0");
                joint("ball_y", "wrist1", "wrist2", Vector3::zeros(), &Matrix3::identity(), "0 1 0");
                joint("ball_z", "wrist2", "platform", Vector3::zeros(), &rod_frame.transpose(), "0 0 1");
            } else {
                loops.push_str(&format!(
                    "  - {{name: ball{i}{side}, type: spherical, parent: {rod}, child: platform, s_parent: [0, 0, {ROD}], s_child: [{}, {}, {}]}}\n",
                    on_platform.x, on_platform.y, on_platform.z
                ));
            }
        }
    }
    let links: String = links.iter().map(|l| format!("  <link name=\"{l}\"/>\n")).collect();
    Delta { urdf: format!("<robot name=\"delta\">\n{links}{joints}</robot>\n"), loops }
}

#[test]
fn urdf_delta_robot_keeps_its_platform_level_and_on_its_three_spheres() {
    let dir = Scratch::new();
    let d = delta();
    let (u, l) = (dir.file("delta.urdf", &d.urdf), dir.file("delta.loops.yaml", &d.loops));
    let (u, l) = (u.to_str().unwrap(), l.to_str().unwrap());
    let v = json(&[
        "solve",
        "--config",
        u,
        "--loops",
        l,
        "--set",
        "shoulder0.q=0.2",
        "--set",
        "shoulder1.q=-0.1",
        "--json",
    ]);
    assert_eq!(v["initial_assembly"]["iterations"], 0, "the file's pose is closed");
    assert_eq!(v["loops"].as_array().unwrap().len(), 5);
    let r = &v["result"];
    assert_eq!(r["converged"], true);
    let joints = read_urdf(&d.urdf);
    let at = urdf_world(&joints, "base", r);
    // Every ball of the loop-closure file closed: the rod's end on the platform's point.
    for line in d.loops.lines().skip(1) {
        let f: Vec<&str> =
            line.split(['{', '}', ',', ':', '[', ']']).map(str::trim).filter(|s| !s.is_empty()).collect();
        let rod = f[f.iter().position(|s| *s == "parent").unwrap() + 1];
        let k = f.iter().position(|s| *s == "s_child").unwrap();
        let p: Vec<f64> = f[k + 1..k + 4].iter().map(|s| s.parse().unwrap()).collect();
        let end = (at[rod] * nalgebra::Vector4::new(0.0, 0.0, ROD, 1.0)).xyz();
        let on = (at["platform"] * nalgebra::Vector4::new(p[0], p[1], p[2], 1.0)).xyz();
        assert!((end - on).norm() < 1e-9, "{rod}: {}", (end - on).norm());
    }
    // The parallelograms keep the platform level (a delta's platform only translates).
    let platform = at["platform"];
    assert!((platform.fixed_view::<3, 3>(0, 0) - Matrix3::identity()).norm() < 1e-9);
    // Its centre on the three spheres about the arms' ends (closed form of the arm angles).
    let centre =
        platform.fixed_view::<3, 1>(0, 3).into_owned() - (radial(0).0 * PLATFORM_R + radial(0).1 * (WIDTH / 2.0));
    // Two arms held where the request sets them, the third free (moved by the minimum-norm steps).
    for i in 0..3 {
        let q = r["joints"][format!("shoulder{i}")]["q"][0].as_f64().unwrap();
        if i < 2 {
            assert_eq!(q, [0.2, -0.1][i]);
        }
        let (u, _) = radial(i);
        let elbow = u * BASE_R + (u * q.cos() - Vector3::z() * q.sin()) * ARM;
        assert!(((centre + u * PLATFORM_R - elbow).norm() - ROD).abs() < 1e-9, "leg {i}");
    }
    assert!((centre.z + height()).abs() > 1e-3, "the platform moved");
}

/// `roll pitch yaw` of a rotation, written out here: yaw from the first column, then pitch and
/// roll from `Rz(-yaw) R` (accurate at any pitch).
fn rpy_of(r: &Matrix3<f64>) -> Vector3<f64> {
    let yaw = r[(1, 0)].atan2(r[(0, 0)]);
    let m = Rotation3::from_axis_angle(&Vector3::z_axis(), -yaw).into_inner() * r;
    Vector3::new((-m[(1, 2)]).atan2(m[(1, 1)]), (-m[(2, 0)]).atan2(m[(0, 0)]), yaw)
}

/// The paper's joint frames (Table 1, Eqs. 52-56), C12 as printed, made a rotation here (the
/// nearest one, by the SVD's polar factor).
fn paper_frames() -> [Matrix3<f64>; 3] {
    let c41 = Matrix3::new(0.0, 0.0, 1.0, 0.0, -1.0, 0.0, 1.0, 0.0, 0.0);
    let printed = Matrix3::new(0.9293, 0.3693, 0.0, -0.2768, 0.6967, 0.6618, 0.2444, -0.6150, 0.7497);
    let svd = printed.svd(true, true);
    let c12 = svd.u.unwrap() * svd.v_t.unwrap();
    let c43 = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0);
    [c41, c12, c43]
}

fn paper_urdf() -> String {
    let [c41, c12, c43] = paper_frames();
    let v = |r: &Matrix3<f64>| {
        let a = rpy_of(r);
        format!("{} {} {}", a.x, a.y, a.z)
    };
    // The universal joint U12 (Rz then Ry) as two revolutes with a cross between them.
    format!(
        r#"<robot name="spatial_fourbar">
  <link name="ground"/><link name="crank"/><link name="cross"/><link name="coupler"/><link name="rocker"/>
  <joint name="R41" type="continuous"><origin xyz="0 0 0" rpy="{}"/><parent link="ground"/><child link="crank"/><axis xyz="0 0 1"/></joint>
  <joint name="U12_1" type="continuous"><origin xyz="2 0 0" rpy="{}"/><parent link="crank"/><child link="cross"/><axis xyz="0 0 1"/></joint>
  <joint name="U12_2" type="continuous"><parent link="cross"/><child link="coupler"/><axis xyz="0 1 0"/></joint>
  <joint name="R43" type="continuous"><origin xyz="-4 -8.5 0" rpy="{}"/><parent link="ground"/><child link="rocker"/><axis xyz="0 0 1"/></joint>
</robot>"#,
        v(&c41),
        v(&c12),
        v(&c43)
    )
}

const PAPER_LOOPS: &str = "joints:\n  - {name: S23, type: spherical, parent: coupler, child: rocker, s_parent: [0, -12.2, 0], s_child: [0, -7.4, 0]}\n";

/// Table 2, column 4 (q only, s'23 -> [0, -10, 0]): q1, q2, q4 in degrees.
const TABLE2_Q: [(&str, f64); 3] = [("R41", 28.9745), ("U12_1", 142.6831), ("R43", 175.4225)];

fn degrees_apart(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

#[test]
fn the_papers_fourbar_as_urdf_gives_table2() {
    let dir = Scratch::new();
    let (u, l) = (dir.file("paper.urdf", &paper_urdf()), dir.file("paper.loops.yaml", PAPER_LOOPS));
    let v = json(&[
        "solve",
        "--config",
        u.to_str().unwrap(),
        "--loops",
        l.to_str().unwrap(),
        "--set",
        "S23.s_parent=0,-10,0",
        "--json",
    ]);
    let r = &v["result"];
    assert_eq!(r["converged"], true);
    for (j, want) in TABLE2_Q {
        let q = r["joints"][j]["q"][0].as_f64().unwrap().to_degrees();
        assert!(degrees_apart(q, want) < 0.005, "{j}: {q} vs the paper's {want}");
    }
}

/// The paper's four-bar in SDFormat: the links where the paper's initial assembly (Table 2,
/// column 3) puts them, worked out here with its frames, so that q = 0 is that assembly.
fn paper_sdf() -> String {
    let [c41, c12, c43] = paper_frames();
    let [q1, q2, q3, q4] = [0.0764_f64, 179.8572, 227.6018, 208.1882].map(f64::to_radians);
    let rz = |t: f64| Rotation3::from_axis_angle(&Vector3::z_axis(), t).into_inner();
    let ry = |t: f64| Rotation3::from_axis_angle(&Vector3::y_axis(), t).into_inner();
    let crank = c41 * rz(q1);
    let coupler = crank * c12 * rz(q2) * ry(q3);
    let rocker = c43 * rz(q4);
    let pose = |t: Vector3<f64>, r: &Matrix3<f64>| {
        let a = rpy_of(r);
        format!("<pose>{} {} {} {} {} {}</pose>", t.x, t.y, t.z, a.x, a.y, a.z)
    };
    // U12's first axis, in the coupler's frame: Ry(q3)^T z.
    let first = ry(q3).transpose() * Vector3::z();
    format!(
        r#"<sdf version="1.6"><model name="spatial_fourbar">
  <link name="ground"/>
  <link name="crank">{}</link>
  <link name="coupler">{}</link>
  <link name="rocker">{}</link>
  <joint name="R41" type="revolute"><parent>ground</parent><child>crank</child><axis><xyz>0 0 1</xyz></axis></joint>
  <joint name="U12" type="universal"><parent>crank</parent><child>coupler</child>
    <axis><xyz>{} {} {}</xyz></axis><axis2><xyz>0 1 0</xyz></axis2></joint>
  <joint name="R43" type="revolute"><parent>ground</parent><child>rocker</child><axis><xyz>0 0 1</xyz></axis></joint>
  <joint name="S23" type="ball"><parent>coupler</parent><child>rocker</child><pose>0 -7.4 0 0 0 0</pose></joint>
</model></sdf>"#,
        pose(Vector3::zeros(), &crank),
        pose(crank * Vector3::new(2.0, 0.0, 0.0), &coupler),
        pose(Vector3::new(-4.0, -8.5, 0.0), &rocker),
        first.x,
        first.y,
        first.z
    )
}

#[test]
fn the_papers_fourbar_as_sdf_gives_table2() {
    let dir = Scratch::new();
    let path = dir.file("paper.sdf", &paper_sdf());
    let v = json(&["solve", "--config", path.to_str().unwrap(), "--set", "S23.s_parent=0,-10,0", "--json"]);
    assert_eq!(v["initial_assembly"]["iterations"], 0, "the file's pose is the paper's assembly");
    let s23 = v3(&v["initial_assembly"]["joints"]["S23"]["s_parent"]);
    assert!((s23 - Vector3::new(0.0, -12.2, 0.0)).norm() < 1e-3, "S23 on the coupler from the file's pose: {s23:?}");
    let r = &v["result"];
    assert_eq!(r["converged"], true);
    // SDFormat's q counts from the file's pose: the paper's angle is the assembly's plus q.
    // (U12 is one joint here: U12_1 of the URDF is its first coordinate.)
    for ((j, want), start) in TABLE2_Q.iter().zip([0.0764, 179.8572, 208.1882]) {
        let q = r["joints"][j.trim_end_matches("_1")]["q"][0].as_f64().unwrap().to_degrees() + start;
        assert!(degrees_apart(q, *want) < 0.005, "{j}: {q} vs the paper's {want}");
    }
}

#[test]
fn a_robot_file_over_the_size_limit_is_refused_before_it_is_parsed() {
    let limit = reassembly::model::file::MAX_FILE_BYTES;
    let text = format!("<sdf version=\"1.6\">{}</sdf>", " ".repeat(limit));
    let e = reassembly::import::import(Some(std::path::Path::new("big.sdf")), &text, None).unwrap_err().to_string();
    assert!(e.contains("big.sdf") && e.contains(&format!("larger than {limit} bytes")), "{e}");
    // A file of exactly the limit is read.
    let head = "<sdf version=\"1.6\"><model name=\"m\"><link name=\"a\"/></model>";
    let ok = format!("{head}{}</sdf>", " ".repeat(limit - head.len() - "</sdf>".len()));
    assert_eq!(ok.len(), limit);
    assert!(reassembly::import::import(Some(std::path::Path::new("big.sdf")), &ok, None).is_ok());
}

fn shoulder_of(sdf: &str) -> Result<serde_json::Value, String> {
    let dir = Scratch::new();
    let (code, out, err) = run(&["solve", "--config", dir.file("pose.sdf", sdf).to_str().unwrap(), "--json"]);
    if code != 0 {
        return Err(err);
    }
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    Ok(v["initial_assembly"]["joints"]["shoulder"].clone())
}

#[test]
fn sdf_pose_formats_and_their_refusals() {
    // The arm's link turned 90 degrees about y, written three ways: radians, degrees, quaternion.
    let with = |link_pose: &str| {
        format!(
            r#"<sdf version="1.9"><model name="arm"><link name="base"/><link name="arm">{link_pose}</link>
<joint name="shoulder" type="revolute"><parent>base</parent><child>arm</child><axis><xyz>1 0 0</xyz></axis></joint></model></sdf>"#
        )
    };
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let radians = shoulder_of(&with("<pose>0 0 1 0 1.5707963267948966 0</pose>")).unwrap();
    let degrees = shoulder_of(&with("<pose degrees=\"true\">0 0 1 0 90 0</pose>")).unwrap();
    let quat = shoulder_of(&with(&format!("<pose rotation_format=\"quat_xyzw\">0 0 1 0 {h} 0 {h}</pose>"))).unwrap();
    for other in [&degrees, &quat] {
        for f in ["frame_parent", "frame_child"] {
            assert!((frame(&radians[f]) - frame(&other[f])).norm() < 1e-12, "{f}");
        }
        assert!((v3(&radians["s_parent"]) - v3(&other["s_parent"])).norm() < 1e-12);
    }
    // The axis, x in the joint frame, is global -z there.
    assert!((frame(&quat["frame_parent"]) * Vector3::z() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
    for (pose, why) in [
        ("<pose rotation_format=\"quat_xyzw\">0 0 1 0 0.7 0 0.7</pose>", "norm"),
        ("<pose rotation_format=\"quat_xyzw\">0 0 1 0 0 0</pose>", "7 numbers"),
        ("<pose>0 0 1 0 0 0 1</pose>", "6 numbers"),
        ("<pose>0 0 nan 0 0 0</pose>", "finite"),
        ("<pose>0 0 inf 0 0 0</pose>", "finite"),
        ("<pose>0 0 one 0 0 0</pose>", "not a number"),
        ("<pose rotation_format=\"euler_xyz\">0 0 1 0 0 0</pose>", "rotation_format"),
        ("<pose degrees=\"maybe\">0 0 1 0 0 0</pose>", "degrees"),
    ] {
        let e = shoulder_of(&with(pose)).unwrap_err();
        assert!(e.contains(why) && e.contains("pose.sdf:1:") && e.lines().count() == 1, "{pose}: {e}");
    }
    // A unit quaternion to the rounding of its printed digits is taken as it is.
    assert!(shoulder_of(&with("<pose rotation_format=\"quat_xyzw\">0 0 1 0 0.7071 0 0.7071</pose>")).is_ok());
}

/// Axes that SDFormat 1.4 states in the model frame turn with their joints when the design is
/// exported at a new configuration: read back, every joint's axis, attachments and frames on
/// the parent and the child are those of the solved design (a revolute joint's axis in its
/// parent's frame does not depend on q).
#[test]
fn sdf_export_turns_model_frame_axes_with_their_joints() {
    let dir = Scratch::new();
    let sdf = r#"<sdf version="1.4"><model name="chain">
  <link name="base"/>
  <link name="l1"><pose>0 0 1 0.3 0 0</pose></link>
  <link name="l2"><pose>0 0.5 1.2 0.3 0.4 0</pose></link>
  <joint name="j1" type="revolute"><parent>base</parent><child>l1</child><pose>0 0.1 0 0 0 0.7</pose><axis><xyz>0 1 0</xyz></axis></joint>
  <joint name="j2" type="revolute"><parent>l1</parent><child>l2</child><pose>0.1 0 0 0.2 0 0</pose><axis></axis></joint>
</model></sdf>"#;
    let path = dir.file("chain14.sdf", sdf);
    let out = dir.join("chain14-out.sdf");
    let (p, o) = (path.to_str().unwrap(), out.to_str().unwrap());
    let (code, _, err) = run(&["export", "--config", p, "--set", "j1.q=0.5", "-o", o]);
    assert_eq!(code, 0, "{err}");
    let solved = json(&["solve", "--config", p, "--set", "j1.q=0.5", "--json"]);
    let back = json(&["solve", "--config", o, "--json"]);
    for j in ["j1", "j2"] {
        let (a, b) = (&solved["result"]["joints"][j], &back["initial_assembly"]["joints"][j]);
        for f in ["s_parent", "s_child"] {
            assert!((v3(&a[f]) - v3(&b[f])).norm() < 1e-12, "{j}.{f}");
        }
        let axis = |v: &serde_json::Value| frame(&v["frame_parent"]) * Vector3::z();
        assert!((axis(a) - axis(b)).norm() < 1e-12, "{j}: axis {:?} read back as {:?}", axis(a), axis(b));
        assert!((frame(&a["frame_child"]) - frame(&b["frame_child"])).norm() < 1e-12, "{j}.frame_child");
    }
}

/// A slider-crank in URDF: crank a about z at the origin, rod b, the slider on a rail (a fixed
/// mount, then a prismatic joint along the rail's x); the rod's pin on the slider closes the
/// loop. Against the closed form x = a cos t + sqrt(b^2 - (a sin t)^2).
#[test]
fn urdf_slider_crank_with_prismatic_and_fixed_joints_follows_its_closed_form() {
    let dir = Scratch::new();
    let (a, b, t0) = (1.0_f64, 3.0_f64, 0.6_f64);
    let x = |t: f64| a * t.cos() + (b * b - (a * t.sin()).powi(2)).sqrt();
    let phi = -(a * t0.sin() / b).asin() - t0;
    let urdf = format!(
        r#"<robot name="slider_crank">
  <link name="ground"/><link name="crank"/><link name="rod"/><link name="rail"/><link name="slider"/>
  <joint name="crank_joint" type="revolute"><origin rpy="0 0 {t0}"/><parent link="ground"/><child link="crank"/><axis xyz="0 0 1"/><limit lower="-4" upper="4" effort="1" velocity="1"/></joint>
  <joint name="rod_joint" type="continuous"><origin xyz="{a} 0 0" rpy="0 0 {phi}"/><parent link="crank"/><child link="rod"/><axis xyz="0 0 1"/></joint>
  <joint name="mount" type="fixed"><origin xyz="0 0 0" rpy="0 0 1.5707963267948966"/><parent link="ground"/><child link="rail"/></joint>
  <joint name="slide" type="prismatic"><origin xyz="0 {} 0" rpy="0 0 -1.5707963267948966"/><parent link="rail"/><child link="slider"/><axis xyz="1 0 0"/><limit lower="0" upper="5" effort="1" velocity="1"/></joint>
</robot>"#,
        -x(t0)
    );
    // The slider's frame is the ground's turned and back, at x(t0) along the ground's x (the
    // rail's -y): the file's pose is closed.
    let loops = format!(
        "joints:\n  - {{name: pin, type: revolute, parent: rod, child: slider, s_parent: [{b}, 0, 0], s_child: [0, 0, 0]}}\n"
    );
    let (u, l) = (dir.file("slider.urdf", &urdf), dir.file("slider.loops.yaml", &loops));
    let (u, l) = (u.to_str().unwrap(), l.to_str().unwrap());
    let v = json(&["solve", "--config", u, "--loops", l, "--set", "crank_joint.q=0.4", "--json"]);
    assert_eq!(v["initial_assembly"]["iterations"], 0, "the file's pose is closed");
    let slide = |s: &serde_json::Value| s["joints"]["slide"]["q"][0].as_f64().unwrap();
    assert_eq!(v["result"]["converged"], true);
    // q of the slide counts from the file's pose, along +x of the ground.
    let want = x(t0 + 0.4) - x(t0);
    assert!((slide(&v["result"]) - want).abs() < 1e-9, "{} vs {want}", slide(&v["result"]));
    let mount = &v["result"]["joints"]["mount"];
    assert_eq!(mount["type"], "fixed");
    assert!((frame(&mount["frame_parent"]) - rpy(0.0, 0.0, std::f64::consts::FRAC_PI_2)).norm() < 1e-12);
    let s = &v["result"]["joints"]["slide"];
    assert_eq!(s["type"], "prismatic");
    // The rail's x, in the rail's frame, is the slide's axis.
    assert!(
        (frame(&s["frame_parent"]) * Vector3::z() - rpy(0.0, 0.0, -std::f64::consts::FRAC_PI_2) * Vector3::x()).norm()
            < 1e-12
    );
}

/// The format of `--config`: the extension decides (whatever the text), else the XML root
/// element after any prolog, else YAML; `export --format` names one of the three.
#[test]
fn formats_are_chosen_by_extension_then_root_element_and_named_for_export() {
    let dir = Scratch::new();
    use reassembly::import::Format;
    use std::path::Path;
    let prolog = "<?xml version=\"1.0\"?>\n<!-- a comment -->\n<!DOCTYPE x>\n  ";
    for (path, text, want) in [
        (Some("a.sdf"), "<robot name=\"r\"/>", Format::Sdf),
        (Some("a.world"), "<robot name=\"r\"/>", Format::Sdf),
        (Some("a.URDF"), "<sdf version=\"1.6\"/>", Format::Urdf),
        (Some("a.yml"), "<sdf version=\"1.6\"/>", Format::Yaml),
        (Some("a.yaml"), "<robot name=\"r\"/>", Format::Yaml),
        (Some("a.xml"), &format!("{prolog}<sdf version=\"1.6\"/>") as &str, Format::Sdf),
        (Some("a.xml"), &format!("{prolog}<robot name=\"r\"/>"), Format::Urdf),
        (None, "<robot name=\"r\"/>", Format::Urdf),
        (None, "mechanism: m", Format::Yaml),
    ] {
        assert_eq!(Format::detect(path.map(Path::new), text), want, "{path:?}: {text}");
    }
    for f in [Format::Yaml, Format::Sdf, Format::Urdf] {
        assert_eq!(Format::parse(f.name()), Some(f));
    }
    assert_eq!((Format::Yaml.name(), Format::Sdf.name(), Format::Urdf.name()), ("yaml", "sdf", "urdf"));
    assert_eq!(Format::parse("xml"), None);
    // Through the CLI: the paper's four-bar from SDFormat written out as YAML loads and gives
    // the same design; an unknown format is refused.
    let sdf = dir.file("formats.sdf", &paper_sdf());
    let yaml = dir.join("formats.yaml");
    let (s, y) = (sdf.to_str().unwrap(), yaml.to_str().unwrap());
    let (code, _, err) = run(&["export", "--config", s, "--format", "yaml", "-o", y]);
    assert_eq!(code, 0, "{err}");
    assert!(std::fs::read_to_string(&yaml).unwrap().contains("joints:"));
    let (a, b) = (json(&["solve", "--config", s, "--json"]), json(&["solve", "--config", y, "--json"]));
    for j in ["R41", "U12", "S23", "R43"] {
        for f in ["s_parent", "s_child"] {
            let (p, q) = (&a["initial_assembly"]["joints"][j][f], &b["initial_assembly"]["joints"][j][f]);
            assert!((v3(p) - v3(q)).norm() < 1e-12, "{j}.{f}: {p} {q}");
        }
    }
    let (code, _, err) = run(&["export", "--config", s, "--format", "xml"]);
    assert_eq!(code, 2);
    assert!(err.contains("--format xml"), "{err}");
}

/// A joint's axis as the file writes it, of any length and direction: the joint frame's z axis
/// is the unit axis (in the parent link at the file's pose, here the identity), for URDF and
/// SDFormat; an axis of no direction is refused.
#[test]
fn joint_axes_of_any_length_and_direction_are_the_frames_z_axis() {
    let dir = Scratch::new();
    let s = std::f64::consts::FRAC_1_SQRT_2;
    for (xyz, want) in [
        ("0 0.6 0.8", Vector3::new(0.0, 0.6, 0.8)),
        ("0 -0.6 -0.8", Vector3::new(0.0, -0.6, -0.8)),
        ("0 0 2", Vector3::z()),
        ("0 0 -1", -Vector3::z()),
        ("3 4 0", Vector3::new(0.6, 0.8, 0.0)),
        ("1e200 1e200 0", Vector3::new(s, s, 0.0)),
        ("1e-200 0 1e-200", Vector3::new(s, 0.0, s)),
    ] {
        let urdf = format!(
            r#"<robot name="r"><link name="base"/><link name="arm"/>
  <joint name="j" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="{xyz}"/>
  <limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#
        );
        let sdf = format!(
            r#"<sdf version="1.7"><model name="r"><link name="base"/><link name="arm"/>
  <joint name="j" type="revolute"><parent>base</parent><child>arm</child><axis><xyz>{xyz}</xyz></axis></joint></model></sdf>"#
        );
        for (name, text) in [("axis.urdf", &urdf), ("axis.sdf", &sdf)] {
            let p = dir.file(name, text);
            let out = json(&["solve", "--config", p.to_str().unwrap(), "--json"]);
            let j = &out["initial_assembly"]["joints"]["j"];
            let (fp, fc) = (frame(&j["frame_parent"]), frame(&j["frame_child"]));
            assert!((fp.column(2) - want).norm() < 1e-12, "{name} {xyz}: {}", fp.column(2));
            assert!((fc.column(2) - want).norm() < 1e-12, "{name} {xyz}: the child's frame too");
        }
    }
    for (name, text) in [
        (
            "zero.urdf",
            r#"<robot name="r"><link name="base"/><link name="arm"/><joint name="j" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#,
        ),
        (
            "zero.sdf",
            r#"<sdf version="1.7"><model name="r"><link name="base"/><link name="arm"/><joint name="j" type="revolute"><parent>base</parent><child>arm</child><axis><xyz>0 0 0</xyz></axis></joint></model></sdf>"#,
        ),
    ] {
        let (code, _, err) = run(&["solve", "--config", dir.file(name, text).to_str().unwrap()]);
        assert_eq!(code, 2, "{name}");
        assert!(err.contains("joint 'j'") && err.contains("no direction"), "{name}: {err}");
    }
}

/// Export writes a pose (SDFormat) or an origin (URDF) into a joint that had none, inside its
/// start tag's element (attribute values with quotes and `>` in them notwithstanding), and the
/// file read back has the design.
#[test]
fn export_inserts_a_missing_pose_or_origin_inside_the_joint() {
    let dir = Scratch::new();
    let sdf = r#"<sdf version="1.7"><model name="r"><link name="base"/><link name="arm"/>
  <joint name="j" type="revolute" note="a > b"><parent>base</parent><child>arm</child><axis><xyz>0 0 1</xyz></axis></joint></model></sdf>"#;
    let urdf = r#"<robot name="r"><link name="base"/><link name="arm"/>
  <joint name="j" type="revolute" note='a > b'><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#;
    for (name, text, field) in [("insert.sdf", sdf, "s_child"), ("insert.urdf", urdf, "s_parent")] {
        let p = dir.file(name, text);
        let out = dir.join(format!("inserted-{name}"));
        let (p, o) = (p.to_str().unwrap(), out.to_str().unwrap());
        let (code, _, err) = run(&["export", "--config", p, "--set", &format!("j.{field}=0.1,0.2,0.3"), "-o", o]);
        assert_eq!(code, 0, "{name}: {err}");
        let written = std::fs::read_to_string(&out).unwrap();
        let inside = &written[written.find("<joint").unwrap()..written.find("</joint>").unwrap()];
        assert!(inside.contains(if field == "s_child" { "<pose" } else { "<origin" }), "{name}: {written}");
        let back = json(&["solve", "--config", o, "--json"]);
        let got = v3(&back["initial_assembly"]["joints"]["j"][field]);
        assert!((got - Vector3::new(0.1, 0.2, 0.3)).norm() < 1e-12, "{name}: {got}");
    }
}

/// The ground of an SDFormat model without a joint to the world, as the file says it: the
/// canonical link (`canonical_link`, else the first) unless some joint makes it a child, then
/// the link no joint makes a child.
#[test]
fn sdf_ground_is_the_canonical_or_root_link() {
    let dir = Scratch::new();
    let ground_of = |name: &str, text: &str| {
        let (code, out, err) = run(&["export", "--config", dir.file(name, text).to_str().unwrap(), "--format", "yaml"]);
        assert_eq!(code, 0, "{name}: {err}");
        out.lines().find_map(|l| l.strip_prefix("ground: ").map(str::to_string)).unwrap()
    };
    // Every link a child (a loop of fixed joints): the canonical link.
    let ring = |canonical: &str| {
        format!(
            r#"<sdf version="1.7"><model name="m"{canonical}>
  <link name="a"/><link name="b"><pose>1 0 0 0 0 0</pose></link><link name="c"><pose>0 1 0 0 0 0</pose></link>
  <joint name="ab" type="fixed"><parent>a</parent><child>b</child></joint>
  <joint name="bc" type="fixed"><parent>b</parent><child>c</child></joint>
  <joint name="ca" type="fixed"><parent>c</parent><child>a</child></joint></model></sdf>"#
        )
    };
    assert_eq!(ground_of("ring_b.sdf", &ring(" canonical_link=\"b\"")), "b");
    assert_eq!(ground_of("ring.sdf", &ring("")), "a");
    // The first link is a joint's child: the link that is none.
    let chain = r#"<sdf version="1.6"><model name="m"><link name="arm"/><link name="base"/>
  <joint name="j" type="revolute"><parent>base</parent><child>arm</child><axis><xyz>0 0 1</xyz></axis></joint></model></sdf>"#;
    assert_eq!(ground_of("chain.sdf", chain), "base");
}

/// `<frame>` (1.7 on): read from 1.7, refused before; a frame's pose without relative_to is in
/// the frame it is attached to.
#[test]
fn sdf_frames_are_attached_where_the_file_says() {
    let dir = Scratch::new();
    let attached = |version: &str, attached_to: &str| {
        format!(
            r#"<sdf version="{version}"><model name="m">
  <link name="a"/><link name="b"><pose>1 0 0 0 0 0</pose></link>
  <frame name="f"{attached_to}><pose>0 0 1 0 0 0</pose></frame>
  <link name="c"><pose relative_to="f">0 2 0 0 0 0</pose></link>
  <joint name="ab" type="fixed"><parent>a</parent><child>b</child></joint>
  <joint name="bc" type="fixed"><parent>b</parent><child>c</child></joint></model></sdf>"#
        )
    };
    let s_parent = |text: &str| {
        let v = json(&["solve", "--config", dir.file("frames.sdf", text).to_str().unwrap(), "--json"]);
        v3(&v["initial_assembly"]["joints"]["bc"]["s_parent"])
    };
    // c is 2 along y of f, f 1 up from b: (0, 2, 1) in b's frame.
    assert!((s_parent(&attached("1.7", " attached_to=\"b\"")) - Vector3::new(0.0, 2.0, 1.0)).norm() < 1e-12);
    // attached_to empty or absent: the model frame, so c is at (0, 2, 1) in the model, (-1, 2, 1) in b.
    assert!((s_parent(&attached("1.9", " attached_to=\"\"")) - Vector3::new(-1.0, 2.0, 1.0)).norm() < 1e-12);
    assert!((s_parent(&attached("1.7", "")) - Vector3::new(-1.0, 2.0, 1.0)).norm() < 1e-12);
    let v16 = attached("1.6", " attached_to=\"b\"").replace(" relative_to=\"f\"", "");
    let (code, _, err) = run(&["solve", "--config", dir.file("frames16.sdf", &v16).to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(err.contains("frame 'f'") && err.contains("from SDFormat 1.7 on"), "{err}");
}

/// What an SDFormat file may not be, each with its reason.
#[test]
fn sdf_refusals_give_their_reasons() {
    let dir = Scratch::new();
    let refused = |name: &str, text: &str| {
        let (code, _, err) = run(&["solve", "--config", dir.file(name, text).to_str().unwrap()]);
        assert_eq!(code, 2, "{name}: {err}");
        err
    };
    let joint = |ty: &str| {
        format!(
            r#"<sdf version="1.6"><model name="m"><link name="a"/><link name="b"/><joint name="k"{ty}><parent>a</parent><child>b</child></joint></model></sdf>"#
        )
    };
    assert!(
        refused("gearbox.sdf", &joint(" type=\"gearbox\"")).contains("a gearbox couples the motions of two joints")
    );
    assert!(refused("screw2.sdf", &joint(" type=\"screw\"")).contains("couples a rotation and a translation"));
    assert!(refused("notype.sdf", &joint(" type=\"\"")).contains("the joint has no type"));
    let e = refused("planar.sdf", &joint(" type=\"planar\""));
    assert!(e.contains("type 'planar' is not supported") && !e.contains("couples"), "{e}");
    // A universal joint's axes must be perpendicular (within 1e-9 of it).
    let universal = |axis2: &str| {
        format!(
            r#"<sdf version="1.6"><model name="m"><link name="a"/><link name="b"/><joint name="u" type="universal"><parent>a</parent><child>b</child>
  <axis><xyz>1 0 0</xyz></axis><axis2><xyz>{axis2}</xyz></axis2></joint></model></sdf>"#
        )
    };
    let e = refused("skew.sdf", &universal("1 1 0"));
    assert!(e.contains("'u'") && e.contains("perpendicular"), "{e}");
    let v = json(&["solve", "--config", dir.file("straight.sdf", &universal("0 1 0")).to_str().unwrap(), "--json"]);
    let f = frame(&v["initial_assembly"]["joints"]["u"]["frame_parent"]);
    assert!((f.column(2) - Vector3::x()).norm() < 1e-12 && (f.column(1) - Vector3::y()).norm() < 1e-12, "{f}");
    // Within the tolerance of perpendicular: the second axis is made exactly perpendicular to
    // the first (its component along it taken out), so the joint frame is a rotation.
    let v = json(&["solve", "--config", dir.file("nearly.sdf", &universal("1e-10 1 0")).to_str().unwrap(), "--json"]);
    let f = frame(&v["initial_assembly"]["joints"]["u"]["frame_parent"]);
    assert!(f.column(1).dot(&f.column(2)).abs() < 1e-15, "{f}");
    assert!((f.column(1) - Vector3::y()).norm() < 1e-15, "{f}");
    // Versions 1.4 to 1.11 only.
    for version in ["1.3", "1.12", "2.0", "0.9"] {
        let e = refused(
            "version.sdf",
            &format!(r#"<sdf version="{version}"><model name="m"><link name="a"/></model></sdf>"#),
        );
        assert!(e.contains("version"), "{version}: {e}");
    }
    // A world whose models are all static has none to solve.
    let e = refused(
        "static.world",
        r#"<sdf version="1.6"><world name="w"><model name="floor"><static>1</static><link name="p"/></model></world></sdf>"#,
    );
    assert!(e.contains("no model"), "{e}");
}

/// A driven design exported as URDF keeps its configuration: the loop-closure file beside it
/// carries the tree joints' coordinates as starting values (`initial:`), so solving the export
/// returns the driven configuration (the crank where it was driven, the rest from the closed
/// form), not the URDF's q = 0. The same values given with `--initial` start the assembly there.
#[test]
fn urdf_export_of_a_driven_design_solves_back_to_its_configuration() {
    let dir = Scratch::new();
    let t0 = 0.9;
    let urdf = dir.file("driven.urdf", &fourbar_urdf(t0));
    let loops = dir.file("driven.loops.yaml", FOURBAR_LOOPS);
    let out = dir.join("driven_out.urdf");
    let (u, l, o) = (urdf.to_str().unwrap(), loops.to_str().unwrap(), out.to_str().unwrap());
    let (code, _, err) = run(&["export", "--config", u, "--loops", l, "--set", "crank_joint.q=0.3", "-o", o]);
    assert_eq!(code, 0, "{err}");
    let loops_out = format!("{o}.loops.yaml");
    let written = std::fs::read_to_string(&loops_out).unwrap();
    assert!(written.contains("initial:") && written.contains("crank_joint:"), "{written}");
    let back = json(&["solve", "--config", o, "--loops", &loops_out, "--json"]);
    let init = &back["initial_assembly"];
    assert_eq!(
        (&init["converged"], &init["iterations"]),
        (&serde_json::json!(true), &serde_json::json!(0)),
        "closed where it starts"
    );
    let q = |n: &str| init["joints"][n]["q"][0].as_f64().unwrap();
    let (t, (phi, psi), (phi0, psi0)) = (t0 + 0.3, closed(t0 + 0.3), closed(t0));
    assert!((q("crank_joint") - 0.3).abs() < 1e-12);
    assert!((t + (phi0 - t0) + q("coupler_joint") - phi).abs() < 1e-9, "coupler");
    assert!((psi0 + q("rocker_joint") - psi).abs() < 1e-9, "rocker");
    // --initial: the same starting values on the command line, for the original files.
    let init_args: Vec<String> =
        ["crank_joint", "coupler_joint", "rocker_joint"].iter().map(|n| format!("--initial={n}.q={}", q(n))).collect();
    let mut args = vec!["solve", "--config", u, "--loops", l, "--json"];
    args.extend(init_args.iter().map(String::as_str));
    let from = json(&args);
    assert_eq!(from["initial_assembly"]["iterations"], 0);
    assert!(
        (from["initial_assembly"]["joints"]["rocker_joint"]["q"][0].as_f64().unwrap() - q("rocker_joint")).abs()
            < 1e-12
    );
    // Refused in one line: a cut joint, an unknown joint, not a coordinate, a count.
    for (bad, says) in [
        ("pin.q=1", "loop-closure joint"),
        ("nobody.q=1", "no joint 'nobody'"),
        ("crank_joint.s_parent=1,0,0", "JOINT.q"),
        ("crank_joint.q=1,2", "crank_joint"),
    ] {
        let (code, out, err) = run(&["solve", "--config", u, "--loops", l, &format!("--initial={bad}")]);
        assert_eq!((code, out.as_str(), err.lines().count()), (2, "", 1), "{bad}: {err}");
        assert!(err.starts_with("error: ") && err.contains(says), "{bad}: {err}");
    }
    let bad_loops = dir.file("bad.loops.yaml", &format!("{FOURBAR_LOOPS}initial:\n  pin: [1.0]\n"));
    let (code, _, err) = run(&["solve", "--config", u, "--loops", bad_loops.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("initial: joint 'pin' is a loop-closure joint"), "{err}");
}

/// Export keeps what the design did not change byte for byte: with no change the URDF and its
/// loops come out as they went in (no origin rewritten through a rotation matrix); with one
/// origin changed, only that element differs, written with the shortest text of its values.
#[test]
fn export_keeps_the_text_of_what_it_did_not_change() {
    let dir = Scratch::new();
    let text = fourbar_urdf(0.9);
    let urdf = dir.file("keep.urdf", &text);
    let loops = dir.file("keep.loops.yaml", FOURBAR_LOOPS);
    let (u, l) = (urdf.to_str().unwrap(), loops.to_str().unwrap());
    let (code, out, err) = run(&["export", "--config", u, "--loops", l]);
    assert_eq!(code, 0, "{err}");
    assert!(out == text, "{out}");
    let (code, out, err) = run(&["export", "--config", u, "--loops", l, "--set", "coupler_joint.s_parent=1.1,0,0"]);
    assert_eq!(code, 0, "{err}");
    let changed: Vec<(&str, &str)> = text.lines().zip(out.lines()).filter(|(a, b)| a != b).collect();
    assert_eq!(changed.len(), 1, "{changed:?}");
    assert!(changed[0].0.contains("<origin xyz=\"3.5 0 0\"") || changed[0].0.contains("<origin xyz="), "{changed:?}");
    assert!(changed[0].1.contains("<origin xyz=\"1.1 0 0\""), "{changed:?}");
}
