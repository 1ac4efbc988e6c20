//! Assembly modes against counts known independently: closed forms (a planar four-bar and a
//! spatial RSSR with the crank held), and a brute-force count of the zeros of the closure
//! conditions written from the joint definitions (the Bennett linkage with one joint held, the
//! paper's spatial four-bar).

use std::f64::consts::PI;

use nalgebra::Vector3;
use reassembly::modes::{ModeError, ModeOptions, Modes, modes};
use reassembly::params::free_params;
use reassembly::{Design, Mechanism, Workspace};

use super::common::{fourbar, independent_joint_points, independent_violation, independent_world};

fn found(model: &Mechanism, design: &Design, free: &[&str]) -> Result<Modes, ModeError> {
    let free: Vec<String> = free.iter().map(|s| s.to_string()).collect();
    let free = free_params(model, &free, &[]).expect("valid free list");
    modes(model, &mut Workspace::new(model), design, &free, &ModeOptions::default())
}

fn wrap(a: f64) -> f64 {
    let w = a.rem_euclid(2.0 * PI);
    if w > PI { w - 2.0 * PI } else { w }
}

/// The zeros of `g >= 0` on the torus [-pi, pi)^2: the local minima of an n x n grid, each
/// refined by a pattern search that halves its step, kept if `g` falls below 1e-9 there.
fn zeros_on_torus(g: impl Fn(f64, f64) -> f64, n: usize) -> Vec<(f64, f64)> {
    let h = 2.0 * PI / n as f64;
    let grid: Vec<Vec<f64>> =
        (0..n).map(|i| (0..n).map(|j| g(-PI + h * i as f64, -PI + h * j as f64)).collect()).collect();
    let v = |i: isize, j: isize| grid[i.rem_euclid(n as isize) as usize][j.rem_euclid(n as isize) as usize];
    let mut zeros: Vec<(f64, f64)> = Vec::new();
    for i in 0..n as isize {
        for j in 0..n as isize {
            let here = v(i, j);
            let minimum = (-1..=1).all(|a| (-1..=1).all(|b| (a, b) == (0, 0) || here <= v(i + a, j + b)));
            if !minimum {
                continue;
            }
            let (mut u, mut w, mut best, mut step) = (-PI + h * i as f64, -PI + h * j as f64, here, h);
            while step > 1e-12 {
                let mut moved = false;
                for (a, b) in [
                    (1.0, 0.0),
                    (-1.0, 0.0),
                    (0.0, 1.0),
                    (0.0, -1.0),
                    (1.0, 1.0),
                    (-1.0, -1.0),
                    (1.0, -1.0),
                    (-1.0, 1.0),
                ] {
                    let t = g(u + a * step, w + b * step);
                    if t < best {
                        (u, w, best, moved) = (u + a * step, w + b * step, t, true);
                    }
                }
                if !moved {
                    step /= 2.0;
                }
            }
            let (u, w) = (wrap(u), wrap(w));
            if best < 1e-9 && !zeros.iter().any(|z| wrap(z.0 - u).abs() < 1e-5 && wrap(z.1 - w).abs() < 1e-5) {
                zeros.push((u, w));
            }
        }
    }
    zeros
}

/// A planar four-bar (revolute joints about z): ground pivots 3.2 apart, crank 1, coupler 3,
/// rocker 2.5; the crank at 0.7 rad.
const PLANAR: &str = "
name: planar_fourbar
ground: ground
bodies: [ground, crank, coupler, rocker]
joints:
  - {name: R1, type: revolute, parent: ground, child: crank, q: [0.7]}
  - {name: R2, type: revolute, parent: crank, child: coupler, s_parent: [1, 0, 0], q: [0.3]}
  - {name: R3, type: revolute, parent: coupler, child: rocker, s_parent: [3, 0, 0], q: [-2.0]}
  - {name: R4, type: revolute, parent: ground, child: rocker, s_parent: [3.2, 0, 0], s_child: [2.5, 0, 0], cut: true}
";

#[test]
fn a_planar_fourbar_with_its_crank_held_has_the_two_assemblies_of_the_closed_form() {
    let m = Mechanism::from_yaml(PLANAR).unwrap();
    let out = found(&m, &m.nominal, &["R2.q", "R3.q"]).unwrap();
    assert_eq!((out.loops.len(), out.count, out.modes.len()), (1, 2.0, 2));
    // The search's completeness: with the line search every start closes the loop (the plain
    // Newton step from the same pseudo-random starts closes 58 of 64).
    assert_eq!((out.loops[0].starts, out.loops[0].converged_starts), (64, 64));
    // Closed form: the coupler-rocker pin C is where the circles about B (radius 3) and about
    // the rocker pivot D (radius 2.5) meet.
    let b = Vector3::new(0.7f64.cos(), 0.7f64.sin(), 0.0);
    let d = Vector3::new(3.2, 0.0, 0.0);
    let (r1, r2, l) = (3.0, 2.5, (d - b).norm());
    let along = (r1 * r1 - r2 * r2 + l * l) / (2.0 * l);
    let across = (r1 * r1 - along * along).sqrt();
    let e = (d - b) / l;
    let n = Vector3::new(-e.y, e.x, 0.0);
    let expected = [b + e * along + n * across, b + e * along - n * across];
    let r3 = m.joint_index("R3").unwrap();
    let mut matched = [false; 2];
    for mode in &out.modes {
        assert!(independent_violation(&m, &mode.design) < 1e-9, "{}", independent_violation(&m, &mode.design));
        assert_eq!(mode.design.q[0], 0.7, "the crank is held");
        let c = independent_joint_points(&m, &mode.design)[r3];
        let k = expected
            .iter()
            .position(|x| (x - c).norm() < 1e-9)
            .unwrap_or_else(|| panic!("{c} is neither of {expected:?}"));
        matched[k] = true;
    }
    assert_eq!(matched, [true, true]);
    // Nearest first, the first one at distance 0 when the design is one of them.
    assert!(out.modes[0].distance <= out.modes[1].distance);
}

/// A spatial RSSR: crank about z at the origin (held at 0.4 rad), rocker about the global x axis
/// through (2, 1.5, 0.5), coupler 2.5 between two spheres (its spin about its own axis idle).
const RSSR: &str = "
name: rssr
ground: ground
bodies: [ground, crank, coupler, rocker]
joints:
  - {name: R1, type: revolute, parent: ground, child: crank, q: [0.4]}
  - {name: S2, type: spherical, parent: crank, child: coupler, s_parent: [1, 0, 0], q: [0.1, 0.2, 0.3]}
  - {name: R4, type: revolute, parent: ground, child: rocker, s_parent: [2, 1.5, 0.5],
     frame_parent: [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], q: [1.0]}
  - {name: S3, type: spherical, parent: coupler, child: rocker, s_parent: [2.5, 0, 0], s_child: [1.2, 0, 0], cut: true}
";

