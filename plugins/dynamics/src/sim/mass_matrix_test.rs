//! Rapier's multibody mass matrix for BIP2000, which our patch of rapier3d computes over each
//! link's branch DOFs only (`third_party/rapier3d/PATCHES.md`), against the dense sum of
//! `JᵀMJ` over the links (what rapier 0.36.1 computed), in a walking-like posture.

use bip_model::{Model, standing};
use nalgebra::{DMatrix, Matrix3, Matrix6};
use rapier3d::utils::AngularInertiaOps;

use super::{Reference, SimConfig, Simulation};

/// The simulation 0.2 s into a reference swinging every joint.
fn swinging() -> Simulation {
    let time: Vec<f64> = (0..=50).map(|k| k as f64 * 0.01).collect();
    let q = time
        .iter()
        .map(|&t| {
            let mut q = standing();
            for (i, q) in q.iter_mut().take(15).enumerate() {
                *q += 0.2 * (6.0 * t + i as f64).sin();
            }
            q
        })
        .collect();
    let reference = Reference::new(time, q).expect("reference");
    let config = SimConfig {
        snapshot_every: 0,
        ..SimConfig::default()
    };
    let mut sim = Simulation::new(Model::bip2000(), reference, config).expect("simulable");
    sim.step_to(0.2);
    sim
}

#[test]
fn the_mass_matrix_is_the_dense_sum_over_links() {
    let mut sim = swinging();
    let world = &mut sim.world;
    let (mb, _) = world
        .multibody_joints
        .get_mut(sim.handles.joints[0])
        .expect("multibody");
    // Forward kinematics and the mass matrix again, at dt = 0: the mass matrix with armature.
    mb.dof_inverse_inertia(&world.bodies);
    let n = mb.ndofs();
    assert_eq!(n, 21);

    let mut dense = DMatrix::from_diagonal(mb.armature());
    assert!(mb.armature().amax() > 0.0);
    for (k, link) in mb.links().enumerate() {
        let jacobian = mb.body_jacobian(k);
        // The premise of the patch: the columns of the DOFs of the link's non-ancestors are zero.
        let mut ancestor = vec![false; n];
        let mut a = Some(k);
        while let Some(i) = a {
            let l = mb.link(i).expect("link");
            let dofs = l.assembly_id()..l.assembly_id() + l.joint().ndofs();
            dofs.for_each(|d| ancestor[d] = true);
            a = l.parent_id();
        }
        for d in (0..n).filter(|&d| !ancestor[d]) {
            assert!(
                jacobian.column(d).iter().all(|v| *v == 0.0),
                "link {k}, DOF {d}"
            );
        }
        // At most the root's 6 DOFs and a leg's 6 joints: never the other leg's.
        assert!(ancestor.iter().filter(|a| **a).count() <= 12, "link {k}");

        let props = world.bodies[link.rigid_body_handle()].mass_properties();
        let mass = props.effective_mass();
        let inertia = props.effective_angular_inertia().into_matrix();
        let mut m = Matrix6::<f32>::zeros();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&Matrix3::from_diagonal(&[mass.x, mass.y, mass.z].into()));
        m.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&Matrix3::from_fn(|r, c| inertia.col(c)[r]));
        dense += jacobian.transpose() * m * jacobian;
    }

    let lu = mb.inv_augmented_mass();
    let mut patched = lu.l() * lu.u();
    lu.p().inv_permute_rows(&mut patched);
    let scale = dense.amax();
    let error = (&patched - &dense).amax();
    assert!(
        error <= 1e-5 * scale,
        "max |patched − dense| {error}, max |dense| {scale}"
    );
}
