//! A refused request is a variant of `reassembly::Error` that carries what is wrong (the
//! parameter, the count expected and given, the rotation's defect, the limit), and its text is
//! one line: what the command line prints after `error:` and the node puts in its message.

use reassembly::Error;
use reassembly::params::{Change, MAX_CHANGES, Request};
use reassembly::rotation::RotationError;
use reassembly::solver::{OptionError, SolveOptions};

use super::common::fourbar;

fn change(parameter: &str, values: &[f64]) -> Error {
    Change::parse(&fourbar(), parameter, values).expect_err(parameter)
}

fn one_line(e: &Error, text: &str) {
    assert_eq!(e.to_string(), text);
    assert!(!text.contains('\n'));
}

#[test]
fn a_bad_parameter_name_says_which_part_is_wrong() {
    let e = change("S23", &[0.0]);
    assert_eq!(e, Error::NotAParameter("S23".into()));
    one_line(&e, "request: 'S23' is not JOINT.FIELD");
    let e = change("X99.q", &[0.0]);
    assert_eq!(e, Error::UnknownJoint { joint: "X99".into(), text: "X99.q".into() });
    one_line(&e, "request: unknown joint 'X99' in 'X99.q'");
    let e = change("R41.length", &[0.0]);
    assert_eq!(e, Error::UnknownField { field: "length".into(), text: "R41.length".into() });
    one_line(&e, "request: unknown field 'length' in 'R41.length' (q, s_parent, s_child, frame_parent or frame_child)");
    let e = change("S23.q", &[0.0]);
    assert_eq!(e, Error::NoCoordinates { joint: "S23".into(), cut: true });
    one_line(&e, "request: joint S23 is cut and has no coordinates");
    one_line(
        &Error::NoCoordinates { joint: "F1".into(), cut: false },
        "request: joint F1 is fixed and has no coordinates",
    );
}

#[test]
fn bad_values_say_how_many_were_expected_and_what_is_not_a_rotation() {
    let e = change("R41.q", &[f64::NAN]);
    assert_eq!(e, Error::NotFinite { parameter: "R41.q".into() });
    one_line(&e, "request: R41.q: values must be finite");
    assert_eq!(
        change("U12.q", &[1.0]),
        Error::Count { parameter: "U12.q".into(), expected: 2, given: 1 },
        "a universal joint has two"
    );
    let e = change("S23.s_parent", &[1.0, 2.0]);
    assert_eq!(e, Error::Count { parameter: "S23.s_parent".into(), expected: 3, given: 2 });
    one_line(&e, "request: S23.s_parent: needs 3 values, 2 given");
    let rotation = |values: &[f64]| match change("R43.frame_parent", values) {
        Error::Rotation { parameter, error } => {
            assert_eq!(parameter, "R43.frame_parent");
            error
        }
        other => panic!("{other:?}"),
    };
    assert_eq!(rotation(&[1.0, 0.0, 0.0]), RotationError::Count(3));
    assert_eq!(rotation(&[2.0, 0.0, 0.0, 0.0]), RotationError::EulerNorm(2.0));
    // A reflection: determinant -1.
    assert_eq!(rotation(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0]), RotationError::Determinant(-1.0));
    // diag(1, 1, 1.1) is 0.1 from the identity, its nearest rotation.
    match rotation(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.1]) {
        RotationError::TooFar(d) => assert!((d - 0.1).abs() < 1e-12, "{d}"),
        other => panic!("{other:?}"),
    }
    one_line(
        &change("R43.frame_parent", &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0]),
        "request: R43.frame_parent: matrix has determinant -1.0000 (a rotation has +1)",
    );
}

#[test]
fn a_request_that_sets_a_parameter_twice_or_too_much_is_refused_with_the_limit() {
    let m = fourbar();
    let twice = vec![("R41.q".to_string(), vec![0.1]), ("R41.q".to_string(), vec![0.2])];
    let e = Request::parse(&m, &twice, &["q".into()]).unwrap_err();
    assert_eq!(e, Error::SetTwice { parameter: "R41.q".into() });
    one_line(&e, "request: R41.q is set twice");
    let free = vec!["q".to_string(); MAX_CHANGES + 1];
    let e = Request::parse(&m, &[], &free).unwrap_err();
    assert_eq!(e, Error::TooManyEntries { limit: MAX_CHANGES });
    one_line(&e, &format!("request: at most {MAX_CHANGES} changes and free entries per request"));
    assert!(Request::parse(&m, &[], &vec!["q".to_string(); MAX_CHANGES]).is_ok(), "the limit itself is allowed");
    // The same limit on the changes: one over it refused before any is read; at it, read (and
    // here refused for the first repeated parameter).
    let many = |n: usize| vec![("R41.q".to_string(), vec![0.1]); n];
    assert_eq!(
        Request::parse(&m, &many(MAX_CHANGES + 1), &[]).unwrap_err(),
        Error::TooManyEntries { limit: MAX_CHANGES }
    );
    assert_eq!(Request::parse(&m, &many(MAX_CHANGES), &[]).unwrap_err(), Error::SetTwice { parameter: "R41.q".into() });
}

#[test]
fn a_solver_option_out_of_range_carries_the_option_its_value_and_range() {
    let e: Error = SolveOptions { tolerance: 0.0, ..SolveOptions::default() }.validated().unwrap_err().into();
    assert_eq!(e, Error::Option(OptionError { option: "tolerance", value: 0.0, range: "(0, 1]".into() }));
    one_line(&e, "tolerance must be in (0, 1], not 0");
}
