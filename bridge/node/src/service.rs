//! The `bridge` process loop: every configured input on one thread, woken by `mio`
//! the moment a datagram or bytes arrive, parsed and published before the next read
//! (one thread, no queue: the receive-to-publish latency is the parse itself).
//!
//! Every refusal is counted by reason (the library's [`DropReason`]); a silent source
//! is flagged stale after `bridge.stale_timeout_ms` and flagged again when it resumes.
//! TCP sources (gpsd, NMEA servers) reconnect every second while they are down.

use std::fs::File;
use std::io::{ErrorKind, Read, Write};
use std::net::SocketAddr;
use std::os::fd::AsRawFd;
use std::time::{Duration, Instant};

use anyhow::Context;
use bridge::gpsd::{GpsdFixBuilder, WATCH_COMMAND};
use bridge::lines::LineBuffer;
use bridge::natnet::{NatNetAdapter, NatNetUpdate};
use bridge::nmea::NmeaFixBuilder;
use bridge::tracker::{MocapTracker, Tracked};
use bridge::vicon::{self, ViconFrame};
use bridge::{AllowList, DropCounts, DropReason, Source, Staleness};
use mio::net::{TcpStream, UdpSocket};
use mio::unix::SourceFd;
use mio::{Events, Interest, Poll, Token};
use shm_config::config::{GpsLink, MocapInput};
use shm_config::{monotonic_ns, Bus, Prefix, SystemConfig};

use crate::outlet::Publisher;
use crate::rig;

const VICON: Token = Token(0);
const NATNET: Token = Token(1);
const GPS: Token = Token(2);
/// Longest gpsd JSON line taken (a SKY report with many satellites is a few kB).
const MAX_LINE: usize = bridge::gpsd::MAX_LINE_LEN;

/// A motion-capture input: its socket, who may send, how it is decoded.
struct Mocap {
    socket: UdpSocket,
    allow: AllowList,
    tracker: MocapTracker,
    frame_period_s: f64,
}

impl Mocap {
    fn open(m: &MocapInput, source: Source, poll: &Poll, token: Token) -> anyhow::Result<Self> {
        let mut socket = UdpSocket::bind(m.bind)
            .with_context(|| format!("bridge.{}: binding {}", source.name(), m.bind))?;
        poll.registry()
            .register(&mut socket, token, Interest::READABLE)?;
        Ok(Self {
            socket,
            allow: AllowList::new(m.allow.iter().copied()),
            tracker: rig::tracker(source, m),
            frame_period_s: m.frame_period_s,
        })
    }
}

/// What one read of a mocap socket gave.
enum Datagram {
    /// Nothing more to read now.
    Drained,
    /// From a peer off the allow-list: dropped and counted.
    Refused,
    /// This many bytes in the buffer, received at this time.
    Bytes(usize, u64),
}

impl Mocap {
    /// The next datagram, stamped on arrival and checked against the allow-list.
    fn next(&self, buf: &mut [u8], counters: &mut Counters) -> Datagram {
        let Ok((n, peer)) = self.socket.recv_from(buf) else {
            return Datagram::Drained;
        };
        let now = monotonic_ns();
        counters.datagrams += 1;
        if !self.allow.permits(peer) {
            counters.drops.record(DropReason::NotAllowed);
            return Datagram::Refused;
        }
        Datagram::Bytes(n, now)
    }
}

/// How GPS bytes arrive.
enum GpsPort {
    Udp(UdpSocket, AllowList),
    Tcp {
        address: SocketAddr,
        stream: Option<TcpStream>,
        retry_at: Instant,
        gpsd: bool,
    },
    Serial(File),
}

/// A GPS input: its port, its line splitter and fix builders.
struct Gps {
    port: GpsPort,
    lines: LineBuffer,
    nmea: NmeaFixBuilder,
    gpsd: GpsdFixBuilder,
    rig: bridge::frames::GpsRig,
}

