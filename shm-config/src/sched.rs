//! Real-time scheduling for the time-critical processes (frame source, estimator).
//!
//! On a 2-core ground station shared with other work, a frame's wake-up waits for
//! the scheduler: under load that, not the transport, dominates the tail latency.
//! SCHED_FIFO lets the woken process preempt ordinary work at once. The processes
//! are event driven (they sleep in a WaitSet or on a deadline), so a real-time
//! priority cannot starve the machine unless a bug busy-loops.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::sync::OnceLock;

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

/// The PM QoS request of this process, held open until it exits (closing the file
/// withdraws the request).
static WAKEUP_REQUEST: OnceLock<File> = OnceLock::new();

/// Asks the kernel to keep every idle CPU able to wake within `us` microseconds
/// (PM QoS, /dev/cpu_dma_latency: the request lasts as long as this process). A
/// frame that arrives while the estimator sleeps wakes it through an idle CPU; on
/// a virtual machine a halted vCPU takes about 0.1 ms to come back, a polling one
/// microseconds. Needs write access to the device (root); errors are returned for
/// the caller to log.
pub fn request_wakeup_latency(us: u32) -> Result<(), String> {
    if WAKEUP_REQUEST.get().is_some() {
        return Ok(());
    }
    let mut f = OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")
        .map_err(|e| format!("/dev/cpu_dma_latency: {e}"))?;
    // The device takes the value as a native 32-bit integer.
    let value = i32::try_from(us).unwrap_or(i32::MAX);
    f.write_all(&value.to_ne_bytes())
        .map_err(|e| format!("writing /dev/cpu_dma_latency: {e}"))?;
    let _ = WAKEUP_REQUEST.set(f);
    Ok(())
}

/// Applies `[realtime]` of the config, logging (not failing) when refused.
pub fn apply(cfg: &crate::config::RealtimeConfig, who: &str) {
    if cfg.limit_cpu_wakeup {
        if let Err(e) = request_wakeup_latency(cfg.cpu_wakeup_latency_us) {
            eprintln!("{who}: idle CPUs keep their usual wake-up latency ({e})");
        }
    }
    if cfg.priority == 0 {
        return;
    }
    if let Err(e) = make_realtime(cfg.priority, cfg.lock_memory) {
        eprintln!("{who}: running without real-time scheduling ({e})");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::SystemConfig;

    const SOURCE: &str = "[source]\nkind = \"replay\"\ndir = \"x\"\n";

    #[test]
    fn idle_cpus_are_held_awake_by_default_and_the_config_can_release_them() {
        let c = SystemConfig::from_toml_str(SOURCE, "t").unwrap();
        assert!(c.realtime.limit_cpu_wakeup);
        assert_eq!(c.realtime.cpu_wakeup_latency_us, 0);
        let text =
            format!("{SOURCE}[realtime]\nlimit_cpu_wakeup = false\ncpu_wakeup_latency_us = 50\n");
        let c = SystemConfig::from_toml_str(&text, "t").unwrap();
        assert!(!c.realtime.limit_cpu_wakeup);
        assert_eq!(c.realtime.cpu_wakeup_latency_us, 50);
    }

    #[test]
    fn a_wakeup_request_is_held_or_refused_with_the_reason() {
        match request_wakeup_latency(0) {
            Ok(()) => assert!(WAKEUP_REQUEST.get().is_some()),
            Err(e) => assert!(e.contains("/dev/cpu_dma_latency"), "{e}"),
        }
    }
}