#[test]
fn a_spatial_rssr_with_its_crank_held_has_the_two_assemblies_of_the_closed_form() {
    let m = Mechanism::from_yaml(RSSR).unwrap();
    let out = found(&m, &m.nominal, &["S2.q", "R4.q"]).unwrap();
    assert_eq!((out.count, out.modes.len()), (2.0, 2));
    // 59 of 64 starts close (the plain Newton step: 47).
    assert!(out.loops[0].converged_starts >= 56, "{}", out.loops[0].converged_starts);
    // The coupler's spin about its axis (S2's last angle) changes no loop.
    let s2 = m.joints[m.joint_index("S2").unwrap()].q_offset;
    assert_eq!(out.loops[0].idle, vec![s2 + 2]);
    // Closed form: the rocker point C(phi) = P4 + Ry(90) Rz(phi) (1.2, 0, 0) at distance 2.5 from
    // the crank pin B: 2 c (w_y sin phi - w_z cos phi) = b^2 - |w|^2 - c^2, w = P4 - B.
    let bpin = Vector3::new(0.4f64.cos(), 0.4f64.sin(), 0.0);
    let p4 = Vector3::new(2.0, 1.5, 0.5);
    let (b, c) = (2.5, 1.2);
    let w = p4 - bpin;
    let rr = (w.y * w.y + w.z * w.z).sqrt();
    let k = (b * b - w.norm_squared() - c * c) / (2.0 * c * rr);
    let psi = w.z.atan2(w.y);
    let point = |phi: f64| p4 + Vector3::new(0.0, phi.sin(), -phi.cos()) * c;
    let expected = [point(psi + k.asin()), point(psi + PI - k.asin())];
    let s3 = m.joint_index("S3").unwrap();
    let mut matched = [false; 2];
    for mode in &out.modes {
        assert!(independent_violation(&m, &mode.design) < 1e-9);
        let p = independent_joint_points(&m, &mode.design)[s3];
        let k = expected
            .iter()
            .position(|x| (x - p).norm() < 1e-9)
            .unwrap_or_else(|| panic!("{p} is neither of {expected:?}"));
        matched[k] = true;
        // A sphere's Z-Y-X angles are one of two sets for its rotation, (a, b, c) and (a + pi,
        // pi - b, c + pi): a mode keeps the set nearer the design over the coordinates not idle
        // (its first two angles; R4's is the same in both).
        let (a, b) = (mode.design.q[s2], mode.design.q[s2 + 1]);
        let (a0, b0) = (m.nominal.q[s2], m.nominal.q[s2 + 1]);
        let apart = |x: f64, y: f64| (wrap(x - a0).powi(2) + wrap(y - b0).powi(2)).sqrt();
        assert!(apart(a, b) <= apart(a + PI, PI - b), "({a}, {b}) is the farther set from ({a0}, {b0})");
    }
    assert_eq!(matched, [true, true]);
}

#[test]
fn the_bennett_linkage_with_one_joint_held_has_the_assemblies_a_brute_force_count_finds() {
    let m = Mechanism::from_yaml(include_str!("../../config/bennett.yaml")).unwrap();
    let out = found(&m, &m.nominal, &["R2.q", "R3.q"]).unwrap();
    // Every zero of the closure conditions over (R2, R3), R1 held at the file's 0.6.
    let at = |u: f64, v: f64| {
        let mut d = m.nominal.clone();
        (d.q[1], d.q[2]) = (u, v);
        independent_violation(&m, &d)
    };
    let zeros = zeros_on_torus(at, 180);
    // One: Bennett's input-output relation, tan(t1/2) tan(t2/2) = const, has one t2 a t1.
    assert_eq!(zeros.len(), 1, "{zeros:?}");
    assert_eq!(out.count, zeros.len() as f64, "modes {:?}, zeros {zeros:?}", out.loops[0].modes);
    for z in &zeros {
        assert!(
            out.modes
                .iter()
                .any(|mode| wrap(mode.design.q[1] - z.0).abs() < 1e-6 && wrap(mode.design.q[2] - z.1).abs() < 1e-6),
            "{z:?} not found"
        );
    }
    // With R1 free too the linkage moves (Bennett's one degree of freedom): no isolated modes.
    match found(&m, &m.nominal, &["q"]) {
        Err(ModeError::Mobile { dof: 1, cuts }) => assert_eq!(cuts, vec!["R4".to_string()]),
        other => panic!("{other:?}"),
    }
}

#[test]
fn the_papers_fourbar_has_the_assemblies_a_brute_force_count_finds() {
    let m = fourbar();
    let out = found(&m, &m.nominal, &["q"]).unwrap();
    // Independently: the rocker's S23 point runs on a circle (three rocker angles fix it); the
    // coupler's S23 point is a function of R41 and U12's first angle (the second spins the
    // coupler about the line through it). The modes are the zeros over those two angles of the
    // coupler point's distance from that circle (in its plane and from its axis).
    let (u12, r43, s23) = (m.joint_index("U12").unwrap(), m.joint_index("R43").unwrap(), m.joint_index("S23").unwrap());
    let (qu, qr) = (m.joints[u12].q_offset, m.joints[r43].q_offset);
    let rocker = m.source.bodies.iter().position(|b| *b == m.source.joints[s23].child).unwrap();
    let s_child = m.nominal.joints[s23].s_child;
    let rocker_point = |phi: f64| {
        let mut d = m.nominal.clone();
        d.q[qr] = phi;
        let t = independent_world(&m, &d)[rocker].unwrap();
        (t * s_child.push(1.0)).xyz()
    };
    let (a, b, c) = (rocker_point(0.0), rocker_point(2.0), rocker_point(4.0));
    let normal = (b - a).cross(&(c - a)).normalize();
    // The circumcentre of a, b, c.
    let (ab, ac) = (b - a, c - a);
    let centre = a
        + (ab.norm_squared() * ac.cross(&ab.cross(&ac)) + ac.norm_squared() * ab.cross(&ac).cross(&ab))
            / (2.0 * ab.cross(&ac).norm_squared());
    let radius = (a - centre).norm();
    let off_circle = |u: f64, v: f64| {
        let mut d = m.nominal.clone();
        (d.q[0], d.q[qu]) = (u, v);
        let p = independent_joint_points(&m, &d)[s23];
        let along = (p - centre).dot(&normal);
        let radial = ((p - centre).norm_squared() - along * along).sqrt() - radius;
        along.hypot(radial)
    };
    let zeros = zeros_on_torus(off_circle, 180);
    assert_eq!(out.count, zeros.len() as f64, "modes {:?}, zeros {zeros:?}", out.loops[0].modes);
    assert_eq!(out.count, 4.0, "the count stated in the module's documentation of the tests");
    for z in &zeros {
        assert!(
            out.modes
                .iter()
                .any(|mode| wrap(mode.design.q[0] - z.0).abs() < 1e-6 && wrap(mode.design.q[qu] - z.1).abs() < 1e-6),
            "{z:?} not found"
        );
    }
    // U12's second angle is idle, and every mode keeps the design's value of it.
    assert_eq!(out.loops[0].idle, vec![qu + 1]);
    for mode in &out.modes {
        assert_eq!(mode.design.q[qu + 1], m.nominal.q[qu + 1]);
        assert!(independent_violation(&m, &mode.design) < 1e-9);
    }
}

#[test]
fn an_impossible_design_has_no_mode_and_design_parameters_are_refused() {
    let m = fourbar();
    let mut d = m.nominal.clone();
    // The coupler's S23 attachment 100 long: no closure at all.
    let s23 = m.joint_index("S23").unwrap();
    d.joints[s23].s_parent = Vector3::new(0.0, -100.0, 0.0);
    let out = found(&m, &d, &["q"]).unwrap();
    assert_eq!((out.count, out.modes.len(), out.loops[0].converged_starts), (0.0, 0, 0));
    assert!(matches!(found(&m, &m.nominal, &["S23.s_parent"]), Err(ModeError::NotCoordinates(_))));
}

