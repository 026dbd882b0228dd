//! How the process's allocator treats freed memory: set once, before any
//! thread starts, by the command and the benchmarks (a library caller
//! keeps its own allocator's settings unless it calls this).

/// glibc's malloc hands a freed buffer above its mmap threshold (128 KiB
/// until it adapts) back to the kernel, trims its heaps' tops, and faults
/// the pages in again zeroed on the next allocation: a seventh of the
/// default run's CPU went to 6 500 page faults (a band chunk's 2 MB of
/// traces, each block's 256 KB, the coefficient histories). Buffers up to
/// 64 MiB now stay in the heap, trimmed only above 256 MiB free, and keep
/// the heap's spacing (an allocator that aligns large buffers to their
/// size put a group's eight load histories on the same cache sets).
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt sets the allocator's parameters; called before any
    // thread starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 64 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 256 << 20);
    }
}