/// Counts a decoded mocap frame's refusals and hands on what it gave. Bodies dropped
/// for a NaN count as `non_finite`; when that leaves the frame without the vehicle,
/// the tracker's `unknown_body` is not counted as well (one datagram, one reason).
fn count_frame(
    drops: &mut DropCounts,
    non_finite: u32,
    tracked: Result<Tracked, DropReason>,
) -> Option<Tracked> {
    drops.add(DropReason::NonFinite, u64::from(non_finite));
    match tracked {
        Ok(t) => Some(t),
        Err(DropReason::UnknownBody) if non_finite > 0 => None,
        Err(reason) => {
            drops.record(reason);
            None
        }
    }
}

/// Counts of a run, for the periodic report and the exit line.
#[derive(Debug, Default)]
pub struct Counters {
    pub datagrams: u64,
    pub drops: DropCounts,
}

/// Everything the loop owns.
struct Bridge {
    vicon: Option<Mocap>,
    natnet: Option<(Mocap, NatNetAdapter)>,
    gps: Option<Gps>,
    publisher: Publisher,
    counters: Counters,
    staleness: Staleness,
    stale: [bool; 3],
    buf: Vec<u8>,
    vicon_frame: ViconFrame,
}

/// Runs until SIGINT/SIGTERM; returns the counters.
pub fn run(cfg: &SystemConfig, prefix: &Prefix) -> anyhow::Result<(Counters, Publisher)> {
    let b = &cfg.bridge;
    let mut poll = Poll::new().context("creating the poller")?;
    let vicon = match &b.vicon {
        Some(m) => Some(Mocap::open(m, Source::Vicon, &poll, VICON)?),
        None => None,
    };
    let natnet = match &b.optitrack {
        Some(m) => Some((
            Mocap::open(m, Source::OptiTrack, &poll, NATNET)?,
            rig::natnet(m)?,
        )),
        None => None,
    };
    let gps = match &b.gps {
        Some(g) => Some(Gps {
            port: open_gps(&g.link, &poll)?,
            lines: LineBuffer::new(MAX_LINE),
            nmea: NmeaFixBuilder::new(),
            gpsd: GpsdFixBuilder::new(),
            rig: rig::gps(g),
        }),
        None => None,
    };
    let bus = Bus::new(prefix, &cfg.services, "bridge").context("opening the bus")?;
    let mut me = Bridge {
        vicon,
        natnet,
        gps,
        publisher: Publisher::new(&bus, b.publish_reference)?,
        counters: Counters::default(),
        staleness: Staleness::default(),
        stale: [false; 3],
        buf: vec![0u8; 65_536],
        vicon_frame: ViconFrame::default(),
    };
    let timeout_ns = b.stale_timeout_ms * 1_000_000;
    let started = monotonic_ns();
    let mut events = Events::with_capacity(16);
    let mut last_report = Instant::now();
    loop {
        match poll.poll(&mut events, Some(Duration::from_millis(20))) {
            Ok(()) => {}
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(e).context("polling the inputs"),
        }
        for ev in events.iter() {
            match ev.token() {
                VICON => me.read_vicon(),
                NATNET => me.read_natnet(),
                GPS => me.read_gps(&poll),
                _ => {}
            }
        }
        if let Some(g) = me.gps.as_mut() {
            reconnect(&mut g.port, &mut g.lines, &poll);
        }
        me.check_staleness(monotonic_ns(), started, timeout_ns);
        if b.report_period_s > 0.0 && last_report.elapsed().as_secs_f64() >= b.report_period_s {
            last_report = Instant::now();
            eprintln!("{}", report(&me.counters, &me.publisher));
        }
        // SIGINT/SIGTERM: the node reports the termination request.
        if bus.node().wait(Duration::ZERO).is_err() {
            break;
        }
    }
    Ok((me.counters, me.publisher))
}

fn open_gps(link: &GpsLink, poll: &Poll) -> anyhow::Result<GpsPort> {
    Ok(match link {
        GpsLink::NmeaUdp { bind, allow } => {
            let mut s =
                UdpSocket::bind(*bind).with_context(|| format!("bridge.gps: binding {bind}"))?;
            poll.registry().register(&mut s, GPS, Interest::READABLE)?;
            GpsPort::Udp(s, AllowList::new(allow.iter().copied()))
        }
        GpsLink::Gpsd { address } | GpsLink::NmeaTcp { address } => GpsPort::Tcp {
            address: *address,
            stream: None,
            retry_at: Instant::now(),
            gpsd: matches!(link, GpsLink::Gpsd { .. }),
        },
        GpsLink::NmeaSerial { device } => {
            use std::os::unix::fs::OpenOptionsExt;
            let f = std::fs::OpenOptions::new()
                .read(true)
                .custom_flags(libc_nonblock())
                .open(device)
                .with_context(|| format!("bridge.gps: opening {}", device.display()))?;
            poll.registry()
                .register(&mut SourceFd(&f.as_raw_fd()), GPS, Interest::READABLE)?;
            GpsPort::Serial(f)
        }
    })
}

