//! Background work at the lowest scheduling priority.
//!
//! A fleet on one host shares a few cores among a coordinator and N agents, and a
//! sensed obstacle reaches the others only as fast as they get a core. Work that
//! nobody waits on within milliseconds (the coordinator's EGA replans, which only
//! delay the next tick) runs on a thread of nice 19, so the fleet's message handling
//! preempts it at once instead of queueing behind it for a time slice.

/// Lowers the calling thread (not the process: Linux keeps a nice value per thread)
/// to nice 19. Unprivileged processes cannot raise it back, so only threads made for
/// background work call this. Failure only costs latency, so it is logged, not
/// returned.
pub fn lower_this_thread() {
    #[cfg(unix)]
    if let Err(e) = rustix::process::setpriority_process(None, 19) {
        tracing::debug!("cannot lower a background thread's priority: {e}");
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

    #[test]
    fn background_jobs_return_their_result_and_run_at_nice_19() {
        let (value, nice) = in_background("test-background", || {
            (6 * 7, rustix::process::getpriority_process(None).ok())
        });
        assert_eq!(value, 42);
        assert_eq!(nice, Some(19));
        // The caller's own priority is untouched.
        assert_ne!(rustix::process::getpriority_process(None).ok(), Some(19));
    }
}
