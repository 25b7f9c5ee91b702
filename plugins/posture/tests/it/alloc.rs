//! The per-frame solve allocates nothing after the warm-up: a counting global allocator
//! (counting only the allocations of the thread that asks, so parallel tests do not interfere).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use bip_capture::synthetic::{Occlusion, OcclusionWindow, Subject, SubjectConfig};
use bip_model::{MarkerSet, Model};
use bip_posture::{PostureFlags, Solver, SolverConfig};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

// SAFETY: every call is forwarded unchanged to the system allocator; the counter is a
// const-initialised thread-local, which itself never allocates.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    ALLOCATIONS.with(|c| c.get())
}

#[test]
fn solve_allocates_nothing_after_warm_up() {
    let model = Model::bip2000();
    // Occlusions too, so the rank-deficient path (eigenvectors, prior) is exercised.
    let occlusion = Occlusion::Windows(vec![
        OcclusionWindow::new("T01", 0.7, 0.9),
        OcclusionWindow::new("T02", 0.7, 0.9),
        OcclusionWindow::new("T18", 0.8, 1.0),
    ]);
    let cfg = SubjectConfig {
        noise_std_m: 0.0005,
        occlusion,
        duration_s: 1.2,
        ..SubjectConfig::default()
    };
    let mut subject = Subject::new(model.clone(), cfg).expect("valid subject");
    let frames: Vec<_> = (0..720).map(|i| subject.frame(i)).collect();
    let set = MarkerSet::report13(&model);
    let mut solver = Solver::new(model, set, SolverConfig::default());
    // Warm-up: the calibration window (300 frames) fills and is solved, which may allocate.
    for f in &frames[..360] {
        solver.solve(f);
    }
    assert!(solver.calibration().is_some());
    let before = allocations();
    let (mut flagged, mut matched) = (0, 0);
    for f in &frames[360..] {
        let p = solver.solve(f);
        flagged += p.report.flags.is_flagged() as usize;
        matched += p.report.flags.contains(PostureFlags::MOTION_MATCHED) as usize;
    }
    let during = allocations() - before;
    assert_eq!(during, 0, "{during} allocations in 360 solves");
    assert!(
        flagged > 50,
        "the occlusions were exercised ({flagged} flagged frames)"
    );
    assert!(matched > 0, "the motion matching was exercised");
}