#[cfg(feature = "cli")]
#[test]
fn the_modes_command_lists_them_nearest_first_and_says_when_there_is_none() {
    let run = |args: &[&str]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_reassembly")).args(args).output().unwrap();
        (out.status.code().unwrap(), String::from_utf8(out.stdout).unwrap(), String::from_utf8(out.stderr).unwrap())
    };
    // Table 2's change: two assemblies, the nearest the paper's column 4 (R41 28.9745 degrees).
    let (code, stdout, _) = run(&["modes", "--set", "S23.s_parent=0,-10,0", "--json"]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["count"], 2.0);
    let listed = v["modes"].as_array().unwrap();
    assert_eq!(listed.len(), 2);
    assert!(listed[0]["distance"].as_f64().unwrap() <= listed[1]["distance"].as_f64().unwrap());
    let r41 = listed[0]["joints"]["R41"]["q"][0].as_f64().unwrap().to_degrees();
    assert!((r41 - 28.9745).abs() < 0.01, "{r41}");
    assert_eq!(v["loops"][0]["cuts"], serde_json::json!(["S23"]));
    assert_eq!(v["loops"][0]["idle"], serde_json::json!(["U12_2"]));
    assert_eq!(v["loops"][0]["count"], 2);
    for m in listed {
        assert!(m["residual_norm"].as_f64().unwrap() <= 1e-10);
    }
    // The table: a column a coordinate, each value right-aligned under its name however long the
    // name (R41 renamed here), angles in degrees.
    let long = reassembly::SPATIAL_FOURBAR_YAML.replace(
        "    type: revolute\n    parent: ground\n",
        "    type: revolute\n    coordinate_names: [left_crank_angle_of_the_linkage]\n    parent: ground\n",
    );
    assert_ne!(long, reassembly::SPATIAL_FOURBAR_YAML);
    let dir = super::common::Scratch::new();
    let path = dir.file("long-names.yaml", &long);
    let (code, stdout, _) = run(&["modes", "--config", path.to_str().unwrap(), "--set", "S23.s_parent=0,-10,0"]);
    assert_eq!(code, 0);
    let lines: Vec<&str> = stdout.lines().collect();
    let header = lines.iter().position(|l| l.trim_start().starts_with("mode")).expect("a header");
    let names = ["left_crank_angle_of_the_linkage", "U12_1", "U12_2", "R43"];
    let ends: Vec<usize> = names.iter().map(|n| lines[header].find(&format!(" {n}")).expect(n) + 1 + n.len()).collect();
    let row = lines[header + 1];
    assert_eq!(row.split_whitespace().count(), 3 + names.len(), "{stdout}");
    for (n, &end) in names.iter().zip(&ends) {
        assert!(
            row.len() >= end && row.as_bytes()[end - 1] == b'd' && (end == row.len() || row.as_bytes()[end] == b' '),
            "{n} column: {stdout}"
        );
    }
    let shown: f64 = row[..ends[0] - 1].rsplit(' ').next().unwrap().parse().unwrap();
    assert!((shown - r41).abs() <= 0.5e-4, "the JSON's nearest mode, to the table's 4 decimals: {shown} {r41}");
    // --starts and --limit reach the search: 8 starts, one of the two listed.
    let (code, stdout, _) = run(&["modes", "--set", "S23.s_parent=0,-10,0", "--starts", "8", "--limit", "1", "--json"]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(
        (v["loops"][0]["starts"].clone(), v["count"].clone(), v["modes"].as_array().unwrap().len()),
        (8.into(), 2.0.into(), 1)
    );
    // A block with no free coordinate (the second of two independent four-bars, all of whose
    // coordinates are held) has its line and no table.
    let two = dir.file(
        "two-blocks.yaml",
        &reassembly::model::file::to_yaml(&reassembly::generate::fourbars(2, reassembly::generate::Kind::Independent))
            .unwrap(),
    );
    let (code, stdout, stderr) =
        run(&["modes", "--config", two.to_str().unwrap(), "--free", "R41_1.q,U12_1.q,R43_1.q"]);
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(stdout.lines().filter(|l| l.trim_start().starts_with("mode ")).count(), 1, "one table: {stdout}");
    assert!(stdout.lines().any(|l| l.starts_with("loop(s) closed by S23_2: 1 mode(s)")), "{stdout}");
    // The impossible design: exit 1, one line saying which loop has no closure, and no table.
    let (code, stdout, stderr) = run(&["modes", "--set", "S23.s_parent=0,-6,0"]);
    assert!(!stdout.contains("distance"), "{stdout}");
    assert_eq!(code, 1);
    assert!(stderr.lines().any(|l| l.starts_with("no assembly: the loop(s) closed by S23")), "{stderr}");
    // Not coordinates, or a loop that still moves: one error line, exit 2.
    let (code, stdout, stderr) = run(&["modes", "--free", "s"]);
    assert_eq!((code, stdout.as_str()), (2, ""));
    assert!(
        stderr.lines().last().unwrap().starts_with("error: assembly modes are counted over joint coordinates only"),
        "{stderr}"
    );
    let (code, _, stderr) = run(&["modes", "--config", "config/bennett.yaml"]);
    assert_eq!(code, 2);
    assert!(
        stderr.contains("error: the loop(s) closed by R4 move with these coordinates free (1 degree(s) of freedom"),
        "{stderr}"
    );
    // solve from another assembly's estimates: the change is reached in another mode, and says so.
    let other = reassembly::SPATIAL_FOURBAR_YAML
        .replace("q_deg: [0]", "q_deg: [-128.73]")
        .replace("q_deg: [180, 227.6]", "q_deg: [-62.37, 227.6]")
        .replace("q_deg: [208.3]", "q_deg: [139.17]");
    assert_ne!(other, reassembly::SPATIAL_FOURBAR_YAML);
    let path = dir.file("other-mode.yaml", &other);
    let (code, stdout, _) =
        run(&["solve", "--config", path.to_str().unwrap(), "--set", "S23.s_parent=0,-10,0", "--json"]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["result"]["converged"], true);
    assert_eq!(v["result"]["mode_changed"], true);
    assert!(
        v["result"]["mode_note"]
            .as_str()
            .unwrap()
            .starts_with("no assembly in the start's mode: the new design has 2 assembly mode(s)"),
        "{}",
        v["result"]
    );
    // --mode K starts from mode K of the assembled design and stays in it: four different
    // results for a small change, each in its own mode, and no fifth mode.
    let mut r41 = Vec::new();
    for k in 1..=4 {
        let (code, stdout, _) = run(&["solve", "--set", "S23.s_parent=0,-11.9,0", "--mode", &k.to_string(), "--json"]);
        assert_eq!(code, 0, "mode {k}");
        let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
        assert_eq!(
            (v["result"]["converged"].clone(), v["result"]["mode_changed"].clone(), v["result"]["mode"].clone()),
            (true.into(), false.into(), k.into())
        );
        r41.push(v["result"]["joints"]["R41"]["q"][0].as_f64().unwrap());
    }
    assert!(r41.iter().enumerate().all(|(i, a)| r41[..i].iter().all(|b| (a - b).abs() > 0.1)), "{r41:?}");
    let (code, _, stderr) = run(&["solve", "--mode", "5"]);
    assert_eq!(code, 2);
    assert!(stderr.contains("error: --mode: mode 5: the start has 4 assembly mode(s)"), "{stderr}");
    // Kept in mode 3, Table 2's change is not reached (the continuation from there finds none),
    // and no other mode is tried.
    let (code, stdout, _) = run(&["solve", "--set", "S23.s_parent=0,-10,0", "--mode", "3", "--json"]);
    assert_eq!(code, 1);
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert!(
        v["result"]["message"].as_str().unwrap().starts_with("not assembled: the continuation could not reach"),
        "{}",
        v["result"]["message"]
    );
    // The impossible change says that no mode closes it.
    let (code, stdout, _) = run(&["solve", "--set", "S23.s_parent=0,-6,0", "--json"]);
    assert_eq!(code, 1);
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert!(
        v["result"]["message"]
            .as_str()
            .unwrap()
            .ends_with("no assembly mode of the new design closes the loop(s) of S23 (64 starts)"),
        "{}",
        v["result"]["message"]
    );
}

