//! Service names, all in one place, under a per-process-set prefix.
//!
//! Two process sets on one machine (two ground stations, parallel tests) must never
//! see each other's samples or clean up each other's files. The prefix does both:
//! it starts every service name ("<prefix>/frames") and, through
//! [`Prefix::iceoryx_file_prefix`], every file iceoryx2 creates in /dev/shm and its
//! root directory, so a set's resources can be listed and removed by name.

use std::fmt;

/// Longest prefix accepted: iceoryx2 file names are limited in length and carry a
/// hash after the prefix.
pub const MAX_PREFIX_LEN: usize = 40;

/// The default prefix of the process set when neither config nor command line names one.
pub const DEFAULT_PREFIX: &str = "gs";

/// A validated process-set prefix: 1..=40 of `[A-Za-z0-9_-]`, starting with a letter
/// or digit (it becomes part of file names and service names).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Prefix(String);

/// Why a prefix was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid prefix `{value}`: {why}")]
pub struct PrefixError {
    pub value: String,
    pub why: &'static str,
}

impl Prefix {
    pub fn new(value: &str) -> Result<Self, PrefixError> {
        let err = |why| {
            Err(PrefixError {
                value: value.to_string(),
                why,
            })
        };
        if value.is_empty() {
            return err("it is empty");
        }
        if value.len() > MAX_PREFIX_LEN {
            return err("it is longer than 40 characters");
        }
        if !value
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
        {
            return err("only letters, digits, '_' and '-' are allowed");
        }
        if !value.as_bytes()[0].is_ascii_alphanumeric() {
            return err("it must start with a letter or digit");
        }
        Ok(Self(value.to_string()))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// What every iceoryx2 file of this process set starts with ("gs_<prefix>_"),
    /// so `ls /dev/shm/gs_<prefix>_*` lists exactly this set's shared memory.
    pub fn iceoryx_file_prefix(&self) -> String {
        format!("gs_{}_", self.0)
    }
}

impl Default for Prefix {
    fn default() -> Self {
        Self(DEFAULT_PREFIX.to_string())
    }
}

impl fmt::Display for Prefix {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::str::FromStr for Prefix {
    type Err = PrefixError;
    fn from_str(s: &str) -> Result<Self, PrefixError> {
        Self::new(s)
    }
}

/// The name of every service of one process set.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    /// Frames: `[u8]` payload with a `FrameHeader` user header.
    pub frames: String,
    /// Signalled after each frame is sent.
    pub frames_event: String,
    /// `PoseMsg`, one per processed frame.
    pub poses: String,
    /// Signalled after each pose is sent.
    pub poses_event: String,
    /// `ReferencePose` (motion capture, GPS, truth).
    pub reference: String,
    /// Signalled after each reference pose is sent.
    pub reference_event: String,
    /// `ReferencePose` of a simulated vehicle: where the synthetic camera is.
    pub vehicle: String,
    /// Signalled after each vehicle pose is sent.
    pub vehicle_event: String,
    /// `ReferencePose` of the target in the mocap world, with its velocity: the
    /// moving carrier, as the bridge tracks it (or the simulator knows it).
    pub carrier: String,
    /// Signalled after each carrier state is sent.
    pub carrier_event: String,
    /// Latency summaries of the monitor.
    pub latency: String,
    /// `ControlCommand` of the landing controller.
    pub control: String,
    /// Signalled after each control command is sent.
    pub control_event: String,
}

impl ServiceNames {
    pub fn new(prefix: &Prefix) -> Self {
        let p = prefix.as_str();
        Self {
            frames: format!("{p}/frames"),
            frames_event: format!("{p}/frames/event"),
            poses: format!("{p}/poses"),
            poses_event: format!("{p}/poses/event"),
            reference: format!("{p}/reference"),
            reference_event: format!("{p}/reference/event"),
            vehicle: format!("{p}/vehicle"),
            vehicle_event: format!("{p}/vehicle/event"),
            carrier: format!("{p}/carrier"),
            carrier_event: format!("{p}/carrier/event"),
            latency: format!("{p}/latency"),
            control: format!("{p}/control"),
            control_event: format!("{p}/control/event"),
        }
    }

    /// All names, for listing and removal.
    pub fn all(&self) -> [&str; 13] {
        [
            &self.frames,
            &self.frames_event,
            &self.poses,
            &self.poses_event,
            &self.reference,
            &self.reference_event,
            &self.vehicle,
            &self.vehicle_event,
            &self.carrier,
            &self.carrier_event,
            &self.latency,
            &self.control,
            &self.control_event,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefixes_are_checked() {
        assert!(Prefix::new("gs").is_ok());
        assert!(Prefix::new("test-42_a").is_ok());
        for bad in ["", "-x", "a/b", "a b", "ü", &"x".repeat(41)] {
            assert!(Prefix::new(bad).is_err(), "{bad:?} accepted");
        }
        let e = Prefix::new("a/b").unwrap_err();
        assert!(e.to_string().contains("a/b"));
    }

    #[test]
    fn names_are_distinct_and_carry_the_prefix() {
        let n = ServiceNames::new(&Prefix::new("t1").unwrap());
        let all = n.all();
        for (i, a) in all.iter().enumerate() {
            assert!(a.starts_with("t1/"));
            for b in &all[i + 1..] {
                assert_ne!(a, b);
            }
        }
        assert_eq!(n.frames, "t1/frames");
        assert_eq!(n.poses_event, "t1/poses/event");
        // Two sets never share a name.
        let m = ServiceNames::new(&Prefix::new("t2").unwrap());
        assert!(n.all().iter().all(|a| !m.all().contains(a)));
    }
}
