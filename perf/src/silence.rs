//! A monitor attached to a prefix where nothing runs would print zeros for ever; this
//! says so once, after a grace period, so a mistyped prefix or a stopped set is named
//! instead of looking like an idle pipeline.

/// Seconds without a single frame or pose before the warning.
pub const GRACE_S: f64 = 5.0;

/// See the module documentation.
#[derive(Debug, Clone, Default)]
pub struct SilenceWatch {
    seen: bool,
    warned: bool,
}

impl SilenceWatch {
    /// One reporting interval: `elapsed_s` since the monitor started, `messages` frames
    /// and poses in it. Returns the warning, once, when nothing came within the grace.
    pub fn observe(&mut self, elapsed_s: f64, messages: u64, prefix: &str) -> Option<String> {
        self.seen |= messages > 0;
        if self.seen || self.warned || elapsed_s < GRACE_S {
            return None;
        }
        self.warned = true;
        Some(format!(
            "perf monitor: no frame and no pose on prefix `{prefix}` in {elapsed_s:.0} s: \
             is a process set running with this prefix (`groundstation run` prints it)?"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn warns_once_after_the_grace_and_never_once_something_came() {
        let mut w = SilenceWatch::default();
        assert_eq!(w.observe(1.0, 0, "gs"), None);
        let msg = w.observe(GRACE_S, 0, "gs").expect("warned");
        assert!(msg.contains("`gs`"), "{msg}");
        assert_eq!(w.observe(GRACE_S + 1.0, 0, "gs"), None);
        let mut busy = SilenceWatch::default();
        assert_eq!(busy.observe(1.0, 3, "gs"), None);
        assert_eq!(busy.observe(60.0, 0, "gs"), None);
    }
}
