//! The per-frame solve allocates nothing after the warm-up: a counting global allocator
//! (`bip_testkit::alloc`, counting only the allocations of the thread that asks, so parallel
//! tests do not interfere).

use bip_capture::synthetic::{Occlusion, OcclusionWindow, Subject, SubjectConfig};
use bip_model::{MarkerSet, Model};
use bip_posture::{PostureFlags, Solver, SolverConfig};
use bip_testkit::alloc::allocations;

#[global_allocator]
static GLOBAL: bip_testkit::alloc::Counting = bip_testkit::alloc::Counting;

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
