//! The two ways the studies run the solver: the report's static reconstruction (each posture
//! solved from the same initial q, body dimensions free) and tracking a walk (warm start,
//! dimensions calibrated, the solver's defaults).

use bip_model::MarkerFrame;
use bip_model::{MarkerSet, Model};
use bip_posture::{DimensionMode, Posture, Solver, SolverConfig};
use std::sync::Arc;

/// A solver for static reconstructions stopping after at most `max_iterations` iterations.
pub(crate) fn static_solver(model: &Arc<Model>, max_iterations: usize) -> Solver {
    let cfg = SolverConfig {
        dims: DimensionMode::Free,
        max_iterations,
        ..SolverConfig::default()
    };
    Solver::new(model.clone(), MarkerSet::report13(model), cfg)
}

/// The solver as the application runs it on a live stream.
pub(crate) fn tracking_solver(model: &Arc<Model>) -> Solver {
    Solver::new(
        model.clone(),
        MarkerSet::report13(model),
        SolverConfig::default(),
    )
}

/// Solves `frame` from the standing posture, whatever came before (the report's method).
pub(crate) fn solve_cold(solver: &mut Solver, frame: &MarkerFrame) -> Posture {
    solver.reset();
    solver.solve(frame)
}

/// Frames the tracking solver spends calibrating the body dimensions before holding them.
pub(crate) fn calibration_frames() -> u64 {
    match SolverConfig::default().dims {
        DimensionMode::Calibrated { window_frames } => window_frames as u64,
        DimensionMode::Free => 0,
    }
}
