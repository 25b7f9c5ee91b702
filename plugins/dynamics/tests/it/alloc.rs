//! The per-frame path of the inverse dynamics (RNEA, mass matrix, forward dynamics, one frame of
//! contacts and residual) allocates nothing: a counting global allocator for this test binary
//! (`bip_testkit::alloc`, counting per thread so parallel tests do not interfere).

use bip_dynamics::InverseDynamics;
use bip_dynamics::contact::{ContactConfig, ContactSolver, FrameDynamics};
use bip_dynamics::rnea::NV;
use bip_model::{Model, standing};
use bip_testkit::alloc::allocations;
use nalgebra::SMatrix;

#[global_allocator]
static GLOBAL: bip_testkit::alloc::Counting = bip_testkit::alloc::Counting;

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
