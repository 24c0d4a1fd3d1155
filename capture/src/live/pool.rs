//! The render threads, below the estimator.
//!
//! A frame takes ~13 ms of both cores of the ground station; the estimator needs
//! ~1-2 ms of one core right after each frame is published, exactly while the next
//! frame renders. The estimator asks for SCHED_FIFO (shm-config `[realtime]`), which
//! preempts any ordinary thread; when that is refused (no CAP_SYS_NICE) it runs at
//! nice 0 like everything else, and two CPU-bound render threads would take two
//! thirds of the machine from it. So the render threads run under SCHED_BATCH (the
//! scheduler's "CPU-bound, no wake-up preemption" class) at a positive nice: a
//! nice-10 thread weighs ~1/10 of a nice-0 one, so the estimator gets its core at
//! once and the renderer keeps the rest. They never inherit the publishing thread's
//! real-time priority (a FIFO render thread would hold a core for a whole frame).

/// How the render threads are scheduled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RenderPriority {
    /// Nice value of the render threads, 0..=19 (0: ordinary SCHED_OTHER threads at
    /// the process's nice; above: SCHED_BATCH at that nice, or the process's if higher).
    pub nice: i32,
}

impl Default for RenderPriority {
    fn default() -> Self {
        Self {
            nice: i32::from(shm_config::config::DEFAULT_RENDER_NICE),
        }
    }
}

/// Puts the calling thread under SCHED_BATCH (or SCHED_OTHER for nice 0) at `nice`.
/// Lowering one's own priority is always permitted.
fn lower_this_thread(p: RenderPriority) -> Result<(), String> {
    let nice = p.nice.clamp(0, 19);
    let policy = if nice > 0 {
        libc::SCHED_BATCH
    } else {
        libc::SCHED_OTHER
    };
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: plain syscalls on the calling thread (pid 0 / its own tid) with a
    // valid sched_param. On Linux both policy and nice are per thread.
    unsafe {
        if libc::sched_setscheduler(0, policy, &param) != 0 {
            return Err(format!(
                "sched_setscheduler: {}",
                std::io::Error::last_os_error()
            ));
        }
        // Never above the nice the process already runs at (that would need
        // CAP_SYS_NICE and is not the point).
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        let current = libc::getpriority(libc::PRIO_PROCESS, tid);
        if nice > current && libc::setpriority(libc::PRIO_PROCESS, tid, nice) != 0 {
            return Err(format!(
                "setpriority({nice}): {}",
                std::io::Error::last_os_error()
            ));
        }
    }
    Ok(())
}

/// The render pool: one thread a core, each lowered as [`RenderPriority`] says.
pub fn render_pool(priority: RenderPriority) -> anyhow::Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .thread_name(|i| format!("render-{i}"))
        .start_handler(move |i| {
            if let Err(e) = lower_this_thread(priority) {
                eprintln!("synth: render thread {i} keeps its priority ({e})");
            }
        })
        .build()
        .map_err(|e| anyhow::anyhow!("starting the render threads: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn policy_and_nice() -> (i32, i32) {
        // SAFETY: queries of the calling thread.
        unsafe {
            let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
            (
                libc::sched_getscheduler(0),
                libc::getpriority(libc::PRIO_PROCESS, tid),
            )
        }
    }

    #[test]
    fn render_threads_run_batch_at_their_nice_and_the_caller_is_untouched() {
        let before = policy_and_nice();
        let pool = render_pool(RenderPriority { nice: 7 }).unwrap();
        let inside: Vec<(i32, i32)> = pool.broadcast(|_| policy_and_nice());
        assert!(!inside.is_empty());
        for (policy, nice) in inside {
            assert_eq!(policy, libc::SCHED_BATCH);
            assert_eq!(nice, before.1.max(7));
        }
        assert_eq!(policy_and_nice(), before);
        let pool = render_pool(RenderPriority { nice: 0 }).unwrap();
        for (policy, nice) in pool.broadcast(|_| policy_and_nice()) {
            assert_eq!((policy, nice), (libc::SCHED_OTHER, before.1));
        }
    }
}
