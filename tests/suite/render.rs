//! `reassembly render`: the SVG's joint circles are orthographic projections, at one common
//! scale, of the joint points computed independently (4x4 transforms), in every view and for
//! both designs; a design that does not assemble shows its open cut joint.

use std::collections::HashMap;
use std::process::Command;

use reassembly::SolverWorkspace;
use reassembly::solver::{SolveOptions, assemble, solve};

use super::common::{Scratch, fourbar, independent_joint_points};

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
            let key =
                (view.clone(), layer.clone(), attr(line, "data-joint").unwrap(), attr(line, "data-side").unwrap());
            out.insert(key, (num("cx"), num("cy")));
        }
    }
    out
}

/// Every view of every row is centred in its own panel: the joint circles of a view, taken
/// relative to the centre of their row's panel for that view (the `#ccc` frames, three a row in
/// the order of the views), have a bounding box centred on zero, common to all rows, and lie
/// inside the panel.
fn assert_centred_in_panels(svg: &str, rows: usize) {
    let attr = |line: &str, name: &str| -> f64 {
        let start = line.find(&format!(" {name}=\"")).unwrap() + name.len() + 3;
        line[start..start + line[start..].find('"').unwrap()].parse().unwrap()
    };
    let panels: Vec<(f64, f64, f64, f64)> = svg
        .lines()
        .filter(|l| l.starts_with("<rect x=") && l.contains("#ccc"))
        .map(|l| (attr(l, "x"), attr(l, "y"), attr(l, "width"), attr(l, "height")))
        .collect();
    assert_eq!(panels.len(), 3 * rows);
    let height = attr(svg.lines().next().unwrap(), "height");
    // Below the title (its baseline at y = 18), rows one under the other with room for the
    // views' captions between them (and below the last) and no more.
    let title = svg.lines().find(|l| l.starts_with("<text") && l.contains("font-size=\"14\"")).expect("a title");
    assert!(panels[0].1 > attr(title, "y") && panels[0].1 < 60.0, "{:?}", panels[0]);
    let width = attr(svg.lines().next().unwrap(), "width");
    let right = panels.iter().map(|p| p.0 + p.2).fold(0.0, f64::max);
    assert!(width >= right && width <= right + 10.0, "the page as wide as its views: {width} {right}");
    let last = panels.last().unwrap();
    assert!(height >= last.1 + last.3 + 20.0 && height <= last.1 + last.3 + 40.0, "{height} {last:?}");
    for (a, b) in panels.iter().zip(panels.iter().skip(3)) {
        let gap = b.1 - (a.1 + a.3);
        assert!((20.0..=40.0).contains(&gap), "row below row, a caption between: {gap}");
    }
    let (mut row, mut view) = (0usize, 0usize);
    let mut boxes = [[f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY]; 3];
    for line in svg.lines() {
        if line.starts_with("<g ") {
            row = attr(line, "data-row") as usize;
            view = ["front", "side", "top"].iter().position(|v| line.contains(&format!("data-view=\"{v}\""))).unwrap();
        } else if line.starts_with("<circle") {
            let p = panels[3 * row + view];
            let (x, y) = (attr(line, "cx"), attr(line, "cy"));
            assert!(x > p.0 && x < p.0 + p.2 && y > p.1 && y < p.1 + p.3, "circle ({x}, {y}) outside its panel {p:?}");
            let (dx, dy) = (x - (p.0 + p.2 / 2.0), y - (p.1 + p.3 / 2.0));
            let b = &mut boxes[view];
            *b = [b[0].min(dx), b[1].max(dx), b[2].min(dy), b[3].max(dy)];
        }
    }
    for b in boxes {
        assert!((b[0] + b[1]).abs() < 0.02 && (b[2] + b[3]).abs() < 0.02, "the drawing centred in its panels: {b:?}");
    }
}