/// The paper's four-bar assembled from the estimates of another of its assemblies, then Table 2's
/// change: the continuation from there finds no assembly on its path, yet the new design has two;
/// the nearest is returned, and an impossible design is declared so only when no mode closes it.
#[test]
fn a_change_the_start_cannot_reach_is_assembled_in_another_mode_and_only_none_is_impossible() {
    use reassembly::modes::{Reached, solve_in_any_mode};
    use reassembly::params::Change;
    use reassembly::solver::{assemble, solve};
    use reassembly::{SolveOptions, SolverWorkspace};
    let m = fourbar();
    let mut ws = SolverWorkspace::new(&m);
    let opts = SolveOptions::default();
    let mut estimates = m.nominal.clone();
    estimates.q.copy_from_slice(&[
        -128.73f64.to_radians(),
        -62.37f64.to_radians(),
        227.6f64.to_radians(),
        139.17f64.to_radians(),
    ]);
    let start = solve(&m, &mut ws, &estimates, &[], &free_params(&m, &["q".into()], &[]).unwrap(), &opts);
    assert!(start.report.converged);
    let free = free_params(&m, &["q".into()], &[]).unwrap();
    let change = |y: f64| vec![Change::parse(&m, "S23.s_parent", &[0.0, y, 0.0]).unwrap().0];
    let (out, reached) =
        solve_in_any_mode(&m, &mut ws, &start.design, &change(-10.0), &free, &opts, &ModeOptions::default());
    assert!(
        !solve(&m, &mut ws, &start.design, &change(-10.0), &free, &opts).report.converged,
        "the plain solve fails from there"
    );
    assert_eq!(reached, Reached::OtherMode { count: 2.0 });
    assert!(
        out.report.converged
            && out.report.message.starts_with("assembled from the nearest of the new design's 2 assembly mode(s)"),
        "{}",
        out.report.message
    );
    assert!(independent_violation(&m, &out.design) < 1e-9);
    // It is the mode of the new design nearest the start's configuration.
    let mut changed = start.design.clone();
    changed.joints[m.joint_index("S23").unwrap()].s_parent = Vector3::new(0.0, -10.0, 0.0);
    let all = found(&m, &changed, &["q"]).unwrap();
    let nearest = &all.modes[0].design;
    assert!(
        (0..4).filter(|&q| q != 2).all(|q| wrap(out.design.q[q] - nearest.q[q]).abs() < 1e-8),
        "{:?} {:?}",
        out.design.q,
        nearest.q
    );
    // Its iterations are those of both solves: the one from the start that failed, and the one
    // from the mode to the solver's tolerances.
    let failed = solve(&m, &mut ws, &start.design, &change(-10.0), &free, &opts).report.iterations;
    let from_mode = solve(&m, &mut ws, nearest, &[], &free, &opts).report.iterations;
    assert!(failed > 1, "{failed}");
    assert_eq!(out.report.iterations, failed + from_mode, "{failed} + {from_mode}");
    // Reached from the start in its own mode: no search.
    let assembled = assemble(&m, &mut ws, &opts).design;
    let (ok, reached) =
        solve_in_any_mode(&m, &mut ws, &assembled, &change(-10.0), &free, &opts, &ModeOptions::default());
    assert!(ok.report.converged && reached == Reached::FromStart);
    // Impossible: no mode anywhere, and the solve's own failure is kept.
    let (bad, reached) =
        solve_in_any_mode(&m, &mut ws, &start.design, &change(-6.0), &free, &opts, &ModeOptions::default());
    assert!(!bad.report.converged);
    assert_eq!(reached, Reached::Nowhere { open: vec!["S23".to_string()], starts: 64 });
    // A frame among the free unknowns (which does not help here): the other modes cannot be
    // searched, and that is said.
    let mixed = free_params(&m, &["q".into(), "R41.frame_child".into()], &[]).unwrap();
    let (bad, reached) =
        solve_in_any_mode(&m, &mut ws, &start.design, &change(-6.0), &mixed, &opts, &ModeOptions::default());
    assert!(!bad.report.converged);
    assert!(
        matches!(reached, Reached::NotSearched(ref why) if why.contains("joint coordinates only, and R41.frame_child")),
        "{reached:?}"
    );
    // Out of iterations is not a design without an assembly: the modes are searched, and the
    // same mode is returned.
    let (short, reached) = solve_in_any_mode(
        &m,
        &mut ws,
        &start.design,
        &change(-10.0),
        &free,
        &SolveOptions { max_iterations: 2, ..opts.clone() },
        &ModeOptions::default(),
    );
    assert!(
        short.report.converged && reached == Reached::OtherMode { count: 2.0 },
        "{reached:?} {}",
        short.report.message
    );
    assert!(
        (0..4).filter(|&q| q != 2).all(|q| wrap(short.design.q[q] - nearest.q[q]).abs() < 1e-8),
        "{:?} {:?}",
        short.design.q,
        nearest.q
    );
    // Out of time is the caller's budget: no search.
    let (late, reached) = solve_in_any_mode(
        &m,
        &mut ws,
        &start.design,
        &change(-10.0),
        &free,
        &SolveOptions { timeout: Some(std::time::Duration::from_nanos(1)), ..opts.clone() },
        &ModeOptions::default(),
    );
    assert!(!late.report.converged && late.report.timed_out && reached == Reached::FromStart, "{reached:?}");
}

