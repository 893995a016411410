//! Kept buffers for the large per-call grids of a replan and a map match.
//!
//! A replan allocates a dozen grids the size of its planning window (the costmap's costs
//! and classes, Dijkstra's distances and parents, the hull's Hough votes and point images,
//! region labels), up to a few MB each, and frees them when it ends. The allocator hands
//! blocks that large back to the kernel, and the next replan faulted every page in again:
//! on the README run page faults and the TLB shootdowns of the unmapping were about 11 % of
//! an agent's CPU, 93 % of its page faults were these grids (measured with `perf record
//! -e page-faults`). A [`Pool`] keeps a few freed buffers of one element type and hands
//! them out again: [`Pool::filled`] gives exactly what `vec![value; len]` gives, so results
//! do not change, only where the memory comes from.
//!
//! A pool keeps at most `max_kept` buffers, and only buffers that were in use. When a
//! larger buffer is asked for than any kept, the largest kept one is released before the
//! new allocation, and when the pool is full the smallest buffer goes: the set follows the
//! sizes in use (the planning window grows with the map) instead of collecting every size
//! ever asked for (which, measured, held twice the memory).
//! The price is memory: the kept buffers stay resident between replans, about 4.5 MB on
//! the README run (`scratch buffers kept` in each agent's log at exit).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, MutexGuard};

use bytemuck::Pod;

/// Whether freed buffers are kept (`SEAL_TUNE=scratch_keep=0` turns it off: every grid is
/// allocated anew, as before the pools, for about 3 MB less peak memory per agent and
/// the page faults back).
static KEEPING: AtomicBool = AtomicBool::new(true);

/// Turns keeping freed buffers on or off for the whole process (off also releases what
/// the pools hold).
pub fn set_keeping(on: bool) {
    KEEPING.store(on, Ordering::Relaxed);
    if !on {
        WORDS.clear();
        BOOL.clear();
        BYTES.clear();
        CLASSES.clear();
    }
}

/// Kept 4-byte grids: `u32`, `f32` and `i32` buffers all come from here and go back here
/// ([`words`], [`give_words`]), so a buffer freed by one stage (a Dijkstra search's
/// distances) serves the next one of any of these types (a map match's score table).
/// Separate pools per type each kept their own stages' buffers, and the agent's peak
/// memory grew by their sum.
pub static WORDS: Pool<u32> = Pool::new(12);
/// Kept `bool` grids (point images, region marks, deep-unknown marks).
pub static BOOL: Pool<bool> = Pool::new(8);
/// Kept byte grids (Dijkstra's parent moves).
pub static BYTES: Pool<u8> = Pool::new(4);
/// Kept costmap cell classes ([`crate::planning::Costmap`]).
pub static CLASSES: Pool<crate::planning::CellClass> = Pool::new(4);

/// `vec![value; len]` of a 4-byte plain type (`u32`, `f32`, `i32`), in a kept buffer when
/// one is large enough.
pub fn words<T: Pod>(len: usize, value: T) -> Vec<T> {
    let mut v = words_with_capacity::<T>(len);
    v.resize(len, value);
    v
}

/// An empty buffer of a 4-byte plain type with capacity for `len` elements.
pub fn words_with_capacity<T: Pod>(len: usize) -> Vec<T> {
    let word = std::mem::size_of::<T>() == 4 && std::mem::align_of::<T>() == 4;
    if !word {
        // Not a 4-byte type: an allocation of its own, the pool untouched.
        return Vec::with_capacity(len);
    }
    match bytemuck::allocation::try_cast_vec::<u32, T>(WORDS.take(len)) {
        Ok(v) => v,
        Err(_) => Vec::with_capacity(len),
    }
}

/// Keeps the allocation of a 4-byte buffer (see [`WORDS`]); other types are released.
pub fn give_words<T: Pod>(mut v: Vec<T>) {
    v.clear();
    if let Ok(w) = bytemuck::allocation::try_cast_vec::<T, u32>(v) {
        WORDS.give(w);
    }
}

/// What the pools keep: (buffers, bytes) of all of them together.
pub fn kept_total() -> (usize, usize) {
    kept_by_pool()
        .iter()
        .fold((0, 0), |(n, b), &(_, kn, kb)| (n + kn, b + kb))
}

/// Per pool: name, buffers kept, bytes kept.
pub fn kept_by_pool() -> Vec<(&'static str, usize, usize)> {
    fn one<T: Clone>(name: &'static str, p: &Pool<T>) -> (&'static str, usize, usize) {
        let (n, elems) = p.kept();
        (name, n, elems * std::mem::size_of::<T>())
    }
    vec![
        one("words", &WORDS),
        one("bool", &BOOL),
        one("bytes", &BYTES),
        one("class", &CLASSES),
    ]
}

/// Freed buffers of element type `T`, shared by the threads of the process.
#[derive(Debug)]
pub struct Pool<T> {
    kept: Mutex<Vec<Vec<T>>>,
    max_kept: usize,
}

impl<T: Clone> Pool<T> {
    /// An empty pool that keeps at most `max_kept` buffers.
    pub const fn new(max_kept: usize) -> Self {
        Pool {
            kept: Mutex::new(Vec::new()),
            max_kept,
        }
    }

