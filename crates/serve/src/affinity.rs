//! Pinning threads to one CPU (Linux; a no-op elsewhere).
//!
//! A lock-step exchange between two threads on *different* idle cores costs two wake-ups from
//! idle per round trip (on a virtual machine, each is an inter-processor interrupt through the
//! hypervisor: tens of microseconds). On the *same* core the waker blocks right after the
//! write and the scheduler switches to the woken thread directly, without an idle period.
//! `bench --serve` runs its single-client phase that way ([`crate::bench`]); `sightline serve
//! --cpu N` offers the same to a client process pinned with `taskset -c N`.

/// The CPU mask of the calling thread, to restore later (`None` where unsupported).
#[derive(Clone)]
pub struct Mask(#[cfg(target_os = "linux")] libc::cpu_set_t);

impl std::fmt::Debug for Mask {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Mask(..)")
    }
}

/// The calling thread's current CPU.
pub fn current_cpu() -> Option<usize> {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: sched_getcpu has no preconditions.
        let c = unsafe { libc::sched_getcpu() };
        usize::try_from(c).ok()
    }
    #[cfg(not(target_os = "linux"))]
    {
        None
    }
}

/// The calling thread's CPU mask.
pub fn mask() -> Option<Mask> {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: a zeroed cpu_set_t is a valid empty set; the size matches the buffer.
        unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            (libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) == 0)
                .then_some(Mask(set))
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        None
    }
}

/// Restore a mask from [`mask`]. Returns `false` when it failed.
pub fn restore(m: &Mask) -> bool {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: the set is a valid cpu_set_t of the given size.
        unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &m.0) == 0 }
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = m;
        false
    }
}

/// Pin the calling thread to `cpu`. Returns `false` when it failed or is unsupported.
pub fn pin_current_thread(cpu: usize) -> bool {
    #[cfg(target_os = "linux")]
    {
        if cpu >= libc::CPU_SETSIZE as usize {
            return false;
        }
        // SAFETY: as in `mask`; CPU_SET stays inside the set (checked above).
        unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = cpu;
        false
    }
}
