//! Real-time scheduling for the time-critical processes (frame source, estimator).
//!
//! On a 2-core ground station shared with other work, a frame's wake-up waits for
//! the scheduler: under load that, not the transport, dominates the tail latency.
//! SCHED_FIFO lets the woken process preempt ordinary work at once. The processes
//! are event driven (they sleep in a WaitSet or on a deadline), so a real-time
//! priority cannot starve the machine unless a bug busy-loops.

/// Puts the calling process under SCHED_FIFO at `priority` (1..=99) and locks its
/// memory (no page faults on the frame path). Errors (typically EPERM without
/// CAP_SYS_NICE) are returned for the caller to log; the process runs on unchanged.
pub fn make_realtime(priority: u8, lock_memory: bool) -> Result<(), String> {
    let param = libc::sched_param {
        sched_priority: i32::from(priority.clamp(1, 99)),
    };
    // SAFETY: plain syscalls on the calling process with a valid sched_param.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc != 0 {
        return Err(format!(
            "SCHED_FIFO priority {priority}: {}",
            std::io::Error::last_os_error()
        ));
    }
    if lock_memory {
        // SAFETY: as above.
        let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if rc != 0 {
            return Err(format!("mlockall: {}", std::io::Error::last_os_error()));
        }
    }
    Ok(())
}

/// Applies `[realtime]` of the config, logging (not failing) when refused.
pub fn apply(cfg: &crate::config::RealtimeConfig, who: &str) {
    if cfg.priority == 0 {
        return;
    }
    if let Err(e) = make_realtime(cfg.priority, cfg.lock_memory) {
        eprintln!("{who}: running without real-time scheduling ({e})");
    }
}
