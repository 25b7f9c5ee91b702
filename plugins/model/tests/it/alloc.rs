//! The per-frame path (FK, positions, Jacobian, centre of mass) allocates nothing: a counting
//! global allocator for this test binary (`bip_testkit::alloc`, counting per thread so parallel
//! tests do not interfere).

use bip_model::{MarkerSet, Model, NQ};
use bip_testkit::alloc::allocations;
use nalgebra::Point3;

use crate::common::{random_q, rng};

#[global_allocator]
static GLOBAL: bip_testkit::alloc::Counting = bip_testkit::alloc::Counting;

#[test]
fn kinematics_allocates_nothing_per_call() {
    let model = Model::bip2000();
    let set = MarkerSet::all19(&model);
    let mut data = model.new_data();
    let mut pos = vec![Point3::origin(); set.len()];
    let mut jac = vec![[0.0; NQ]; 3 * set.len()];
    let mut rng = rng(3);
    let postures: Vec<_> = (0..50).map(|_| random_q(&mut rng)).collect();
    let before = allocations();
    let mut check = 0.0;
    for q in &postures {
        model.forward_kinematics(&mut data, q);
        model.points_jacobian(&data, q, set.points(), &mut pos, &mut jac);
        check += model.center_of_mass(&data).y + jac[7][3];
    }
    let after = allocations();
    assert!(check.is_finite());
    assert_eq!(
        after - before,
        0,
        "the kinematics allocated {} times",
        after - before
    );
    // The counter itself works.
    let v = std::hint::black_box(vec![1u8; 16]);
    assert!(allocations() > after && v.len() == 16);
}
