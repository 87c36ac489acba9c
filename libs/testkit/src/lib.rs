//! Test support shared by the workspace's tests (a dev-dependency only,
//! never linked into a product binary).
//!
//! * [`CountingAllocator`] and [`measured`]: the product's "the control
//!   loop allocates nothing" invariant. A test binary installs the
//!   allocator as its global allocator; [`measured`] runs a closure and
//!   returns, with its result, the heap operations (allocations, zeroed
//!   allocations, reallocations and deallocations) that **this thread**
//!   made meanwhile. Other threads (the test harness, iceoryx2's background
//!   work) are never counted, so tests run in parallel without seeing each
//!   other.
//! * [`TestPrefix`]: an iceoryx2 session prefix per test whose files go
//!   when it is dropped.
//! * [`hostile`]: random edits of a shipped text file (settings, scripts)
//!   for the property tests of parsers that the fuzz targets cannot reach.
//!
//! # Invariants
//!
//! * Every allocator method forwards to [`std::alloc::System`] unchanged.
//! * Counting touches only const-initialised thread-local `Cell`s: it
//!   allocates nothing and runs no destructor, and is silently skipped
//!   while the thread's locals are being torn down.
//! * Outside [`measured`] nothing is counted.
//!
//! # Example
//!
//! ```
//! use beatforce_testkit::{CountingAllocator, measured};
//!
//! #[global_allocator]
//! static GLOBAL: CountingAllocator = CountingAllocator;
//!
//! fn main() {
//!     let ((), ops) = measured(|| {
//!         let x = [1.0f64; 8];
//!         std::hint::black_box(x.iter().sum::<f64>());
//!     });
//!     assert_eq!(ops, 0);
//!     let (v, ops) = measured(|| vec![1u8; 64]);
//!     assert_eq!(ops, 1);
//!     drop(v);
//! }
//! ```

mod alloc;
pub mod hostile;
mod prefix;

pub use alloc::{CountingAllocator, measured};
pub use prefix::TestPrefix;