/// A request's time limit bounds the search for modes too: past its deadline the search makes
/// no more starts (the design itself is always one), says so, and a design is then neither
/// declared impossible nor solved in a mode numbered by a search cut short.
#[test]
fn the_search_for_modes_stops_at_its_deadline_and_says_so() {
    use reassembly::SolveOptions;
    use reassembly::modes::{Reached, solve_in_any_mode, solve_in_mode};
    use reassembly::params::Change;
    let opts = SolveOptions::default();
    let (m, mut ws, start) = super::common::assembled(&opts);
    let free = free_params(&m, &["q".into()], &[]).unwrap();
    let past = ModeOptions { deadline: Some(std::time::Instant::now()), ..ModeOptions::default() };
    let cut = modes(&m, &mut ws.kinematics, &start, &free, &past).unwrap();
    assert_eq!(
        (cut.loops[0].starts, cut.loops[0].timed_out, cut.loops[0].modes.len()),
        (1, true, 1),
        "the design itself only"
    );
    let later = ModeOptions {
        deadline: std::time::Instant::now().checked_add(std::time::Duration::from_secs(3600)),
        ..ModeOptions::default()
    };
    let whole = modes(&m, &mut ws.kinematics, &start, &free, &later).unwrap();
    assert_eq!((whole.loops[0].starts, whole.loops[0].timed_out, whole.loops[0].modes.len()), (64, false, 4));
    // The impossible change of Table 2's kind: out of time is not "no assembly anywhere".
    let change = vec![Change::parse(&m, "S23.s_parent", &[0.0, -6.0, 0.0]).unwrap().0];
    let (bad, reached) = solve_in_any_mode(&m, &mut ws, &start, &change, &free, &opts, &past);
    assert!(!bad.report.converged);
    assert_eq!(reached, Reached::NotSearched("out of time after 1 of 64 starts".to_string()));
    let (_, reached) = solve_in_any_mode(&m, &mut ws, &start, &change, &free, &opts, &later);
    assert_eq!(reached, Reached::Nowhere { open: vec!["S23".to_string()], starts: 64 });
    // Mode 1 is the start's own: still not given from a search cut short.
    let err = solve_in_mode(&m, &mut ws, &start, 1, &[], &free, &opts, &past).unwrap_err();
    assert_eq!(err, reassembly::Error::ModesOutOfTime { mode: 1, starts: 1, of: 64 });
    assert_eq!(err.to_string(), "mode 1: out of time after 1 of 64 starts of the search for the start's modes");
    assert!(solve_in_mode(&m, &mut ws, &start, 3, &[], &free, &opts, &later).unwrap().0.report.converged);
    // A solve's options give the search their time limit from now, and none without one.
    let limited =
        ModeOptions::for_solve(&SolveOptions { timeout: Some(std::time::Duration::from_secs(60)), ..opts.clone() });
    let left = limited.deadline.unwrap().duration_since(std::time::Instant::now());
    assert!(left <= std::time::Duration::from_secs(60) && left > std::time::Duration::from_secs(50), "{left:?}");
    assert_eq!(ModeOptions::for_solve(&opts).deadline, None);
    // And their tolerances: the solve's rank tolerance, its tolerance where tighter than 1e-10.
    let tight = ModeOptions::for_solve(&SolveOptions { tolerance: 1e-12, rank_tolerance: 1e-6, ..opts.clone() });
    assert_eq!((tight.tolerance, tight.rank_tolerance), (1e-12, 1e-6));
    let loose = ModeOptions::for_solve(&SolveOptions { tolerance: 1e-8, ..opts.clone() });
    assert_eq!((loose.tolerance, loose.rank_tolerance), (1e-10, opts.rank_tolerance));
}

/// Every other mode of the paper's four-bar is reported as another mode by the identity
/// comparison (whatever sign a determinant has there), the mode itself is not, and a design
/// change carried out in the start's mode is not either.
#[test]
fn changed_loops_tells_every_other_mode_apart_and_a_change_in_the_same_mode_not() {
    use reassembly::SolveOptions;
    use reassembly::modes::changed_loops;
    use reassembly::params::Change;
    use reassembly::solver::solve;
    let opts = SolveOptions::default();
    let (m, mut ws, start) = super::common::assembled(&opts);
    let free = free_params(&m, &["q".into()], &[]).unwrap();
    let all = found(&m, &start, &["q"]).unwrap();
    assert_eq!(all.modes.len(), 4);
    assert!(all.modes[0].distance < 1e-9, "the start is the nearest mode");
    for (k, mode) in all.modes.iter().enumerate() {
        let changed = changed_loops(&m, &mut ws, &start, &mode.design, &[], &free, &opts).unwrap();
        let expected: Vec<Vec<String>> = if k == 0 { vec![] } else { vec![vec!["S23".to_string()]] };
        assert_eq!(changed, expected, "mode {k}");
    }
    // Table 2's change from the start: the same mode. From mode 2's configuration (the same
    // change, solved there): another.
    let change = vec![Change::parse(&m, "S23.s_parent", &[0.0, -10.0, 0.0]).unwrap().0];
    let same = solve(&m, &mut ws, &start, &change, &free, &opts);
    assert!(same.report.converged);
    assert_eq!(
        changed_loops(&m, &mut ws, &start, &same.design, &change, &free, &opts).unwrap(),
        Vec::<Vec<String>>::new()
    );
    let other = solve(&m, &mut ws, &all.modes[1].design, &change, &free, &opts);
    assert!(other.report.converged);
    assert_eq!(
        changed_loops(&m, &mut ws, &start, &other.design, &change, &free, &opts).unwrap(),
        vec![vec!["S23".to_string()]]
    );
}

/// The plain Newton iteration (no continuation) rises before it converges from many starts: the
/// solver follows it while it beats its smallest residual, and when it gives up it returns the
/// smallest residual reached, not the configuration after the last step. Checked on pseudo-random
/// starts of the RSSR against the undamped iteration written out with `newton_step`.
#[test]
fn the_plain_iteration_is_followed_through_a_rise_and_ends_at_its_smallest_residual() {
    use reassembly::solver::{newton_step, solve};
    use reassembly::{SolveOptions, SolverWorkspace};
    let m = Mechanism::from_yaml(RSSR).unwrap();
    let free = free_params(&m, &["S2.q".into(), "R4.q".into()], &[]).unwrap();
    let opts = SolveOptions { continuation: false, ..SolveOptions::default() };
    let mut ws = SolverWorkspace::new(&m);
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 * PI - PI
    };
    let (mut through_a_rise, mut gave_up) = (0, 0);
    for _ in 0..300 {
        let mut start = m.nominal.clone();
        for q in 1..5 {
            start.q[q] = next();
        }
        // The undamped iteration, step by step: its residuals.
        let mut x = start.clone();
        let mut norms = Vec::new();
        for _ in 0..40 {
            norms.push(newton_step(&m, &mut ws, &mut x, &free, &opts).0);
        }
        let converged_plainly = *norms.last().unwrap() < 1e-12 && norms.iter().all(|n| n.is_finite());
        let rises = norms.windows(2).take(4).any(|w| w[1] > w[0]);
        let out = solve(&m, &mut ws, &start, &[], &free, &opts);
        if converged_plainly && rises && norms.iter().position(|n| *n < 1e-12).unwrap() < 8 {
            assert!(out.report.converged, "{} from {:?}: {:?}", out.report.message, start.q, &norms[..8]);
            through_a_rise += 1;
        }
        if !out.report.converged {
            gave_up += 1;
            // What it reports is a residual it reached, no larger than where it started.
            assert!(
                out.report.residual_norm <= norms[0] * (1.0 + 1e-12),
                "{} > {}",
                out.report.residual_norm,
                norms[0]
            );
            assert!(
                (out.report.residual_norm - independent_violation(&m, &out.design)).abs() < 1e-9 * (1.0 + norms[0])
            );
        }
    }
    assert!(through_a_rise >= 5 && gave_up >= 1, "{through_a_rise} {gave_up}");
}

