//! Unit tests of the mode search's pieces.

use super::*;

fn fourbar() -> Mechanism {
    Mechanism::from_yaml(crate::SPATIAL_FOURBAR_YAML).expect("the four-bar")
}

/// A slider-crank: a prismatic and a revolute coordinate in one loop (closed or not does
/// not matter to the starts).
fn slider() -> Mechanism {
    Mechanism::from_yaml(
        "name: slider\nground: ground\nbodies: [ground, a, b]\njoints:\n\
         - {name: P1, type: prismatic, parent: ground, child: a, q: [0.75]}\n\
         - {name: R2, type: revolute, parent: a, child: b, s_parent: [1, 0, 0], q: [0.5]}\n\
         - {name: S3, type: spherical, parent: b, child: ground, s_parent: [0, 2, 0], s_child: [1, 1, 0], cut: true}\n",
    )
    .expect("the slider-crank")
}

fn block(m: &Mechanism) -> Block<'_> {
    Block::of_loops(m, &[0], params::unknowns(m, &params::group(m, "q").expect("q")))
}

/// Angles wrap into (-pi, pi]: pi stays, -pi becomes pi.
#[test]
fn angles_wrap_into_the_half_open_circle() {
    assert_eq!(wrap(PI), PI);
    assert_eq!(wrap(-PI), PI);
    assert_eq!(wrap(0.5), 0.5);
    assert!((wrap(-0.25) + 0.25).abs() < 1e-15);
    assert!((wrap(3.0 * PI + 0.25) - (0.25 - PI)).abs() < 1e-12);
}

/// The scale of a search: the sum of the attachment vectors' lengths (the four-bar's from
/// its file: 2, |(-4, -8.5, 0)|, 12.2 and 7.4), at least 1.
#[test]
fn the_extent_is_the_sum_of_the_attachments() {
    let m = fourbar();
    let expected = 2.0 + 88.25_f64.sqrt() + 12.2 + 7.4;
    assert!((extent(&m.nominal) - expected).abs() < 1e-12, "{} against {expected}", extent(&m.nominal));
    let mut small = m.nominal.clone();
    for j in &mut small.joints {
        j.s_parent *= 1e-3;
        j.s_child *= 1e-3;
    }
    assert_eq!(extent(&small), 1.0);
}

/// Starts: each angle `pi (2 u - 1)` over the circle, each length `d + e (2 u - 1)` within
/// the extent `e` of the design's `d`, with the generator's `u` in coordinate order; over
/// 2000 starts both fill their ranges.
#[test]
fn starts_cover_the_circle_and_the_extent() {
    let m = slider();
    let b = block(&m);
    assert_eq!(b.coordinates, [0, 1]);
    let (d, e) = (m.nominal.q[0], 3.0);
    let mut x = m.nominal.clone();
    let (mut random, mut reference) = (Uniform(1), Uniform(1));
    let (mut angles, mut lengths) = ((f64::INFINITY, f64::NEG_INFINITY), (f64::INFINITY, f64::NEG_INFINITY));
    for start in 0..2000 {
        b.scatter(&mut x, &m.nominal, e, &mut random);
        if start == 0 {
            assert_eq!(x.q[0], d + e * (2.0 * reference.next() - 1.0));
            assert_eq!(x.q[1], PI * (2.0 * reference.next() - 1.0));
        }
        assert!((-PI..PI).contains(&x.q[1]) && (d - e..d + e).contains(&x.q[0]), "{:?}", x.q);
        angles = (angles.0.min(x.q[1]), angles.1.max(x.q[1]));
        lengths = (lengths.0.min(x.q[0]), lengths.1.max(x.q[0]));
    }
    assert!(angles.0 < 0.99 * -PI && angles.1 > 0.99 * PI, "{angles:?}");
    assert!(lengths.0 < d - 0.99 * e && lengths.1 > d + 0.99 * e, "{lengths:?}");
}

/// A closure's signature: for each joint of the loop (in index order), its two global
/// origins over the extent, then the global axes of its coordinates if it is a tree joint
/// other than a sphere: the four-bar's four joints, 24 origin entries and the axes of R41,
/// U12 (two) and R43.
#[test]
fn the_signature_is_the_origins_over_the_extent_and_the_axes() {
    let m = fourbar();
    let b = block(&m);
    let mut ws = Workspace::new(&m);
    residual(&m, &m.nominal, &mut ws);
    let e = 10.0;
    let got = b.identity(&ws, e);
    let mut expected = Vec::new();
    for name in ["R41", "U12", "R43", "S23"] {
        let j = m.joint_index(name).expect("a joint");
        expected.extend(ws.origin_parent[j].iter().chain(ws.origin_child[j].iter()).map(|x| x / e));
        if name != "S23" {
            let at = m.joints[j].q_offset;
            for q in at..at + m.joints[j].nq() {
                expected.extend(ws.axes[q].iter());
            }
        }
    }
    assert_eq!(b.joints.len(), 4);
    assert_eq!(got.len(), 36);
    assert_eq!(got, expected);
}

/// The starts' generator is Vigna's xorshift64* mapped to [0, 1) by its top 53 bits: its
/// first numbers from seed 1, against an independent implementation of the reference
/// algorithm (Python integers), to the bit. The same seed gives the same search.
#[test]
fn the_starts_come_from_xorshift64_star() {
    let mut random = Uniform(1);
    let first: Vec<f64> = (0..4).map(|_| random.next()).collect();
    assert_eq!(first, [0.28083505005035947, 0.6711372530266764, 0.7258461452833668, 0.303529299965799]);
}
