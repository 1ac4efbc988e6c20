//! `reassembly render`: the SVG's joint circles are orthographic projections, at one common
//! scale, of the joint points computed independently (4x4 transforms), in every view and for
//! both designs; a design that does not assemble shows its open cut joint.

use std::collections::HashMap;
use std::process::Command;

use reassembly::solver::{assemble, solve, SolveOptions};
use reassembly::SolverWorkspace;

use super::common::{fourbar, independent_joint_points};

/// (view, layer, joint, side) -> (cx, cy), read back from the SVG.
fn circles(svg: &str) -> HashMap<(String, String, String, String), (f64, f64)> {
    let attr = |line: &str, name: &str| -> Option<String> {
        let start = line.find(&format!(" {name}=\""))? + name.len() + 3;
        Some(line[start..start + line[start..].find('"')?].to_string())
    };
    let mut out = HashMap::new();
    let (mut view, mut layer) = (String::new(), String::new());
    for line in svg.lines() {
        if line.starts_with("<g ") {
            view = attr(line, "data-view").unwrap();
            layer = attr(line, "data-layer").unwrap();
        } else if line.starts_with("<circle") {
            let num = |n| attr(line, n).unwrap().parse::<f64>().unwrap();
            let key = (view.clone(), layer.clone(), attr(line, "data-joint").unwrap(), attr(line, "data-side").unwrap());
            out.insert(key, (num("cx"), num("cy")));
        }
    }
    out
}

fn render(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_reassembly")).arg("render").args(args).output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stdout).into(), String::from_utf8_lossy(&out.stderr).into())
}

#[test]
fn render_projects_the_joints_of_both_designs_in_three_views() {
    let (code, svg, _) = render(&["--set", "S23.s_parent=0,-10,0"]);
    assert_eq!(code, 0);
    assert!(svg.starts_with("<svg") && svg.ends_with("</svg>\n"));
    let c = circles(&svg);
    // The designs, independently: as assembled, and after the Table 2 change.
    let m = fourbar();
    let opts = SolveOptions::default();
    let mut ws = SolverWorkspace::new(&m);
    let before = assemble(&m, &mut ws, &opts).design;
    let r = reassembly::params::Request::parse(&m, &[("S23.s_parent".into(), vec![0.0, -10.0, 0.0])], &["q".into()]).unwrap();
    let after = solve(&m, &mut ws, &before, &r.changes, &r.free, &opts).design;
    let layers = [("spatial_fourbar as assembled", &before), ("after S23.s_parent=0,-10,0", &after)];
    let names = ["R41", "U12", "R43", "S23"];
    assert_eq!(c.len(), 3 * 2 * names.len(), "one circle a joint, view and design (all joints closed)");
    // The scale from one pair, then every pair in every view and layer must agree with it.
    let views = [("front", 0, 2), ("side", 1, 2), ("top", 0, 1)];
    let mut scale = None;
    for (label, design) in layers {
        let pts = independent_joint_points(&m, design);
        for (view, a, b) in views {
            let at = |j: usize| c[&(view.to_string(), label.to_string(), names[j].to_string(), "parent".to_string())];
            for i in 0..names.len() {
                for j in 0..names.len() {
                    let (pi, pj) = (at(i), at(j));
                    let (dx, dy) = (pts[i][a] - pts[j][a], pts[i][b] - pts[j][b]);
                    if scale.is_none() && dx.abs() > 1.0 {
                        scale = Some((pi.0 - pj.0) / dx);
                    }
                    let s = scale.unwrap_or(0.0);
                    if scale.is_some() {
                        assert!(s > 0.0);
                        assert!((pi.0 - pj.0 - s * dx).abs() < 0.02, "{view} {label} {i}-{j}: x");
                        assert!((pi.1 - pj.1 + s * dy).abs() < 0.02, "{view} {label} {i}-{j}: y (up is -y in SVG)");
                    }
                }
            }
        }
    }
    assert!(scale.is_some());
}

#[test]
fn render_shows_an_open_cut_joint_and_refuses_bad_input() {
    let dir = std::env::temp_dir().join(format!("reassembly-render-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("impossible.svg");
    let (code, _, err) = render(&["--set", "S23.s_parent=0,-6,0", "-o", file.to_str().unwrap()]);
    assert_eq!(code, 1, "not assembled: exit 1, picture written");
    assert!(err.contains("not assembled"), "{err}");
    let c = circles(&std::fs::read_to_string(&file).unwrap());
    let open: Vec<_> = c.keys().filter(|k| k.3 == "child").collect();
    assert_eq!(open.len(), 3, "S23's child end, in the three views of the 'after' design: {open:?}");
    assert!(open.iter().all(|k| k.2 == "S23" && k.1.contains("NOT assembled")));

    let bad = dir.join("bad.svg");
    let (code, out, err) = render(&["--set", "X99.q=1", "-o", bad.to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(out.is_empty() && !bad.exists());
    let errors: Vec<&str> = err.lines().filter(|l| !l.starts_with("[WARN")).collect();
    assert!(errors.len() == 1 && errors[0].starts_with("error:") && errors[0].contains("X99"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}