    fn lock(&self) -> MutexGuard<'_, Vec<Vec<T>>> {
        // A panic while the lock is held leaves the list intact (push / swap_remove).
        self.kept.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// `vec![value; len]`, in the smallest kept buffer whose capacity suffices (a new
    /// allocation when none does).
    pub fn filled(&self, len: usize, value: T) -> Vec<T> {
        let mut v = self.take(len);
        v.resize(len, value);
        v
    }

    /// An empty buffer with capacity for `len` elements: the smallest kept one that is
    /// large enough, or a new allocation (when none is, the largest kept one is released
    /// first: the pool holds a set of buffers that follows the sizes asked for, not every
    /// size ever asked for).
    pub fn take(&self, len: usize) -> Vec<T> {
        let mut kept = self.lock();
        let fit = kept
            .iter()
            .enumerate()
            .filter(|(_, v)| v.capacity() >= len)
            .min_by_key(|(_, v)| v.capacity())
            .map(|(i, _)| i);
        match fit {
            Some(i) => kept.swap_remove(i),
            None => {
                let largest = kept
                    .iter()
                    .enumerate()
                    .max_by_key(|(_, v)| v.capacity())
                    .map(|(i, _)| i);
                if let Some(i) = largest {
                    drop(kept.swap_remove(i));
                }
                drop(kept);
                Vec::with_capacity(len)
            }
        }
    }

    /// Keeps `v`'s allocation for a later [`Self::filled`] / [`Self::take`]; when the pool
    /// is full, the smallest of the kept buffers and `v` is released.
    pub fn give(&self, mut v: Vec<T>) {
        if v.capacity() == 0 || self.max_kept == 0 || !KEEPING.load(Ordering::Relaxed) {
            return;
        }
        v.clear();
        let mut kept = self.lock();
        if kept.len() < self.max_kept {
            kept.push(v);
            return;
        }
        let smallest = kept
            .iter()
            .enumerate()
            .min_by_key(|(_, k)| k.capacity())
            .map(|(i, k)| (i, k.capacity()));
        if let Some((i, cap)) = smallest {
            if cap < v.capacity() {
                let old = std::mem::replace(&mut kept[i], v);
                drop(kept);
                drop(old);
            }
        }
    }

    /// Releases every kept buffer.
    pub fn clear(&self) {
        let old = std::mem::take(&mut *self.lock());
        drop(old);
    }

    /// Number of buffers kept and their total capacity in elements (for tests).
    pub fn kept(&self) -> (usize, usize) {
        let kept = self.lock();
        (kept.len(), kept.iter().map(Vec::capacity).sum())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_filled_buffer_is_vec_of_the_value_whatever_was_kept() {
        let pool: Pool<u32> = Pool::new(2);
        let mut a = pool.filled(100, 7);
        a.iter_mut().for_each(|x| *x = 3);
        pool.give(a);
        assert_eq!(pool.kept(), (1, 100));
        let b = pool.filled(60, u32::MAX);
        assert_eq!(b, vec![u32::MAX; 60]);
        assert!(b.capacity() >= 100, "the kept buffer is reused");
        assert_eq!(pool.kept(), (0, 0));
    }

    #[test]
    fn word_buffers_serve_every_four_byte_type() {
        let mut a: Vec<f32> = words(1000, 1.5);
        assert_eq!(a, vec![1.5f32; 1000]);
        a[3] = -2.0;
        give_words(a);
        let b: Vec<u32> = words(900, u32::MAX);
        assert_eq!(b, vec![u32::MAX; 900]);
        let c: Vec<i32> = words(10, 0);
        assert_eq!(c, vec![0; 10]);
        give_words(b);
        give_words(c);
        // Not a 4-byte type: allocated apart and not kept.
        let d: Vec<u64> = words_with_capacity(5);
        assert!(d.capacity() >= 5);
    }

    #[test]
    fn the_smallest_sufficient_buffer_is_taken() {
        let pool: Pool<u8> = Pool::new(4);
        pool.give(Vec::with_capacity(50));
        pool.give(Vec::with_capacity(500));
        pool.give(Vec::with_capacity(200));
        let v = pool.take(150);
        assert_eq!(v.capacity(), 200);
        assert_eq!(pool.kept(), (2, 550));
    }

    #[test]
    fn asking_for_more_than_any_kept_buffer_releases_the_largest() {
        let pool: Pool<u8> = Pool::new(4);
        pool.give(Vec::with_capacity(50));
        pool.give(Vec::with_capacity(80));
        let v = pool.take(1000);
        assert!(v.capacity() >= 1000);
        assert_eq!(pool.kept(), (1, 50));
    }

    #[test]
    fn a_full_pool_keeps_the_larger_buffers() {
        let pool: Pool<u8> = Pool::new(2);
        pool.give(Vec::with_capacity(10));
        pool.give(Vec::with_capacity(30));
        pool.give(Vec::with_capacity(20));
        assert_eq!(pool.kept(), (2, 50));
        pool.give(Vec::with_capacity(5));
        assert_eq!(pool.kept(), (2, 50));
        let none: Pool<u8> = Pool::new(0);
        none.give(vec![1, 2, 3]);
        assert_eq!(none.kept(), (0, 0));
    }
}