/// O_NONBLOCK | O_NOCTTY: a serial port must neither block the loop nor become the
/// process's controlling terminal.
fn libc_nonblock() -> i32 {
    0o4000 | 0o400
}

/// (Re)connects a TCP GPS source that is down, at most once a second.
fn reconnect(port: &mut GpsPort, lines: &mut LineBuffer, poll: &Poll) {
    let GpsPort::Tcp {
        address,
        stream,
        retry_at,
        gpsd,
    } = port
    else {
        return;
    };
    if stream.is_some() || Instant::now() < *retry_at {
        return;
    }
    *retry_at = Instant::now() + Duration::from_secs(1);
    // A blocking connect on loopback or the LAN takes microseconds to fail or succeed;
    // the bounded timeout keeps a black-holed address from stalling the mocap inputs.
    let Ok(std_stream) = std::net::TcpStream::connect_timeout(address, Duration::from_millis(50))
    else {
        return;
    };
    if *gpsd {
        let mut s = &std_stream;
        if s.write_all(WATCH_COMMAND.as_bytes()).is_err() {
            return;
        }
    }
    if std_stream.set_nonblocking(true).is_err() {
        return;
    }
    let mut s = TcpStream::from_std(std_stream);
    if poll
        .registry()
        .register(&mut s, GPS, Interest::READABLE)
        .is_ok()
    {
        lines.reset();
        *stream = Some(s);
    }
}

impl Bridge {
    fn published(&mut self, t: Tracked, period: f64) {
        if let Some(r) = t.reference {
            self.publisher.reference(&r, period);
        }
        if let Some(c) = t.carrier {
            self.publisher.carrier(&c, period);
        }
    }

    fn read_vicon(&mut self) {
        loop {
            let Some(m) = self.vicon.as_mut() else { return };
            let (n, now) = match m.next(&mut self.buf, &mut self.counters) {
                Datagram::Drained => return,
                Datagram::Refused => continue,
                Datagram::Bytes(n, now) => (n, now),
            };
            if let Err(e) = vicon::decode_into(&self.buf[..n], &mut self.vicon_frame) {
                self.counters.drops.record(e.reason());
                continue;
            }
            // Only a well-formed datagram from an allowed peer keeps the source fresh:
            // a sender of garbage is as good as a silent one.
            self.staleness.mark(Source::Vicon, now);
            let f = &self.vicon_frame;
            let period = m.frame_period_s;
            let tracked = m.tracker.on_vicon(f, now);
            if let Some(t) = count_frame(&mut self.counters.drops, f.non_finite, tracked) {
                self.published(t, period);
            }
        }
    }

    fn read_natnet(&mut self) {
        loop {
            let Some((m, adapter)) = self.natnet.as_mut() else {
                return;
            };
            let (n, now) = match m.next(&mut self.buf, &mut self.counters) {
                Datagram::Drained => return,
                Datagram::Refused => continue,
                Datagram::Bytes(n, now) => (n, now),
            };
            let frame = match adapter.ingest(&self.buf[..n]) {
                Ok(NatNetUpdate::Frame(f)) => f,
                Ok(_) => {
                    self.staleness.mark(Source::OptiTrack, now);
                    continue;
                }
                Err(e) => {
                    self.counters.drops.record(e.reason());
                    continue;
                }
            };
            self.staleness.mark(Source::OptiTrack, now);
            let period = m.frame_period_s;
            let tracked = m.tracker.on_natnet(&frame, now);
            if let Some(t) = count_frame(&mut self.counters.drops, frame.non_finite, tracked) {
                self.published(t, period);
            }
        }
    }

