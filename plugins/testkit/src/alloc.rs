//! A counting global allocator, for the tests that prove a per-frame path allocates nothing.
//! It counts per thread, so tests running in parallel in the same binary do not interfere.
//!
//! A test binary installs it once and reads the count around the code it checks:
//!
//! ```ignore
//! #[global_allocator]
//! static GLOBAL: bip_testkit::alloc::Counting = bip_testkit::alloc::Counting;
//!
//! let before = bip_testkit::alloc::allocations();
//! // ... the per-frame path ...
//! assert_eq!(bip_testkit::alloc::allocations() - before, 0);
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// The system allocator, counting the allocations (and reallocations) of each thread.
pub struct Counting;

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

/// Allocations made so far by the calling thread (0 unless [`Counting`] is the binary's global
/// allocator).
pub fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}
