//! Pictures of a mechanism for people: three orthographic views (front, side, top, like the
//! paper's Fig. 4) of one or more designs drawn over each other, as an SVG. Links are drawn as
//! lines between the joint points on each body, joints as circles; the first design is drawn
//! grey and dashed (before), the others in colour (after). Several such rows of views, one under
//! the other at one common scale, show designs side by side (the assembly modes of a design).
//!
//! Written out rather than through an SVG crate: a handful of elements, and their attributes
//! (`data-joint`, `data-view`, `data-layer`) are what the tests read back.

use std::fmt::Write;

use nalgebra::Vector3;

use crate::kinematics::{Workspace, residual};
use crate::model::{Design, Mechanism};

/// One design's geometry in global coordinates.
#[derive(Clone, Debug)]
pub struct Layer {
    /// The caption of the layer.
    pub label: String,
    /// Per body, the points of the joints on it (polylines).
    pub links: Vec<Vec<Vector3<f64>>>,
    /// Per joint, its name and the joint origin on each side (equal when the joint is closed).
    pub joints: Vec<(String, Vector3<f64>, Vector3<f64>)>,
}

impl Layer {
    /// Each link's outline: its joint points in order, closed back to the first when there are
    /// more than two (links of fewer than two points have none). Drawn as a polyline here and
    /// as line segments in the node's markers.
    pub fn outlines(&self) -> impl Iterator<Item = Vec<&Vector3<f64>>> + '_ {
        self.links
            .iter()
            .filter(|l| l.len() >= 2)
            .map(|l| l.iter().chain(if l.len() > 2 { l.first() } else { None }).collect())
    }

    /// The corners of the box around every joint point (both ends), `None` without joints.
    pub fn bounds(&self) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let mut points = self.joints.iter().flat_map(|(_, a, b)| [a, b]);
        let first = *points.next()?;
        Some(points.fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p))))
    }
}

/// The views: name and the two global axes shown (horizontal, vertical).
pub const VIEWS: [(&str, usize, usize); 3] = [("front", 0, 2), ("side", 1, 2), ("top", 0, 1)];
const AXES: [&str; 3] = ["x", "y", "z"];

/// The geometry of `design`.
pub fn layer(model: &Mechanism, ws: &mut Workspace, design: &Design, label: &str) -> Layer {
    residual(model, design, ws);
    let mut links = vec![Vec::new(); model.bodies.len()];
    for (k, j) in model.joints.iter().enumerate() {
        links[j.parent].push(ws.origin_parent[k]);
        links[j.child].push(ws.origin_child[k]);
    }
    let joints = model
        .joints
        .iter()
        .enumerate()
        .map(|(k, j)| (j.name.clone(), ws.origin_parent[k], ws.origin_child[k]))
        .collect();
    Layer { label: label.to_string(), links, joints }
}

/// Size of one view's square panel, and the margin around the drawing in it, in pixels.
pub const PANEL: f64 = 320.0;
const MARGIN: f64 = 30.0;
const TOP: f64 = 40.0;

/// Where a global point lands in a view: the scale is common to all views and layers (so that
/// lengths compare), each view centred on the drawing's bounding box.
pub struct Projection {
    /// Pixels per unit of length.
    pub scale: f64,
    mid: Vector3<f64>,
}

impl Projection {
    /// The projection that fits every layer in its panel.
    pub fn fit<'a>(layers: impl IntoIterator<Item = &'a Layer>) -> Projection {
        let Some((lo, hi)) =
            layers.into_iter().filter_map(Layer::bounds).reduce(|(lo, hi), (l, h)| (lo.inf(&l), hi.sup(&h)))
        else {
            return Projection { scale: 1.0, mid: Vector3::zeros() };
        };
        let extent = (hi - lo).max().max(1e-9);
        Projection { scale: (PANEL - 2.0 * MARGIN) / extent, mid: (lo + hi) / 2.0 }
    }

    /// Pixel coordinates of `p` in view `v` of row `row` (SVG's y grows downwards).
    pub fn at(&self, row: usize, v: usize, p: &Vector3<f64>) -> (f64, f64) {
        let (_, a, b) = VIEWS[v];
        let x0 = v as f64 * PANEL + PANEL / 2.0;
        let y0 = row_top(row) + PANEL / 2.0;
        (x0 + self.scale * (p[a] - self.mid[a]), y0 - self.scale * (p[b] - self.mid[b]))
    }
}

