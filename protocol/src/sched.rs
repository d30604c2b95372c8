//! Scheduling for a fleet that shares a few cores.
//!
//! A fleet on one host shares a few cores among a coordinator and N agents, and a
//! sensed obstacle reaches the others only as fast as they get a core. Work that
//! nobody waits on within milliseconds (the coordinator's EGA replans, which only
//! delay the next tick) runs on a SCHED_IDLE thread ([`in_background`]), so the
//! fleet's message handling preempts it at once, or runs on another core, instead
//! of queueing behind it.
//!
//! The fleet's own threads ask for short time slices ([`prefer_short_slices`]), so a
//! thread woken by a report preempts one that is busy (an agent replanning) instead
//! of waiting out the default slice (docs/BENCHMARKS.md, "Figures behind design
//! choices").

/// Lowers the calling thread (not the process: Linux keeps scheduling attributes per
/// thread) to SCHED_IDLE at nice 19, or to nice 19 where that policy is refused.
/// SCHED_IDLE matters on a few cores: the scheduler treats a core that runs only
/// such threads as idle, so a woken fleet thread goes there instead of queueing
/// behind another one, which a nice 19 thread on that core did not prevent.
/// Unprivileged processes cannot raise it back, so only threads made for background
/// work call this. Failure only costs latency, so it is logged, not returned.
pub fn lower_this_thread() {
    #[cfg(target_os = "linux")]
    let idle = match linux::set_fair_policy(libc::SCHED_IDLE, 19, None) {
        Ok(()) => true,
        Err(e) => {
            tracing::debug!("cannot move a background thread to SCHED_IDLE: {e}");
            false
        }
    };
    // Nice 19 too (the kernel keeps SCHED_IDLE threads at nice 0), so `ps` and `top`
    // show the thread as background, and it stays so should the policy be refused.
    #[cfg(unix)]
    if let Err(e) = rustix::process::setpriority_process(None, 19) {
        tracing::debug!("cannot lower a background thread's priority: {e}");
    }
    // A new thread starts at its creator's priority and may have preempted a fleet
    // thread on this core; the policy change alone does not hand the core back before
    // the next scheduler tick.
    #[cfg(target_os = "linux")]
    if idle {
        std::thread::yield_now();
    }
}

/// The time slice [`prefer_short_slices`] asks for: the kernel's smallest (0.1 ms),
/// about what an agent needs to apply a report that does not block its route.
pub const SHORT_SLICE: std::time::Duration = std::time::Duration::from_micros(100);

