//! Input hygiene shared by every reference source: who may send (an allow-list of
//! peer addresses), why a datagram or line was dropped (a closed set of reasons
//! with stable log names, counted), and whether a source has gone quiet.
//!
//! The process owns the sockets; it asks [`AllowList::permits`] before parsing,
//! counts every refusal in [`DropCounts`], and polls [`Staleness`] with its own
//! monotonic clock. Nothing here reads a clock.

use std::net::{IpAddr, SocketAddr};

use crate::reference::Source;

/// The peers whose datagrams are accepted. An empty list denies everyone: a
/// forgotten config must fail closed, not open a mocap port to the whole LAN.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct AllowList {
    addrs: Vec<IpAddr>,
}

impl AllowList {
    /// The exact addresses allowed (no CIDR ranges: a mocap server is one host).
    /// IPv4-mapped IPv6 addresses are folded to IPv4 so `::ffff:10.0.0.2`
    /// and `10.0.0.2` are the same peer.
    pub fn new(addrs: impl IntoIterator<Item = IpAddr>) -> Self {
        let mut addrs: Vec<IpAddr> = addrs.into_iter().map(canonical).collect();
        addrs.sort();
        addrs.dedup();
        Self { addrs }
    }

    /// Whether a datagram from `peer` may be parsed. The port is not checked:
    /// servers send from ephemeral ports.
    pub fn permits(&self, peer: SocketAddr) -> bool {
        self.addrs.binary_search(&canonical(peer.ip())).is_ok()
    }

    /// The allowed addresses, sorted.
    pub fn addrs(&self) -> &[IpAddr] {
        &self.addrs
    }
}

fn canonical(ip: IpAddr) -> IpAddr {
    match ip {
        IpAddr::V6(v6) => v6.to_ipv4_mapped().map_or(ip, IpAddr::V4),
        v4 => v4,
    }
}

/// Why an input was dropped. Each reason has a stable snake_case name for logs
/// and metrics; the names are part of the interface, do not rename them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum DropReason {
    /// Shorter than its own headers or declared sizes.
    Truncated,
    /// Longer than any valid message of the protocol.
    Oversized,
    /// An item whose declared size is not the protocol's size for its kind.
    WrongItemSize,
    /// A NaN or infinite number where a measurement was expected.
    NonFinite,
    /// A count field larger than the bytes could possibly hold.
    AbsurdCount,
    /// A body / object the configuration does not know.
    UnknownBody,
    /// An NMEA sentence whose checksum does not match.
    BadChecksum,
    /// A gpsd line that is not the JSON it should be.
    BadJson,
    /// A malformed sentence or datagram not covered by a more specific reason.
    Malformed,
    /// A sender not on the allow-list.
    NotAllowed,
    /// A measurement older than the staleness timeout, or out of order.
    Stale,
    /// A GPS report without a usable fix.
    NoFix,
}

impl DropReason {
    /// Every reason, in a fixed order (the index of [`DropCounts`]).
    pub const ALL: [DropReason; 12] = [
        DropReason::Truncated,
        DropReason::Oversized,
        DropReason::WrongItemSize,
        DropReason::NonFinite,
        DropReason::AbsurdCount,
        DropReason::UnknownBody,
        DropReason::BadChecksum,
        DropReason::BadJson,
        DropReason::Malformed,
        DropReason::NotAllowed,
        DropReason::Stale,
        DropReason::NoFix,
    ];

    /// The stable log name.
    pub const fn name(self) -> &'static str {
        match self {
            DropReason::Truncated => "truncated",
            DropReason::Oversized => "oversized",
            DropReason::WrongItemSize => "wrong_item_size",
            DropReason::NonFinite => "non_finite",
            DropReason::AbsurdCount => "absurd_count",
            DropReason::UnknownBody => "unknown_body",
            DropReason::BadChecksum => "bad_checksum",
            DropReason::BadJson => "bad_json",
            DropReason::Malformed => "malformed",
            DropReason::NotAllowed => "not_allowed",
            DropReason::Stale => "stale",
            DropReason::NoFix => "no_fix",
        }
    }

    const fn index(self) -> usize {
        self as usize
    }
}

impl std::fmt::Display for DropReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A counter per [`DropReason`]; saturating, so a flood cannot wrap it to zero.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DropCounts {
    counts: [u64; DropReason::ALL.len()],
}

impl DropCounts {
    /// Count one drop.
    pub fn record(&mut self, reason: DropReason) {
        self.add(reason, 1);
    }

    /// Count `n` drops (e.g. the non-finite items of one datagram).
    pub fn add(&mut self, reason: DropReason, n: u64) {
        let c = &mut self.counts[reason.index()];
        *c = c.saturating_add(n);
    }

