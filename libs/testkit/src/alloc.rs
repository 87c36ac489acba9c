//! The counting global allocator (see the crate docs).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// Counts the heap operations of a thread while it is inside [`measured`].
#[derive(Debug, Clone, Copy, Default)]
pub struct CountingAllocator;

thread_local! {
    /// Set inside `measured`, on the measuring thread only.
    static MEASURING: Cell<bool> = const { Cell::new(false) };
    /// Heap operations of this thread while `MEASURING`.
    static HEAP_OPERATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    if MEASURING.try_with(Cell::get).unwrap_or(false) {
        let _ = HEAP_OPERATIONS.try_with(|n| n.set(n.get() + 1));
    }
}

// SAFETY: every method forwards to `System` unchanged; counting touches only
// const-initialised thread-local `Cell`s (no allocation, no destructor).
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: the caller upholds `GlobalAlloc::alloc`'s contract.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        count();
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Runs `f`; its result and the heap operations this thread made meanwhile
/// (0 unless the binary's global allocator is a [`CountingAllocator`]).
/// Nested calls count into the outer one too.
pub fn measured<R>(f: impl FnOnce() -> R) -> (R, u64) {
    let before = HEAP_OPERATIONS.with(Cell::get);
    let was = MEASURING.with(|m| m.replace(true));
    let r = f();
    MEASURING.with(|m| m.set(was));
    (r, HEAP_OPERATIONS.with(Cell::get) - before)
}