/// The nearest feasible design over the closest configurations of every mode: for the paper's
/// impossible change the attachment vectors suffice and the suggestion, sent back, assembles;
/// a Bennett linkage whose link is lengthened closes by no move of attachment vectors from any
/// closest configuration (its revolute cut's axis equations), and the suggestion then turns
/// joint frames too, saying so.
#[test]
fn the_nearest_feasible_design_is_the_smallest_over_the_modes_and_turns_frames_when_it_must() {
    use reassembly::modes::nearest_feasible_in;
    use reassembly::modes::nearest_feasible_over_modes;
    use reassembly::params::{Change, set};
    use reassembly::solver::{assemble, solve};
    use reassembly::{SolveOptions, SolverWorkspace};
    let opts = SolveOptions::default();
    let check = |m: &Mechanism, changes: &[Change], expect_groups: &str| {
        let mut ws = SolverWorkspace::new(m);
        let start = assemble(m, &mut ws, &opts);
        assert!(start.report.converged);
        let free = free_params(m, &["q".into()], &[]).unwrap();
        let failed = solve(m, &mut ws, &start.design, changes, &free, &opts);
        assert!(!failed.report.converged);
        let held: Vec<_> = changes.iter().map(|c| c.param).collect();
        let s =
            nearest_feasible_over_modes(m, &mut ws, &failed.design, &free, &held, &opts, &ModeOptions::default(), 8)
                .expect("a suggestion");
        assert_eq!(s.groups, expect_groups);
        // The suggestion, set on the changed design with the held change, closes (independently).
        let mut d = s.outcome.design.clone();
        for c in changes {
            set(m, &mut d, c.param, &c.value);
        }
        assert!(independent_violation(m, &d) < 1e-9);
        let mut applied = failed.design.clone();
        for (p, v) in &s.moved {
            set(m, &mut applied, *p, v);
        }
        let again = solve(m, &mut ws, &applied, &[], &free, &opts);
        assert!(again.report.converged, "{}", again.report.message);
        // Never larger than the move from the solve's own closest configuration.
        let (single, moved) = nearest_feasible_in(m, &mut ws, &failed.design, &["s"], &held, &opts).unwrap();
        if single.report.converged {
            let size: f64 = moved
                .iter()
                .map(|(p, v)| match (reassembly::params::get(m, &failed.design, *p), v) {
                    (reassembly::params::Value::Vector(a), reassembly::params::Value::Vector(b)) => {
                        (b - a).norm_squared()
                    }
                    _ => 0.0,
                })
                .sum::<f64>()
                .sqrt();
            assert!(s.size <= size + 1e-12, "{} > {size}", s.size);
        } else {
            assert_eq!(expect_groups, "s,p", "attachments alone fail from the solve's closest");
        }
    };
    let m = fourbar();
    check(&m, &[Change::parse(&m, "S23.s_parent", &[0.0, -6.0, 0.0]).unwrap().0], "s");
    let b = Mechanism::from_yaml(include_str!("../../config/bennett.yaml")).unwrap();
    check(&b, &[Change::parse(&b, "R2.s_parent", &[2.5, 0.0, 0.0]).unwrap().0], "s,p");
}

/// Four independent copies of the paper's four-bar: four blocks of 4 modes each, 256 assemblies
/// of the whole mechanism, listed nearest first up to the limit; mode 100 can be solved in
/// (beyond the default listing limit of 64), and the plain iteration's cap stops a search start.
#[test]
fn independent_loops_multiply_their_modes() {
    use reassembly::generate::{Kind, fourbars};
    use reassembly::modes::solve_in_mode;
    use reassembly::{SolveOptions, SolverWorkspace};
    let m = Mechanism::from_file(fourbars(4, Kind::Independent)).unwrap();
    let mut ws = SolverWorkspace::new(&m);
    let start = reassembly::solver::assemble(&m, &mut ws, &SolveOptions::default()).design;
    let out = found(&m, &start, &["q"]).unwrap();
    assert_eq!(out.loops.len(), 4);
    assert!(
        out.loops.iter().all(|l| l.modes.len() == 4),
        "{:?}",
        out.loops.iter().map(|l| l.modes.len()).collect::<Vec<_>>()
    );
    assert_eq!((out.count, out.modes.len()), (256.0, 64));
    assert!(out.modes.windows(2).all(|w| w[0].distance <= w[1].distance + 1e-12));
    assert!(out.modes[0].distance < 1e-9 && out.modes.iter().all(|md| independent_violation(&m, &md.design) < 1e-9));
    let free = free_params(&m, &["q".into()], &[]).unwrap();
    let (o, from) =
        solve_in_mode(&m, &mut ws, &start, 100, &[], &free, &SolveOptions::default(), &ModeOptions::default()).unwrap();
    assert!(o.report.converged && independent_violation(&m, &from) < 1e-9);
    let err = solve_in_mode(&m, &mut ws, &start, 257, &[], &free, &SolveOptions::default(), &ModeOptions::default())
        .unwrap_err();
    assert_eq!(err, reassembly::Error::NoSuchMode { mode: 257, count: 256.0 });
    assert!(err.to_string().contains("the start has 256 assembly mode(s)"), "{err}");
    // No Newton step allowed: only the design itself, which is closed, is a mode of each block.
    let none =
        modes(&m, &mut Workspace::new(&m), &start, &free, &ModeOptions { max_iterations: 0, ..ModeOptions::default() })
            .unwrap();
    assert!(
        none.loops.iter().all(|l| l.modes.len() == 1 && l.converged_starts == 1),
        "{:?}",
        none.loops.iter().map(|l| l.converged_starts).collect::<Vec<_>>()
    );
}

/// The closest configurations of a design with no assembly (link 2 shortened to 6): each is a
/// local minimum of `||Phi||` over the free coordinates (no coordinate moved by a small step
/// either way lowers it), smallest first, and the smallest is no larger than a 10-degree grid
/// over the three coordinates that move the loop finds.
#[test]
fn the_closest_configurations_of_an_impossible_design_are_local_minima_and_the_first_is_the_least() {
    use reassembly::kinematics::residual;
    use reassembly::modes::closest_configurations;
    let m = fourbar();
    let mut ws = Workspace::new(&m);
    let mut ws2 = reassembly::SolverWorkspace::new(&m);
    let mut design = reassembly::solver::assemble(&m, &mut ws2, &Default::default()).design;
    design.joints[m.joint_index("S23").unwrap()].s_parent = Vector3::new(0.0, -6.0, 0.0);
    let free = free_params(&m, &["q".into()], &[]).unwrap();
    let found = closest_configurations(&m, &mut ws, &design, &free, &ModeOptions::default());
    assert!(!found.is_empty());
    assert!(found.windows(2).all(|w| w[0].1 <= w[1].1), "smallest first");
    let mut norm = |d: &Design| {
        residual(&m, d, &mut ws);
        ws.residual.norm()
    };
    for (d, r) in &found {
        assert!((norm(d) - r).abs() < 1e-12);
        for q in [0, 1, 3] {
            for h in [1e-4, -1e-4] {
                let mut moved = d.clone();
                moved.q[q] += h;
                assert!(norm(&moved) >= r - 1e-9, "coordinate {q} step {h} lowers {r}");
            }
        }
    }
    let mut best = f64::INFINITY;
    let mut probe = design.clone();
    let step = 10f64.to_radians();
    for i in 0..36 {
        for j in 0..36 {
            for k in 0..36 {
                (probe.q[0], probe.q[1], probe.q[3]) = (i as f64 * step, j as f64 * step, k as f64 * step);
                best = best.min(norm(&probe));
            }
        }
    }
    assert!(best > 1.0 && found[0].1 <= best + 1e-9, "closest {} vs grid {best}", found[0].1);
}

/// A planar slider-crank: crank about z (held at 0.7 rad), a rod of 2.5 from the crank's tip to
/// a slider on the global x axis (a prismatic joint whose z is global x).
const SLIDER_CRANK: &str = "
name: slider_crank
ground: ground
bodies: [ground, crank, rod, slider]
joints:
  - {name: R1, type: revolute, parent: ground, child: crank, q: [0.7]}
  - {name: R2, type: revolute, parent: crank, child: rod, s_parent: [1, 0, 0], q: [-1.0]}
  - {name: P3, type: prismatic, parent: ground, child: slider, frame_parent: [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], q: [2.0]}
  - {name: S4, type: spherical, parent: rod, child: slider, s_parent: [2.5, 0, 0], cut: true}