    /// The count for one reason.
    pub fn get(&self, reason: DropReason) -> u64 {
        self.counts[reason.index()]
    }

    /// The sum over all reasons (saturating).
    pub fn total(&self) -> u64 {
        self.counts.iter().fold(0u64, |a, &c| a.saturating_add(c))
    }

    /// `(name, count)` for every reason, in [`DropReason::ALL`] order.
    pub fn iter(&self) -> impl Iterator<Item = (DropReason, u64)> + '_ {
        DropReason::ALL.iter().map(|&r| (r, self.get(r)))
    }
}

/// The last receive time of each source, to tell a live reference from a
/// silent one. Times are the caller's monotonic nanoseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Staleness {
    last_ns: [Option<u64>; Source::ALL.len()],
}

impl Staleness {
    /// Note that `source` delivered a valid reference received at `receive_ns`.
    /// An earlier time than the one held is ignored (receive times are
    /// monotonic; a late call must not make a source look older).
    pub fn mark(&mut self, source: Source, receive_ns: u64) {
        let slot = &mut self.last_ns[source.index()];
        *slot = Some(slot.map_or(receive_ns, |t| t.max(receive_ns)));
    }

    /// The last receive time of `source`, if it ever delivered.
    pub fn last(&self, source: Source) -> Option<u64> {
        self.last_ns[source.index()]
    }

    /// Whether `source` is stale at `now_ns`: never heard from, or silent for
    /// more than `timeout_ns`. A `now_ns` before the last mark (a caller's clock
    /// mix-up) is not stale.
    pub fn is_stale(&self, source: Source, now_ns: u64, timeout_ns: u64) -> bool {
        match self.last(source) {
            None => true,
            Some(t) => now_ns.saturating_sub(t) > timeout_ns,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::{Ipv4Addr, Ipv6Addr};

    fn sa(ip: IpAddr) -> SocketAddr {
        SocketAddr::new(ip, 51001)
    }

    #[test]
    fn empty_allow_list_denies_everyone_including_loopback() {
        let a = AllowList::default();
        assert!(!a.permits(sa(Ipv4Addr::LOCALHOST.into())));
        assert!(!a.permits(sa(Ipv6Addr::LOCALHOST.into())));
    }

    #[test]
    fn allow_list_matches_exact_addresses_and_folds_mapped_v6() {
        let a = AllowList::new([IpAddr::V4(Ipv4Addr::new(10, 0, 0, 2))]);
        assert!(a.permits(sa(Ipv4Addr::new(10, 0, 0, 2).into())));
        assert!(a.permits(sa(Ipv4Addr::new(10, 0, 0, 2).to_ipv6_mapped().into())));
        assert!(!a.permits(sa(Ipv4Addr::new(10, 0, 0, 3).into())));
        assert!(!a.permits(sa(Ipv4Addr::LOCALHOST.into())));
    }

    #[test]
    fn drop_names_are_unique_and_snake_case() {
        let mut names: Vec<&str> = DropReason::ALL.iter().map(|r| r.name()).collect();
        assert!(names
            .iter()
            .all(|n| n.chars().all(|c| c.is_ascii_lowercase() || c == '_')));
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), DropReason::ALL.len());
        for (i, r) in DropReason::ALL.iter().enumerate() {
            assert_eq!(r.index(), i, "ALL must follow declaration order");
        }
    }

    #[test]
    fn drop_counts_are_per_reason_and_saturate() {
        let mut c = DropCounts::default();
        c.record(DropReason::BadChecksum);
        c.record(DropReason::BadChecksum);
        c.add(DropReason::Truncated, u64::MAX);
        c.record(DropReason::Truncated);
        assert_eq!(c.get(DropReason::BadChecksum), 2);
        assert_eq!(c.get(DropReason::Truncated), u64::MAX);
        assert_eq!(c.get(DropReason::BadJson), 0);
        assert_eq!(c.total(), u64::MAX);
    }

    #[test]
    fn staleness_per_source() {
        let mut s = Staleness::default();
        assert!(s.is_stale(Source::Vicon, 0, 1_000));
        s.mark(Source::Vicon, 5_000);
        s.mark(Source::Vicon, 4_000); // late call: ignored
        assert_eq!(s.last(Source::Vicon), Some(5_000));
        assert!(!s.is_stale(Source::Vicon, 6_000, 1_000));
        assert!(s.is_stale(Source::Vicon, 6_001, 1_000));
        assert!(!s.is_stale(Source::Vicon, 10, 1_000), "clock before mark");
        assert!(s.is_stale(Source::Gps, 6_000, 1_000));
    }
}
