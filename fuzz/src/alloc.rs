//! An allocator wrapper that remembers, per thread, the largest single request and the
//! peak of bytes allocated and not yet freed since the last [`reset`], so a case that
//! makes the code under test reserve absurd memory (a hostile header's width × height, a
//! length prefix taken at its word) is reported even when the allocation succeeded.
//!
//! Register it in a binary or test with
//! `#[global_allocator] static A: seal_fuzz::alloc::PeakAlloc = seal_fuzz::alloc::PeakAlloc;`.
//! Without that, [`installed`] is false and the figures read 0.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, Ordering};

static INSTALLED: AtomicBool = AtomicBool::new(false);

thread_local! {
    // Const-initialised `Cell`s of plain integers: no allocation, no destructor, so they
    // are safe to touch from inside the allocator.
    static LARGEST: Cell<usize> = const { Cell::new(0) };
    static LIVE: Cell<isize> = const { Cell::new(0) };
    static PEAK: Cell<isize> = const { Cell::new(0) };
}

/// The system allocator, with accounting.
pub struct PeakAlloc;

// The thread-locals are gone while a thread exits: `try_with` fails and that allocation
// goes uncounted (`.ok()`), which is all an allocator can do there.
fn note_alloc(size: usize) {
    INSTALLED.store(true, Ordering::Relaxed);
    LARGEST.try_with(|l| l.set(l.get().max(size))).ok();
    LIVE.try_with(|l| {
        let live = l.get().wrapping_add(size as isize);
        l.set(live);
        PEAK.try_with(|p| p.set(p.get().max(live))).ok();
    })
    .ok();
}

fn note_free(size: usize) {
    LIVE.try_with(|l| l.set(l.get().wrapping_sub(size as isize)))
        .ok();
}

// SAFETY: every call forwards to `System` with the caller's layout unchanged; the
// bookkeeping only touches thread-local integers and an atomic, and never allocates.
unsafe impl GlobalAlloc for PeakAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note_alloc(layout.size());
        // SAFETY: forwarded contract of `GlobalAlloc::alloc`.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note_alloc(layout.size());
        // SAFETY: forwarded contract of `GlobalAlloc::alloc_zeroed`.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        note_free(layout.size());
        // SAFETY: forwarded contract of `GlobalAlloc::dealloc`.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note_free(layout.size());
        note_alloc(new_size);
        // SAFETY: forwarded contract of `GlobalAlloc::realloc`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Whether [`PeakAlloc`] is the global allocator of this process (it has seen a request).
pub fn installed() -> bool {
    INSTALLED.load(Ordering::Relaxed)
}

/// Starts a new measurement window on this thread; returns the token [`window`] needs.
pub fn reset() -> isize {
    let live = LIVE.with(Cell::get);
    LARGEST.with(|l| l.set(0));
    PEAK.with(|p| p.set(live));
    live
}

/// What this thread's window saw: (largest single request, peak bytes held above the
/// start of the window).
pub fn window(live_at_reset: isize) -> (usize, usize) {
    let peak = PEAK.with(Cell::get).wrapping_sub(live_at_reset);
    (LARGEST.with(Cell::get), peak.max(0) as usize)
}