";

/// The slider-crank's two assemblies from the closed form (the slider at `x = B_x +- sqrt(2.5^2 -
/// B_y^2)` for the crank's tip `B`), each at the distance from the design written from its
/// values: the rod's angle the short way round, the slider's length as a length (no wrap). The
/// rod's angle is an angle, the slide a length.
#[test]
fn a_slider_crank_has_the_two_assemblies_of_the_closed_form_at_their_distances() {
    let m = Mechanism::from_yaml(SLIDER_CRANK).unwrap();
    let out = found(&m, &m.nominal, &["R2.q", "P3.q"]).unwrap();
    assert_eq!(out.modes.len(), 2);
    let (r2, p3) = (m.joint_index("R2").unwrap(), m.joint_index("P3").unwrap());
    let (a, x) = (m.joints[r2].q_offset, m.joints[p3].q_offset);
    assert!(reassembly::modes::is_angle(&m, a) && !reassembly::modes::is_angle(&m, x));
    let b = Vector3::new(0.7f64.cos(), 0.7f64.sin(), 0.0);
    let along = (2.5f64 * 2.5 - b.y * b.y).sqrt();
    let mut matched = [false; 2];
    for mode in &out.modes {
        assert!(independent_violation(&m, &mode.design) < 1e-9);
        let slide = mode.design.q[x];
        let k = [b.x + along, b.x - along]
            .iter()
            .position(|s| (s - slide).abs() < 1e-9)
            .unwrap_or_else(|| panic!("slider at {slide}"));
        matched[k] = true;
        let rod = wrap((-b.y).atan2(slide - b.x) - 0.7);
        assert!((wrap(mode.design.q[a]) - rod).abs() < 1e-9, "rod at {} against {rod}", mode.design.q[a]);
        let distance = (wrap(rod - m.nominal.q[a]).powi(2) + (slide - m.nominal.q[x]).powi(2)).sqrt();
        assert!((mode.distance - distance).abs() < 1e-9, "distance {} against {distance}", mode.distance);
    }
    assert_eq!(matched, [true, true]);
}

/// Any seed gives a search: 0 and 1 (which a generator of a zero state would turn into the
/// same start again and again) find the paper's four-bar's assemblies as the default seed does
/// (the same count, the same configurations to 1e-9).
#[test]
fn every_seed_finds_the_assemblies() {
    let m = fourbar();
    let free = free_params(&m, &["q".to_string()], &[]).unwrap();
    let found_with = |seed: u64| -> Vec<Vec<f64>> {
        let opts = ModeOptions { seed, ..ModeOptions::default() };
        let out = modes(&m, &mut Workspace::new(&m), &m.nominal, &free, &opts).unwrap();
        let mut q: Vec<Vec<f64>> =
            out.modes.iter().map(|mode| mode.design.q.iter().map(|&v| wrap(v)).collect()).collect();
        q.sort_by(|a, b| {
            a.iter().zip(b).map(|(x, y)| x.total_cmp(y)).find(|o| o.is_ne()).unwrap_or(std::cmp::Ordering::Equal)
        });
        q
    };
    let expected = found_with(ModeOptions::default().seed);
    assert!(expected.len() >= 2, "{expected:?}");
    for seed in [0, 1, 2] {
        let got = found_with(seed);
        assert_eq!(got.len(), expected.len(), "seed {seed}: {got:?}");
        for (g, e) in got.iter().zip(&expected) {
            assert!(g.iter().zip(e).all(|(a, b)| wrap(a - b).abs() < 1e-9), "seed {seed}: {g:?} against {e:?}");
        }
    }
}

/// The paper's four-bar's file with every attachment vector times `scale` (the same mechanism
/// in another unit of length).
fn fourbar_file_scaled(scale: f64) -> reassembly::model::MechanismFile {
    let mut f = fourbar().source.clone();
    for j in &mut f.joints {
        for v in [&mut j.s_parent, &mut j.s_child].into_iter().flatten() {
            v.iter_mut().for_each(|x| *x *= scale);
        }
    }
    f
}

/// A loop that moves is refused with the degrees of freedom besides its idle spins: the paper's
/// four-bar with its rocker on a cylindrical joint instead of a revolute (it also slides along
/// its axis) has five coordinates and three independent equations, two degrees of freedom, one
/// of them the coupler's idle spin. The same in any unit: in units 1e5 times smaller (the
/// rank cut is relative to the largest singular value, which grows with the lengths).
#[test]
fn a_mobile_loop_is_refused_with_its_freedom_besides_idle_spins() {
    for scale in [1.0, 1e5] {
        let mut f = fourbar_file_scaled(scale);
        let r43 = f.joints.iter_mut().find(|j| j.name == "R43").unwrap();
        r43.kind = "cylindrical".into();
        r43.q_deg = None;
        r43.q = Some(vec![3.6336, 0.0]);
        let m = Mechanism::from_file(f).unwrap();
        match found(&m, &m.nominal, &["q"]) {
            Err(ModeError::Mobile { dof, cuts }) => {
                assert_eq!((dof, cuts), (1, vec!["S23".to_string()]), "scale {scale}")
            }
            other => panic!("scale {scale}: {:?}", other.map(|o| o.count)),
        }
    }
}

/// The paper's four-bar in a unit a million times larger (every attachment times 1e-6, the
/// tolerance with them) has the same assemblies at the same angles: the rank cut that tells a
/// closure's freedom is relative to the largest singular value, which shrinks with the lengths
/// (a cut of 1e-9 over it would take every singular value of the loop for a zero).
#[test]
fn the_papers_fourbar_has_its_assemblies_in_any_unit() {
    let m = fourbar();
    let unscaled = found(&m, &m.nominal, &["q"]).unwrap();
    let scale = 1e-6;
    let small = Mechanism::from_file(fourbar_file_scaled(scale)).unwrap();
    let free = free_params(&small, &["q".to_string()], &[]).unwrap();
    let opts = ModeOptions { tolerance: 1e-10 * scale, ..ModeOptions::default() };
    let out = modes(&small, &mut Workspace::new(&small), &small.nominal, &free, &opts).unwrap();
    assert_eq!((out.count, out.loops[0].idle.clone()), (unscaled.count, unscaled.loops[0].idle.clone()));
    for (a, b) in out.modes.iter().zip(&unscaled.modes) {
        assert!(
            a.design.q.iter().zip(&b.design.q).all(|(x, y)| wrap(x - y).abs() < 1e-6),
            "{:?} against {:?}",
            a.design.q,
            b.design.q
        );
    }
}

