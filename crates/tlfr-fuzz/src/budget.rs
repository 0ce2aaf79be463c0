//! A global allocator that counts the heap in use, remembers its peak and refuses to go past
//! a limit, so that an input needing too much memory fails like an out-of-memory machine
//! (Rust aborts with "memory allocation of N bytes failed") and is caught as a finding.
//!
//! Binaries opt in with `#[global_allocator] static HEAP: Budget = Budget;`.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Heap in use, in bytes.
static IN_USE: AtomicUsize = AtomicUsize::new(0);
/// Largest heap in use since the last [`reset_peak`].
static PEAK: AtomicUsize = AtomicUsize::new(0);
/// The heap may not grow past this many bytes.
static LIMIT: AtomicUsize = AtomicUsize::new(usize::MAX);

/// The counting, limited allocator (forwards to the system allocator).
pub struct Budget;

/// Counts `size` more bytes in use, or refuses when that would pass the limit.
fn reserve(size: usize) -> bool {
    let now = IN_USE
        .fetch_add(size, Ordering::Relaxed)
        .saturating_add(size);
    if now > LIMIT.load(Ordering::Relaxed) {
        IN_USE.fetch_sub(size, Ordering::Relaxed);
        return false;
    }
    PEAK.fetch_max(now, Ordering::Relaxed);
    true
}

fn release(size: usize) {
    IN_USE.fetch_sub(size, Ordering::Relaxed);
}

// SAFETY: every method forwards to `System` with the caller's layout; the counters only
// decide whether to forward at all, and a refusal returns null as the trait allows.
unsafe impl GlobalAlloc for Budget {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if !reserve(layout.size()) {
            return std::ptr::null_mut();
        }
        let ptr = System.alloc(layout);
        if ptr.is_null() {
            release(layout.size());
        }
        ptr
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if !reserve(layout.size()) {
            return std::ptr::null_mut();
        }
        let ptr = System.alloc_zeroed(layout);
        if ptr.is_null() {
            release(layout.size());
        }
        ptr
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout);
        release(layout.size());
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let old = layout.size();
        if new_size > old && !reserve(new_size - old) {
            return std::ptr::null_mut();
        }
        let moved = System.realloc(ptr, layout, new_size);
        if moved.is_null() {
            if new_size > old {
                release(new_size - old);
            }
        } else if new_size < old {
            release(old - new_size);
        }
        moved
    }
}

/// Limits the heap to `bytes` from now on.
pub fn set_limit(bytes: usize) {
    LIMIT.store(bytes, Ordering::Relaxed);
}

/// Starts a new peak measurement from the heap in use now.
pub fn reset_peak() {
    PEAK.store(IN_USE.load(Ordering::Relaxed), Ordering::Relaxed);
}

/// The largest heap in use since the last [`reset_peak`], in bytes (0 when [`Budget`] is not
/// the global allocator).
pub fn peak() -> usize {
    PEAK.load(Ordering::Relaxed)
}
