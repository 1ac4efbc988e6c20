//! "No heap allocation inside a solve once the workspace exists", proved with a counting global
//! allocator (a count is deterministic, unlike a time). Only allocations made on the counting
//! thread while it counts are counted, so the other tests running in parallel do not disturb it.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use reassembly::generate::{Kind, design_change, fourbars};
use reassembly::params::Request;
use reassembly::solver::{SolveOptions, assemble, newton_step, solve, solve_in_place};
use reassembly::{Mechanism, SolverWorkspace};

use super::common::fourbar;

struct Counting;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // try_with: the thread-locals may be gone while a thread shuts down.
        if COUNTING.try_with(|c| c.get()).unwrap_or(false) {
            let _ = COUNT.try_with(|n| n.set(n.get() + 1));
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.try_with(|c| c.get()).unwrap_or(false) {
            let _ = COUNT.try_with(|n| n.set(n.get() + 1));
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Allocations `f` makes on this thread.
fn allocations<T>(f: impl FnOnce() -> T) -> (T, usize) {
    COUNT.with(|n| n.set(0));
    COUNTING.with(|c| c.set(true));
    let out = f();
    COUNTING.with(|c| c.set(false));
    (out, COUNT.with(|n| n.get()))
}

fn request(m: &Mechanism, sets: &[(&str, Vec<f64>)], free: &[&str]) -> Request {
    let sets: Vec<(String, Vec<f64>)> = sets.iter().map(|(p, v)| (p.to_string(), v.clone())).collect();
    let free: Vec<String> = free.iter().map(|s| s.to_string()).collect();
    Request::parse(m, &sets, &free).unwrap()
}

#[test]
fn the_counter_counts() {
    let (v, n) = allocations(|| vec![1.0_f64; 10]);
    assert_eq!((v.len(), n), (10, 1));
}

#[test]
fn table2_q_allocates_nothing_in_a_new_workspace() {
    let m = fourbar();
    let opts = SolveOptions::default();
    let start = assemble(&m, &mut SolverWorkspace::new(&m), &opts).design;
    let r = request(&m, &[("S23.s_parent", vec![0.0, -10.0, 0.0])], &["q"]);
    let expected = solve(&m, &mut SolverWorkspace::new(&m), &start, &r.changes, &r.free, &opts);
    let mut ws = SolverWorkspace::new(&m);
    let mut design = start.clone();
    let (summary, n) = allocations(|| solve_in_place(&m, &mut ws, &mut design, &r.changes, &r.free, &opts));
    assert_eq!(n, 0, "allocations in the solve");
    assert!(summary.converged && summary.iterations == 5, "{summary:?}");
    assert_eq!(design, expected.design);
    assert!(summary.residual_norm < 1e-12);
}

/// Other free lists size the workspace on their first solve; from then on, nothing.
#[test]
fn every_method_allocates_nothing_after_its_first_solve() {
    let m = fourbar();
    let opts = SolveOptions::default();
    let mut ws = SolverWorkspace::new(&m);
    let start = assemble(&m, &mut ws, &opts).design;
    let t2 = ("S23.s_parent", vec![0.0, -10.0, 0.0]);
    let t3 = ("R43.frame_parent", vec![0.0, 0.0, 1.0, 0.0, -1.0, 0.0, 1.0, 0.0, 0.0]);
    for (set, free) in
        [(&t2, &["s"][..]), (&t2, &["q", "s"]), (&t3, &["q"]), (&t3, &["q", "s"]), (&t3, &["q", "s", "p"])]
    {
        let r = request(&m, std::slice::from_ref(set), free);
        let mut design = start.clone();
        let first = solve_in_place(&m, &mut ws, &mut design, &r.changes, &r.free, &opts);
        assert!(first.converged, "{free:?}: {first:?}");
        let mut again = start.clone();
        let (summary, n) = allocations(|| solve_in_place(&m, &mut ws, &mut again, &r.changes, &r.free, &opts));
        assert_eq!(n, 0, "{} with {free:?}", set.0);
        assert_eq!((summary, &again), (first, &design));
    }
}

#[test]
fn a_chain_of_100_loops_allocates_nothing() {
    let m = Mechanism::from_file(fourbars(100, Kind::Chain)).unwrap();
    let opts = SolveOptions { tolerance: 1e-9, ..Default::default() };
    let start = assemble(&m, &mut SolverWorkspace::new(&m), &opts).design;
    let r = Request::parse(&m, &design_change(100), &["q".to_string()]).unwrap();
    let mut ws = SolverWorkspace::new(&m);
    let mut design = start.clone();
    let (summary, n) = allocations(|| solve_in_place(&m, &mut ws, &mut design, &r.changes, &r.free, &opts));
    assert_eq!(n, 0);
    assert!(summary.converged, "{summary:?}");
}

/// A step taken by hand (`newton_step`) allocates nothing either, in a new workspace (free q)
/// and, for another free list, after its first step.
#[test]
fn newton_steps_allocate_nothing() {
    let m = fourbar();
    let opts = SolveOptions::default();
    let start = assemble(&m, &mut SolverWorkspace::new(&m), &opts).design;
    for free in [&["q"][..], &["q", "s"]] {
        let r = request(&m, &[("S23.s_parent", vec![0.0, -10.0, 0.0])], free);
        let mut design = start.clone();
        reassembly::params::set(&m, &mut design, r.changes[0].param, &r.changes[0].value);
        let mut ws = SolverWorkspace::new(&m);
        if free.len() > 1 {
            newton_step(&m, &mut ws, &mut design.clone(), &r.free, &opts);
        }
        let ((norm, step), n) = allocations(|| newton_step(&m, &mut ws, &mut design, &r.free, &opts));
        assert_eq!(n, 0, "{free:?}");
        assert!(norm > 1.0 && step > 0.0, "{norm} {step}");
    }
}

/// A request that sets every attachment vector and frame of every joint (sixteen held
/// parameters on the four-bar's four joints, each a leg of the continuation's path) allocates
/// nothing in a new workspace either: the path has room for every field of every joint.
#[test]
fn a_request_that_sets_every_parameter_allocates_nothing() {
    let m = fourbar();
    let opts = SolveOptions::default();
    let start = assemble(&m, &mut SolverWorkspace::new(&m), &opts).design;
    let row_major = |f: &nalgebra::Matrix3<f64>| f.transpose().iter().copied().collect::<Vec<f64>>();
    let mut sets = Vec::new();
    for (j, joint) in m.joints.iter().zip(&start.joints) {
        let s_parent = if j.name == "S23" { vec![0.0, -10.0, 0.0] } else { joint.s_parent.iter().copied().collect() };
        sets.push((format!("{}.s_parent", j.name), s_parent));
        sets.push((format!("{}.s_child", j.name), joint.s_child.iter().copied().collect()));
        sets.push((format!("{}.frame_parent", j.name), row_major(&joint.frame_parent)));
        sets.push((format!("{}.frame_child", j.name), row_major(&joint.frame_child)));
    }
    let r = Request::parse(&m, &sets, &["q".to_string()]).unwrap();
    assert_eq!(r.changes.len(), 16);
    let mut ws = SolverWorkspace::new(&m);
    let mut design = start.clone();
    let (summary, n) = allocations(|| solve_in_place(&m, &mut ws, &mut design, &r.changes, &r.free, &opts));
    assert_eq!(n, 0, "allocations in the solve");
    assert!(summary.converged, "{summary:?}");
}