/// Asks for [`SHORT_SLICE`] time slices on the calling thread, keeping its policy
/// (SCHED_OTHER) and nice value; threads it starts later inherit them. With Linux's
/// EEVDF scheduler (6.12 and later) a thread that wakes while another has run
/// longer than its slice on that core preempts it at once. Returns whether the kernel
/// took it; older kernels and other systems keep their default slice, which only
/// costs latency.
pub fn prefer_short_slices() -> bool {
    #[cfg(target_os = "linux")]
    {
        let nice = rustix::process::getpriority_process(None).unwrap_or(0);
        match linux::set_fair_policy(libc::SCHED_OTHER, nice, Some(SHORT_SLICE)) {
            Ok(()) => true,
            Err(e) => {
                tracing::debug!("cannot ask for short time slices: {e}");
                false
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    false
}

#[cfg(target_os = "linux")]
mod linux {
    /// `sched_setattr(2)` on the calling thread: fair `policy` (SCHED_OTHER, SCHED_BATCH
    /// or SCHED_IDLE) at `nice`, with a custom time slice where given (`sched_runtime`,
    /// honoured for fair threads since Linux 6.12; earlier kernels ignore it). rustix
    /// does not wrap this call, hence the one `unsafe`.
    #[allow(unsafe_code)]
    pub(super) fn set_fair_policy(
        policy: libc::c_int,
        nice: i32,
        slice: Option<std::time::Duration>,
    ) -> std::io::Result<()> {
        let attr = libc::sched_attr {
            size: std::mem::size_of::<libc::sched_attr>() as u32,
            sched_policy: policy as u32,
            sched_flags: 0,
            sched_nice: nice,
            sched_priority: 0,
            sched_runtime: slice.map_or(0, |s| u64::try_from(s.as_nanos()).unwrap_or(u64::MAX)),
            sched_deadline: 0,
            sched_period: 0,
        };
        // SAFETY: `attr` is a valid, initialised `sched_attr` whose `size` field
        // states its length; the kernel only reads it. Thread id 0 is the caller.
        let rc = unsafe {
            libc::syscall(
                libc::SYS_sched_setattr,
                0 as libc::pid_t,
                &attr as *const libc::sched_attr,
                0 as libc::c_uint,
            )
        };
        if rc == 0 {
            Ok(())
        } else {
            Err(std::io::Error::last_os_error())
        }
    }
}

/// Runs `job` on a new thread of the lowest priority and waits for its result; a
/// panic in `job` resumes on the caller. Where no thread can be started, `job` runs
/// on the caller at its priority.
pub fn in_background<T: Send>(name: &str, job: impl FnOnce() -> T + Send) -> T {
    let job = std::sync::Mutex::new(Some(job));
    let take = || job.lock().ok().and_then(|mut j| j.take());
    let ran = std::thread::scope(|scope| {
        let handle = std::thread::Builder::new()
            .name(name.to_owned())
            .spawn_scoped(scope, || {
                lower_this_thread();
                take().map(|j| j())
            });
        match handle {
            Ok(h) => h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)),
            Err(e) => {
                tracing::warn!("cannot start the {name} thread, running it here: {e}");
                None
            }
        }
    });
    match ran {
        Some(v) => v,
        None => match take() {
            Some(j) => j(),
            None => unreachable!("the background job neither ran nor stayed"),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A field of the calling thread's `/proc/thread-self/sched` (Linux), if shown.
    fn sched_field(name: &str) -> Option<i64> {
        let text = std::fs::read_to_string("/proc/thread-self/sched").ok()?;
        text.lines().find_map(|l| {
            let (k, v) = l.split_once(':')?;
            (k.trim() == name).then(|| v.trim().parse().ok())?
        })
    }

    #[test]
    fn background_jobs_return_their_result_and_run_at_the_lowest_priority() {
        let (value, nice, policy) = in_background("test-background", || {
            (
                6 * 7,
                rustix::process::getpriority_process(None).ok(),
                sched_field("policy"),
            )
        });
        assert_eq!(value, 42);
        assert_eq!(nice, Some(19));
        #[cfg(target_os = "linux")]
        if let Some(p) = policy {
            assert_eq!(p, i64::from(libc::SCHED_IDLE));
        }
        let _ = policy;
        // The caller's own priority is untouched.
        assert_ne!(rustix::process::getpriority_process(None).ok(), Some(19));
    }

    #[test]
    fn short_slices_keep_the_policy_and_nice_and_pass_to_new_threads() {
        let (took, slice, policy, nice, child_slice) = std::thread::spawn(|| {
            let nice = rustix::process::getpriority_process(None).ok();
            let took = prefer_short_slices();
            let child = std::thread::spawn(|| sched_field("se.slice"))
                .join()
                .ok()
                .flatten();
            (
                took,
                sched_field("se.slice"),
                sched_field("policy"),
                rustix::process::getpriority_process(None).ok() == nice,
                child,
            )
        })
        .join()
        .expect("the test thread ran");
        assert!(nice, "the nice value changed");
        if !took {
            eprintln!("skipped: this kernel refused a custom time slice");
            return;
        }
        assert_eq!(policy.unwrap_or(0), 0, "the policy is still SCHED_OTHER");
        let want = SHORT_SLICE.as_nanos() as i64;
        let release = std::fs::read_to_string("/proc/sys/kernel/osrelease").unwrap_or_default();
        let mut v = release
            .split(|c: char| !c.is_ascii_digit())
            .map(|p| p.parse::<u32>().ok());
        let version = (
            v.next().flatten().unwrap_or(0),
            v.next().flatten().unwrap_or(0),
        );
        if version < (6, 12) {
            eprintln!("skipped: Linux {release} predates custom slices for fair threads (6.12)");
            return;
        }
        if let (Some(s), Some(c)) = (slice, child_slice) {
            assert_eq!(s, want);
            assert_eq!(c, want, "a thread started afterwards inherits the slice");
        } else {
            eprintln!("/proc/thread-self/sched shows no se.slice: slice not checked");
        }
    }
}