    fn read_gps(&mut self, poll: &Poll) {
        let Some(g) = self.gps.as_mut() else { return };
        loop {
            let read = match &mut g.port {
                GpsPort::Udp(s, allow) => match s.recv_from(&mut self.buf) {
                    Ok((n, peer)) if allow.permits(peer) => Ok(n),
                    Ok(_) => {
                        self.counters.drops.record(DropReason::NotAllowed);
                        continue;
                    }
                    Err(e) => Err(e),
                },
                GpsPort::Tcp { stream: None, .. } => return,
                GpsPort::Tcp {
                    stream: Some(s), ..
                } => s.read(&mut self.buf),
                GpsPort::Serial(f) => f.read(&mut self.buf),
            };
            let n = match read {
                Ok(0) => {
                    // The peer closed: drop the stream, reconnect later.
                    if let GpsPort::Tcp { stream, .. } = &mut g.port {
                        if let Some(mut s) = stream.take() {
                            let _ = poll.registry().deregister(&mut s);
                        }
                    }
                    return;
                }
                Ok(n) => n,
                Err(e) if e.kind() == ErrorKind::WouldBlock => return,
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(_) => {
                    if let GpsPort::Tcp { stream, .. } = &mut g.port {
                        stream.take();
                    }
                    return;
                }
            };
            let now = monotonic_ns();
            self.counters.datagrams += 1;
            self.staleness.mark(Source::Gps, now);
            let gpsd = matches!(g.port, GpsPort::Tcp { gpsd: true, .. });
            let before = g.lines.oversized;
            let (nmea, gpsd_b, rig, drops, publisher) = (
                &mut g.nmea,
                &mut g.gpsd,
                &g.rig,
                &mut self.counters.drops,
                &mut self.publisher,
            );
            g.lines.push(&self.buf[..n], |line| {
                let fix = if gpsd {
                    gpsd_b.push(line).map_err(|e| e.reason())
                } else {
                    nmea.push(line).map_err(|e| e.reason())
                };
                match fix {
                    Ok(Some(fix)) => match rig.reference(&fix, None, now) {
                        Ok(r) => publisher.reference(&r, 0.0),
                        Err(e) => drops.record(e.reason()),
                    },
                    Ok(None) => {}
                    Err(reason) => drops.record(reason),
                }
            });
            let oversized = g.lines.oversized - before;
            self.counters.drops.add(DropReason::Oversized, oversized);
        }
    }

    fn check_staleness(&mut self, now: u64, started: u64, timeout_ns: u64) {
        let configured = [
            self.vicon.is_some(),
            self.natnet.is_some(),
            self.gps.is_some(),
        ];
        for (i, source) in Source::ALL.into_iter().enumerate() {
            if !configured[i] {
                continue;
            }
            // A source never heard from counts from the bridge's start.
            let stale = match self.staleness.last(source) {
                Some(_) => self.staleness.is_stale(source, now, timeout_ns),
                None => now.saturating_sub(started) > timeout_ns,
            };
            if stale != self.stale[i] {
                self.stale[i] = stale;
                if stale {
                    self.counters.drops.record(DropReason::Stale);
                    eprintln!(
                        "bridge: {} is stale: nothing for {} ms (its references stop)",
                        source.name(),
                        timeout_ns / 1_000_000
                    );
                } else {
                    eprintln!("bridge: {} resumed", source.name());
                }
            }
        }
    }
}

/// One line of counters and the receive->publish latency.
pub fn report(c: &Counters, p: &Publisher) -> String {
    let drops: Vec<String> = c
        .drops
        .iter()
        .filter(|(_, n)| *n > 0)
        .map(|(r, n)| format!("{} {n}", r.name()))
        .collect();
    let h = &p.latency_ns;
    let us = |q: f64| h.value_at_quantile(q) as f64 / 1e3;
    format!(
        "bridge: {} datagrams, {} published, receive->publish p50 {:.1} us p99 {:.1} us max {:.1} us; dropped: {}",
        c.datagrams,
        p.published,
        us(0.5),
        us(0.99),
        h.max() as f64 / 1e3,
        if drops.is_empty() { "none".to_string() } else { drops.join(", ") }
    )
}
