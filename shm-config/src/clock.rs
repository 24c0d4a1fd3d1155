//! The one clock of the process set: CLOCK_MONOTONIC in nanoseconds.
//!
//! Every stage stamp in the messages uses it, so stamps taken in different processes
//! on one machine subtract meaningfully (a `std::time::Instant` cannot be sent to
//! another process). It never jumps with NTP or the wall clock.

/// Nanoseconds on CLOCK_MONOTONIC (since an arbitrary point, typically boot).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    if rc != 0 {
        return 0;
    }
    (ts.tv_sec as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(ts.tv_nsec as u64)
}

/// Sleeps until the monotonic clock reads `deadline_ns` (absolute, so pacing never
/// accumulates the error of relative sleeps). Returns at once if it already passed.
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: valid timespec; a null remainder is allowed with TIMER_ABSTIME.
    // An EINTR return (a signal such as SIGTERM arrived) is deliberately not retried:
    // the caller checks for a termination request and decides.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_never_goes_back_and_sleep_reaches_its_deadline() {
        let a = monotonic_ns();
        assert!(a > 0);
        let deadline = a + 2_000_000;
        sleep_until_ns(deadline);
        let b = monotonic_ns();
        assert!(b >= deadline, "woke {} ns early", deadline - b);
        // Agrees with std's monotonic Instant on the elapsed time scale (Linux).
        let i = std::time::Instant::now();
        let c = monotonic_ns();
        sleep_until_ns(c + 1_000_000);
        assert!(i.elapsed().as_nanos() as u64 >= 1_000_000);
    }
}
