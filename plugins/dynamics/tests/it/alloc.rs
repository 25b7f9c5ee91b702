//! The per-frame path of the inverse dynamics (RNEA, mass matrix, forward dynamics, one frame of
//! contacts and residual) allocates nothing: a counting global allocator for this test binary,
//! counting per thread so parallel tests do not interfere.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use bip_dynamics::InverseDynamics;
use bip_dynamics::contact::{ContactConfig, ContactSolver, FrameDynamics};
use bip_dynamics::rnea::NV;
use bip_model::{Model, standing};
use nalgebra::SMatrix;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    // `try_with`: the thread-local may already be gone while a thread exits.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: every call is forwarded unchanged to the system allocator; counting touches only a
// const-initialised thread-local `Cell`, which never allocates.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made so far by the calling thread (for any test of this binary).
pub fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

#[test]
fn inverse_dynamics_allocates_nothing_per_frame() {
    let model = Model::bip2000();
    let mut id = InverseDynamics::new(&model);
    let mut solver = ContactSolver::new(&model, ContactConfig::default()).expect("corners");
    let mut out = FrameDynamics::default();
    let mut m = SMatrix::<f64, NV, NV>::zeros();
    let (mut tau, mut qdd) = ([0.0; NV], [0.0; NV]);
    let before = allocations();
    let mut check = 0.0;
    for k in 0..50 {
        let mut q = standing();
        let mut qd = [0.0; NV];
        for i in 0..NV {
            q[i] = 0.05 * ((k * 7 + i) as f64).sin();
            qd[i] = 0.5 * ((k + 3 * i) as f64).cos();
        }
        id.rnea(&model, &q, &qd, &qdd, &mut tau);
        id.mass_matrix(&model, &q, &mut m);
        id.forward_dynamics(&model, &q, &qd, &tau, &mut qdd);
        solver.solve(&model, &q, &qd, &qdd, &mut out);
        check += tau[3] + m[(0, 0)] + out.residual_force.y;
    }
    assert_eq!(allocations() - before, 0);
    assert!(check.is_finite());
}