/// The closest configurations of the impossible design above in lengths near 1e153 (every
/// attachment times 2e153): there `J^T J` overflows, so its Cholesky factor fails, and the
/// descent takes that for a refused step: it ends, with configurations no farther from closing
/// than the design, each residual that of its configuration evaluated afresh.
#[test]
fn the_closest_configurations_end_where_the_normal_equations_overflow() {
    use reassembly::kinematics::residual;
    use reassembly::modes::closest_configurations;
    let scale = 2e153;
    let m = Mechanism::from_file(fourbar_file_scaled(scale)).unwrap();
    let mut design = m.nominal.clone();
    design.joints[m.joint_index("S23").unwrap()].s_parent = Vector3::new(0.0, -6.0 * scale, 0.0);
    let free = free_params(&m, &["q".into()], &[]).unwrap();
    let mut ws = Workspace::new(&m);
    let mut norm = |d: &Design| {
        residual(&m, d, &mut ws);
        ws.residual.norm()
    };
    let start = norm(&design);
    let mut at = Workspace::new(&m);
    residual(&m, &design, &mut at);
    reassembly::kinematics::jacobian(&m, &mut at, &reassembly::params::unknowns(&m, &free));
    let j = &at.jacobian;
    assert!(
        start.is_finite() && !(j.transpose() * j).iter().all(|v| v.is_finite()),
        "J^T J overflows, the residual does not"
    );
    let found = closest_configurations(
        &m,
        &mut Workspace::new(&m),
        &design,
        &free,
        &ModeOptions { starts: 4, ..ModeOptions::default() },
    );
    assert!(!found.is_empty());
    for (d, r) in &found {
        assert!(*r <= start && norm(d) == *r, "{r:e} from {start:e}");
    }
}

/// The four-bar with S23's parent attachment at (0, -7, 0) cannot close and has two local
/// minima of `||Phi||` over its coordinates (0.57 and 3.76, each a minimum by steps of 1e-4
/// in every coordinate that moves the loop): starts scattered over the coordinates find both;
/// the first start is the design itself.
#[test]
fn the_closest_configurations_come_from_scattered_starts() {
    use reassembly::kinematics::residual;
    use reassembly::modes::closest_configurations;
    let m = fourbar();
    let mut design = m.nominal.clone();
    design.joints[m.joint_index("S23").unwrap()].s_parent = Vector3::new(0.0, -7.0, 0.0);
    let free = free_params(&m, &["q".into()], &[]).unwrap();
    let mut ws = Workspace::new(&m);
    let found = closest_configurations(&m, &mut ws, &design, &free, &ModeOptions::default());
    let mut norm = |d: &Design| {
        residual(&m, d, &mut ws);
        ws.residual.norm()
    };
    let residuals: Vec<f64> = found.iter().map(|f| f.1).collect();
    assert!(
        residuals.len() == 2 && (residuals[0] - 0.571).abs() < 1e-3 && (residuals[1] - 3.760).abs() < 1e-3,
        "{residuals:?}"
    );
    for (d, r) in &found {
        for q in [0, 1, 3] {
            for h in [1e-4, -1e-4] {
                let mut moved = d.clone();
                moved.q[q] += h;
                assert!(norm(&moved) >= r - 1e-9, "coordinate {q} step {h} lowers {r}");
            }
        }
    }
    // One start is the design itself: from the lower minimum, the descent stays there.
    let alone =
        closest_configurations(&m, &mut ws, &found[0].0, &free, &ModeOptions { starts: 1, ..ModeOptions::default() });
    assert!(alone.len() == 1 && (alone[0].1 - residuals[0]).abs() < 1e-12, "{} from {}", alone[0].1, residuals[0]);
}

/// The suggestion is the least move over every candidate configuration, which the test lists
/// as the search does (the solve's closest and its closest configurations) and measures itself:
/// the root of the summed squared moves of the attachment vectors and squared angles
/// (`acos((tr(A^T B) - 1) / 2)`) of the frames. The four-bar with S23's parent attachment at
/// (3, 6, 0), attachments alone: the solve ends near the minimum whose move is the larger (2.07
/// against 0.31); the lengthened Bennett linkage, attachments and frames.
#[test]
fn the_nearest_feasible_design_is_the_least_move_over_the_closest_configurations() {
    use reassembly::modes::nearest_feasible_in;
    use reassembly::modes::{closest_configurations, nearest_feasible_over_modes};
    use reassembly::params::{Change, Value, get};
    use reassembly::solver::{assemble, solve};
    use reassembly::{SolveOptions, SolverWorkspace};
    let opts = SolveOptions::default();
    let b = Mechanism::from_yaml(include_str!("../../config/bennett.yaml")).unwrap();
    let m = fourbar();
    let cases = [(&m, "S23.s_parent", [3.0, 6.0, 0.0], "s"), (&b, "R2.s_parent", [2.5, 0.0, 0.0], "s,p")];
    for (m, name, value, groups) in cases {
        let mut ws = SolverWorkspace::new(m);
        let start = assemble(m, &mut ws, &opts).design;
        let free = free_params(m, &["q".into()], &[]).unwrap();
        let change = Change::parse(m, name, &value).unwrap().0;
        let failed = solve(m, &mut ws, &start, std::slice::from_ref(&change), &free, &opts);
        assert!(!failed.report.converged);
        let held = [change.param];
        let s =
            nearest_feasible_over_modes(m, &mut ws, &failed.design, &free, &held, &opts, &ModeOptions::default(), 8)
                .expect("a suggestion");
        assert_eq!(s.groups, groups);
        let mut candidates = vec![failed.design.clone()];
        candidates.extend(
            closest_configurations(m, &mut Workspace::new(m), &failed.design, &free, &ModeOptions::default())
                .into_iter()
                .take(8)
                .map(|c| c.0),
        );
        let group_list: Vec<&str> = groups.split(',').collect();
        let mut sizes = Vec::new();
        for c in &candidates {
            let Ok((outcome, moved)) = nearest_feasible_in(m, &mut ws, c, &group_list, &held, &opts) else { continue };
            if !outcome.report.converged {
                continue;
            }
            let squares: f64 = moved
                .iter()
                .map(|(p, v)| match (get(m, &failed.design, *p), v) {
                    (Value::Vector(a), Value::Vector(b)) => (0..3).map(|k| (b[k] - a[k]).powi(2)).sum::<f64>(),
                    (Value::Frame(a), Value::Frame(b)) => {
                        (((a.transpose() * b).trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos().powi(2)
                    }
                    _ => 0.0,
                })
                .sum();
            sizes.push(squares.sqrt());
        }
        let least = sizes.iter().copied().fold(f64::INFINITY, f64::min);
        if groups == "s" {
            // The solve's own end is not where the least move starts from.
            assert!(sizes[0] - least > 1e-3, "{name}: {sizes:?}");
        }
        assert!((s.size - least).abs() < 1e-9, "{name}: {} is not the least of {sizes:?}", s.size);
    }
}

/// `design_changes` lists exactly the attachment vectors and joint frames two designs differ in,
/// with the second design's values, in joint order: not the coordinates.
#[test]
fn design_changes_are_the_attachments_and_frames_that_differ() {
    use reassembly::modes::design_changes;
    use reassembly::params::{Field, Param, Value};
    let m = fourbar();
    let from = m.nominal.clone();
    let mut to = from.clone();
    let (u12, s23) = (m.joint_index("U12").unwrap(), m.joint_index("S23").unwrap());
    to.q[0] += 1.0;
    to.joints[s23].s_parent = Vector3::new(0.0, -10.0, 0.0);
    let turned = reassembly::rotation::exp(&Vector3::new(0.1, 0.0, 0.0)) * from.joints[u12].frame_child;
    to.joints[u12].frame_child = turned;
    let changes: Vec<(Param, Value)> = design_changes(&m, &from, &to).into_iter().map(|c| (c.param, c.value)).collect();
    let expected = vec![
        (Param { joint: u12, field: Field::FrameChild }, Value::Frame(turned)),
        (Param { joint: s23, field: Field::SParent }, Value::Vector(Vector3::new(0.0, -10.0, 0.0))),
    ];
    assert_eq!(changes, expected);
    assert!(design_changes(&m, &from, &from).is_empty());
}
