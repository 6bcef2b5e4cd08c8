//! Asking the CPU for memory ahead of its use.
//!
//! With thousands of live streams, each stream's state is out of the
//! cache at every message, and loads that a frame's computation separates
//! miss one after another. Prefetching them together lets the misses
//! overlap. A hint only: it never faults and changes no result.

const LINE: usize = 64;

/// Prefetches the cache lines of `value`, at most `max_bytes` of them.
pub fn prefetch<T>(value: &T, max_bytes: usize) {
    prefetch_bytes((value as *const T).cast(), size_of::<T>().min(max_bytes));
}

/// Prefetches the cache lines of `len` bytes from `start`. The address
/// need not be valid: a prefetch never faults.
pub fn prefetch_bytes(start: *const u8, len: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let mut at = start as usize & !(LINE - 1);
        let end = (start as usize).saturating_add(len);
        while at < end {
            // SAFETY: SSE is part of x86_64's baseline, so the instruction
            // exists; prefetching any address is defined (it is a hint
            // that never faults and reads nothing into the program).
            unsafe { _mm_prefetch::<_MM_HINT_T0>(at as *const i8) };
            match at.checked_add(LINE) {
                Some(next) => at = next,
                None => break,
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (start, len, LINE);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn any_address_may_be_prefetched() {
        // What `Live::prefetch` relies on: the end of a full Vec, a null
        // pointer and a never-mapped address do not fault.
        let v = vec![1u8; 100];
        prefetch_bytes(v.as_ptr().wrapping_add(v.len()), 4096);
        prefetch_bytes(std::ptr::null(), 4096);
        // The last line of the address space: the end must not overflow.
        prefetch_bytes((usize::MAX - 63) as *const u8, 4096);
        prefetch_bytes(0xdead_0000_0000 as *const u8, 256);
        prefetch(&v, 1 << 20);
        assert_eq!(v.iter().map(|&b| b as usize).sum::<usize>(), 100);
    }
}