fn render(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_reassembly")).arg("render").args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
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
    let r = reassembly::params::Request::parse(&m, &[("S23.s_parent".into(), vec![0.0, -10.0, 0.0])], &["q".into()])
        .unwrap();
    let after = solve(&m, &mut ws, &before, &r.changes, &r.free, &opts).design;
    let layers = [("spatial_fourbar as assembled", &before), ("after S23.s_parent=0,-10,0", &after)];
    assert_eq!(c.len(), 3 * 2 * NAMES.len(), "one circle a joint, view and design (all joints closed)");
    let mut scale = None;
    for (label, design) in layers {
        assert_projected(&c, &m, label, design, &mut scale);
    }
    assert!(scale.is_some());
    assert_centred_in_panels(&svg, 1);
    // Joint names once a view, beside the "after" design's circles.
    let names: Vec<&str> = svg.lines().filter(|l| l.starts_with("<text") && l.contains("fill=\"#333\"")).collect();
    assert_eq!(names.len(), 3 * NAMES.len(), "{names:?}");
    for view in ["front", "side", "top"] {
        for joint in NAMES {
            let (x, y) = c[&(
                view.to_string(),
                "after S23.s_parent=0,-10,0".to_string(),
                joint.to_string(),
                "parent".to_string(),
            )];
            let label = format!(r##"<text x="{:.2}" y="{:.2}" fill="#333">{joint}</text>"##, x + 6.0, y - 6.0);
            assert!(names.iter().any(|l| (**l).eq(&label)), "{label} in {names:?}");
        }
    }
}

const NAMES: [&str; 4] = ["R41", "U12", "R43", "S23"];

/// Every pair of the four-bar's joint circles of layer `label`, in every view, is the
/// orthographic projection of the pair of joint points of `design` (computed independently) at
/// one scale: the first that can be measured, kept in `scale` for the next layers.
fn assert_projected(
    c: &HashMap<(String, String, String, String), (f64, f64)>,
    m: &reassembly::Mechanism,
    label: &str,
    design: &reassembly::Design,
    scale: &mut Option<f64>,
) {
    let pts = independent_joint_points(m, design);
    let views = [("front", 0, 2), ("side", 1, 2), ("top", 0, 1)];
    for (view, a, b) in views {
        let at = |j: usize| c[&(view.to_string(), label.to_string(), NAMES[j].to_string(), "parent".to_string())];
        for i in 0..NAMES.len() {
            for j in 0..NAMES.len() {
                let (pi, pj) = (at(i), at(j));
                let (dx, dy) = (pts[i][a] - pts[j][a], pts[i][b] - pts[j][b]);
                if scale.is_none() && dx.abs() > 1.0 {
                    *scale = Some((pi.0 - pj.0) / dx);
                }
                if let Some(s) = *scale {
                    assert!(s > 0.0);
                    assert!((pi.0 - pj.0 - s * dx).abs() < 0.02, "{view} {label} {i}-{j}: x");
                    assert!((pi.1 - pj.1 + s * dy).abs() < 0.02, "{view} {label} {i}-{j}: y (up is -y in SVG)");
                }
            }
        }
    }
}

/// `render --modes`: a row of three views for each of the paper's four assemblies (the count
/// that tests/suite/modes.rs checks by brute force), each row the projection of that mode's
/// joint points at the scale common to all rows, the rows one under the other.
#[test]
fn render_draws_every_assembly_mode_in_a_row_of_its_own() {
    let (code, svg, err) = render(&["--modes"]);
    assert_eq!(code, 0, "{err}");
    let c = circles(&svg);
    let m = fourbar();
    let mut ws = SolverWorkspace::new(&m);
    let start = assemble(&m, &mut ws, &SolveOptions::default()).design;
    let q: Vec<reassembly::params::Param> = reassembly::params::Request::parse(&m, &[], &["q".into()]).unwrap().free;
    let found = reassembly::modes::modes(&m, &mut ws.kinematics, &start, &q, &Default::default()).unwrap();
    assert_eq!(found.modes.len(), 4);
    assert_eq!(c.len(), 4 * 3 * NAMES.len(), "one circle a joint, view and mode (every mode closed)");
    let mut scale = None;
    let mut tops = Vec::new();
    for (k, mode) in found.modes.iter().enumerate() {
        let label = format!("mode {}: distance {:.4}, ||Phi|| = {:.2e}", k + 1, mode.distance, mode.residual_norm);
        assert_projected(&c, &m, &label, &mode.design, &mut scale);
        // The row's place: the ground joint R41 does not move between modes, so its circle moves
        // down by one row's height from a mode to the next, and not across.
        tops.push(c[&("front".to_string(), label, "R41".to_string(), "parent".to_string())]);
        let row = format!(r#"data-row="{k}""#);
        assert_eq!(
            svg.lines().filter(|l| l.starts_with("<g ") && l.contains(&row)).count(),
            3,
            "three views in row {k}"
        );
    }
    assert_centred_in_panels(&svg, 4);
    let step = tops[1].1 - tops[0].1;
    assert!(step > 320.0, "rows below each other, not overlapping: {step}");
    for w in tops.windows(2) {
        assert!((w[1].0 - w[0].0).abs() < 0.01 && (w[1].1 - w[0].1 - step).abs() < 0.01, "{tops:?}");
    }
}

#[test]
fn render_shows_an_open_cut_joint_and_refuses_bad_input() {
    let dir = Scratch::new();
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
    // No mode to draw: one line, no picture.
    let (code, out, err) = render(&["--modes", "--set", "S23.s_parent=0,-6,0", "-o", bad.to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(out.is_empty() && !bad.exists());
    let errors: Vec<&str> = err.lines().filter(|l| !l.starts_with("[WARN")).collect();
    assert!(errors.len() == 1 && errors[0].starts_with("error: no assembly") && errors[0].contains("S23"), "{err}");
}
