//! A pool of strip-sized byte buffers, recycled between the strips of a render.
//!
//! A strip's encoded bytes are megabytes (16 rows × 16384 px × 20 B of EXR floats
//! is 5.2 MB), above the 1 MiB glibc mmap threshold the CLI sets (see `main`), so
//! each fresh buffer was mapped, zeroed page by page by the kernel and unmapped:
//! 450 000 page faults, a tenth of the CPU time of an 8192² EXR render. Recycling
//! keeps the few buffers in flight mapped instead; the pool never holds more
//! buffers than were in use at once (plus a bound), so peak memory is unchanged.

use std::sync::Mutex;

/// Buffers given back, for the next strip to take.
#[derive(Debug, Default)]
pub struct BufferPool {
    free: Mutex<Vec<Vec<u8>>>,
}

/// At most this many idle buffers are kept (a render has `threads + 1` strips in
/// flight; more would only hold memory).
const MAX_IDLE: usize = 8;

impl BufferPool {
    /// A buffer of exactly `len` bytes whose contents are unspecified (a recycled
    /// buffer keeps its old bytes: no pass zeroing what the caller overwrites).
    pub fn take_len(&self, len: usize) -> Vec<u8> {
        let mut v = self.pop();
        v.truncate(len);
        // Exact: the amortised doubling of `reserve` would grow every buffer that
        // comes back a little short to twice the size.
        v.reserve_exact(len - v.len());
        v.resize(len, 0);
        v
    }

    fn pop(&self) -> Vec<u8> {
        self.free
            .lock()
            .map(|mut f| f.pop())
            .ok()
            .flatten()
            .unwrap_or_default()
    }

    /// Returns a buffer to the pool.
    pub fn give(&self, v: Vec<u8>) {
        if v.capacity() == 0 {
            return;
        }
        if let Ok(mut f) = self.free.lock() {
            if f.len() < MAX_IDLE {
                f.push(v);
            }
        }
    }
}
