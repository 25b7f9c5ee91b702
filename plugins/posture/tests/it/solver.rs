//! The posture solver on the synthetic walking subject and on postures from the model's FK:
//! the figures of issue 2 that do not depend on timing.

use std::sync::Arc;

use bip_capture::MarkerFrame;
use bip_capture::synthetic::{Occlusion, OcclusionWindow, REPORT_TAGS, Subject, SubjectConfig};
use bip_model::{BodyPoint, DIMS_START, MarkerSet, Model, NQ, Q, standing};
use bip_posture::angles::{difference, is_rotation};
use bip_posture::{DimensionMode, PostureFlags, Solver, SolverConfig};
use nalgebra::{Point3, Vector3};

fn free_dims() -> SolverConfig {
    SolverConfig {
        dims: DimensionMode::Free,
        ..SolverConfig::default()
    }
}

fn subject(cfg: SubjectConfig) -> Subject {
    Subject::new(Model::bip2000(), cfg).expect("valid subject")
}

fn solver(cfg: SolverConfig) -> Solver {
    let model = Model::bip2000();
    let set = MarkerSet::report13(&model);
    Solver::new(model, set, cfg)
}

/// Largest joint-angle error (q1..q15, pelvis rotations q19..q21) in degrees.
fn max_angle_error_deg(q: &Q, truth: &Q) -> f64 {
    let d = difference(q, truth);
    (0..NQ)
        .filter(|&i| i < 15 || is_rotation(i))
        .map(|i| d[i].abs().to_degrees())
        .fold(0.0, f64::max)
}

#[test]
fn noise_free_walk_converges_to_1e_9_m_in_at_most_4_iterations_on_every_frame() {
    for cfg in [free_dims(), SolverConfig::default()] {
        let mut s = subject(SubjectConfig::default());
        let mut solver = solver(cfg);
        let mut total_iterations = 0;
        for i in 0..400 {
            let p = solver.solve(&s.frame(i));
            let r = p.report;
            assert!(r.converged, "frame {i}: {r:?}");
            assert!(
                r.residual_max_m < 1e-9,
                "frame {i}: residual {}",
                r.residual_max_m
            );
            assert!(
                i == 0 || r.iterations <= 4,
                "frame {i}: {} iterations",
                r.iterations
            );
            assert_eq!(r.markers_used, 13);
            assert_eq!(r.rank, r.unknowns, "frame {i}: rank");
            assert!(max_angle_error_deg(&p.q, &s.truth(i)) < 1e-6, "frame {i}");
            total_iterations += r.iterations;
        }
        assert!(total_iterations <= 3 * 400, "{total_iterations} iterations");
    }
}