/// The top of row `row`'s panels: each row has its views and their captions below them.
fn row_top(row: usize) -> f64 {
    TOP + row as f64 * (PANEL + ROW_GAP)
}

/// Height of a row's captions below its panels.
const ROW_GAP: f64 = 30.0;

/// The SVG of `layers` in the three views.
pub fn svg(title: &str, layers: &[Layer]) -> String {
    svg_rows(title, &[layers])
}

/// The SVG of several rows of the three views, one under the other at one common scale, each
/// row's layers drawn over each other.
pub fn svg_rows(title: &str, rows: &[&[Layer]]) -> String {
    let pr = Projection::fit(rows.iter().flat_map(|r| r.iter()));
    let (w, h) = (3.0 * PANEL, row_top(rows.len()));
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="11">"#
    );
    let _ = writeln!(s, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
    let _ = writeln!(s, r#"<text x="{}" y="18" text-anchor="middle" font-size="14">{}</text>"#, w / 2.0, escape(title));
    for (row, layers) in rows.iter().enumerate() {
        draw_row(&mut s, &pr, row, layers);
    }
    s.push_str("</svg>\n");
    s
}

/// One row: its three panels, each with every layer, and the layers' labels.
fn draw_row(s: &mut String, pr: &Projection, row: usize, layers: &[Layer]) {
    let top = row_top(row);
    for (v, (name, a, b)) in VIEWS.iter().enumerate() {
        let x0 = v as f64 * PANEL;
        let _ = writeln!(
            s,
            r##"<rect x="{}" y="{top}" width="{}" height="{PANEL}" fill="none" stroke="#ccc"/>"##,
            x0 + 2.0,
            PANEL - 4.0
        );
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{name} view: {} to the right, {} up</text>"#,
            x0 + PANEL / 2.0,
            top + PANEL + 18.0,
            AXES[*a],
            AXES[*b]
        );
        for (i, layer) in layers.iter().enumerate() {
            let colour = colour(i, layers.len());
            let dash = if before(i, layers.len()) { r#" stroke-dasharray="5 3""# } else { "" };
            let _ = writeln!(s, r#"<g data-view="{name}" data-layer="{}" data-row="{row}">"#, escape(&layer.label));
            for outline in layer.outlines() {
                let pts: Vec<String> = outline
                    .into_iter()
                    .map(|p| {
                        let (x, y) = pr.at(row, v, p);
                        format!("{x:.2},{y:.2}")
                    })
                    .collect();
                let _ = writeln!(
                    s,
                    r#"<polyline points="{}" fill="none" stroke="{colour}" stroke-width="2"{dash}/>"#,
                    pts.join(" ")
                );
            }
            for (joint, p, q) in &layer.joints {
                for (side, point) in [("parent", p), ("child", q)] {
                    if side == "child" && (p - q).norm() * pr.scale < 0.5 {
                        continue; // closed: one circle
                    }
                    let (x, y) = pr.at(row, v, point);
                    let _ = writeln!(
                        s,
                        r#"<circle cx="{x:.2}" cy="{y:.2}" r="4" fill="white" stroke="{colour}" stroke-width="1.5" data-joint="{}" data-side="{side}"/>"#,
                        escape(joint)
                    );
                }
                if i + 1 == layers.len() {
                    let (x, y) = pr.at(row, v, p);
                    let _ = writeln!(
                        s,
                        r##"<text x="{:.2}" y="{:.2}" fill="#333">{}</text>"##,
                        x + 6.0,
                        y - 6.0,
                        escape(joint)
                    );
                }
            }
            let _ = writeln!(s, "</g>");
        }
    }
    for (i, layer) in layers.iter().enumerate() {
        let colour = colour(i, layers.len());
        let _ = writeln!(
            s,
            r#"<text x="12" y="{}" fill="{colour}">{}</text>"#,
            top + 16.0 + 14.0 * i as f64,
            escape(&layer.label)
        );
    }
}

const PALETTE: [&str; 4] = ["#c0392b", "#c0392b", "#2471a3", "#1e8449"];

/// Whether layer `i` of `n` is the "before" one (grey, dashed): the first, when there are more.
fn before(i: usize, n: usize) -> bool {
    i == 0 && n > 1
}

fn colour(i: usize, n: usize) -> &'static str {
    if before(i, n) { "#999" } else { PALETTE[i % PALETTE.len()] }
}

fn escape(t: &str) -> String {
    t.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}
