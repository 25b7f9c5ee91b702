//! The per-frame path (FK, positions, Jacobian, centre of mass) allocates nothing: a counting
//! global allocator for this test binary, counting per thread so parallel tests do not interfere.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use bip_model::{MarkerSet, Model, NQ};
use nalgebra::Point3;

use crate::common::{random_q, rng};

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

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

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
