//! Datagram received to reference published, through the real `bridge` process.
//!
//! Starts the `bridge` binary on a loopback Vicon input, sends it Vicon datagrams at
//! 500 Hz for a few seconds (paced on absolute deadlines), and on the subscriber side
//! (woken by the reference Event service) measures
//! (a) `ReferencePose.publish_ns - receive_ns`: the bridge's own stamps, parse and
//!     compose and send; the bar is p99 <= 100 us;
//! (b) the subscriber's receive time - the sender's send time: end to end, with the
//!     loopback UDP hop and the wake-up of the subscriber.
//! Prints median, p99 and max of each. Both clocks are CLOCK_MONOTONIC of one machine.
//!
//! `cargo bench -p bridge-node --bench hop [-- SECONDS]`

use std::net::{SocketAddr, UdpSocket};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use bridge::vicon::{self, ObjectName, ViconObject};
use hdrhistogram::Histogram;
use shm_config::clock::sleep_until_ns;
use shm_config::{monotonic_ns, Bus, Inlet, LeftoverGuard, Prefix, ReferencePose, ServiceLimits};

const RATE_HZ: u64 = 500;
const PERIOD_S: f64 = 1.0 / RATE_HZ as f64;
/// Datagrams not measured while the bridge and the caches warm up.
const WARMUP: u64 = 250;

fn datagram(k: u32) -> Vec<u8> {
    let s = f64::from(k % 1000) * 1e-3;
    let o = ViconObject {
        name: ObjectName::new("quad").expect("fits"),
        translation_mm: [100.0 + s, 140.0 - s, 900.0],
        euler_xyz_rad: [0.01, -0.02, 0.3 + s],
    };
    let mut v = Vec::new();
    vicon::encode(k, &[o], 0, &mut v).expect("one object");
    v
}

fn print(name: &str, h: &Histogram<u64>) {
    let us = |v: u64| v as f64 / 1e3;
    println!(
        "{name:<44} n {:>6}  median {:>8.1} us  p99 {:>8.1} us  max {:>8.1} us",
        h.len(),
        us(h.value_at_quantile(0.5)),
        us(h.value_at_quantile(0.99)),
        us(h.max())
    );
}

fn main() {
    // `cargo bench` passes `--bench`; a number is the duration in seconds.
    let seconds: f64 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(4.0);
    let n = (seconds * RATE_HZ as f64) as u64 + WARMUP;
    let prefix = Prefix::new(&format!("brhop{}", std::process::id())).expect("prefix");
    let _guard = LeftoverGuard(prefix.clone());
    let port = UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("a free port")
        .port();
    let dir = std::env::temp_dir().join(format!("bridge-hop-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch dir");
    let cfg = dir.join("groundstation.toml");
    std::fs::write(
        &cfg,
        format!(
            "prefix = \"{prefix}\"\n[source]\nkind = \"replay\"\ndir = \"{}\"\n\
             [bridge]\nenabled = true\nreport_period_s = 0\n\
             [bridge.vicon]\nbind = \"127.0.0.1:{port}\"\nallow = [\"127.0.0.1\"]\n\
             vehicle_body = \"quad\"\nframe_period_s = {PERIOD_S}\n\
             target_in_world = {{ position = [0.1, 0.2, 0.0] }}\n",
            dir.display()
        ),
    )
    .expect("config");

    let bus = Bus::new(&prefix, &ServiceLimits::default(), "hop").expect("bus");
    let names = bus.names().clone();
    let refs: Inlet<ReferencePose> = Inlet::new(
        &bus,
        &bus.references().expect("service"),
        Some(&names.reference_event),
    )
    .expect("subscriber");
    let mut child = Command::new(env!("CARGO_BIN_EXE_bridge"))
        .args(["run", "--config"])
        .arg(&cfg)
        .stderr(Stdio::inherit())
        .spawn()
        .expect("starting bridge");

    let to: SocketAddr = format!("127.0.0.1:{port}").parse().expect("addr");
    let sock = UdpSocket::bind("127.0.0.1:0").expect("sender socket");
    // Until the bridge answers.
    let until = Instant::now() + Duration::from_secs(10);
    while refs.newest().is_none() {
        assert!(Instant::now() < until, "the bridge did not publish");
        let _ = sock.send_to(&datagram(0), to);
        std::thread::sleep(Duration::from_millis(20));
    }

    let sent: Arc<Vec<AtomicU64>> = Arc::new((0..=n).map(|_| AtomicU64::new(0)).collect());
    let done = Arc::new(AtomicBool::new(false));
    let sender = {
        let (sent, done) = (Arc::clone(&sent), Arc::clone(&done));
        std::thread::spawn(move || {
            let dgs: Vec<Vec<u8>> = (1..=n as u32).map(datagram).collect();
            let period_ns = 1_000_000_000 / RATE_HZ;
            let start = monotonic_ns() + 10_000_000;
            for (i, dg) in dgs.iter().enumerate() {
                sleep_until_ns(start + i as u64 * period_ns);
                sent[i + 1].store(monotonic_ns(), Ordering::Release);
                let _ = sock.send_to(dg, to);
            }
            std::thread::sleep(Duration::from_millis(200));
            done.store(true, Ordering::Release);
        })
    };

    let new_hist = || Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3).expect("bounds");
    let (mut own, mut e2e) = (new_hist(), new_hist());
    let listener = refs.listener().expect("listener");
    while !done.load(Ordering::Acquire) {
        let _ = listener.timed_wait(|_| {}, Duration::from_millis(10));
        refs.drain(|r| {
            let now = monotonic_ns();
            let k = (r.sensor_t_ns as f64 / (PERIOD_S * 1e9)).round() as u64;
            if k <= WARMUP || k > n {
                return;
            }
            let _ = own.record(r.publish_ns.saturating_sub(r.receive_ns).max(1));
            let s = sent[k as usize].load(Ordering::Acquire);
            if s > 0 {
                let _ = e2e.record(now.saturating_sub(s).max(1));
            }
        });
    }
    sender.join().expect("sender");
    // SAFETY: kill(2) on the child this benchmark started.
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
    }
    let _ = child.wait();
    drop(refs);
    drop(bus);
    let _ = std::fs::remove_dir_all(&dir);

    println!(
        "bridge hop, Vicon at {RATE_HZ} Hz over loopback, {} datagrams measured ({} sent):",
        n - WARMUP,
        n
    );
    print("(a) receive_ns -> publish_ns (bridge stamps)", &own);
    print("(b) sender send -> subscriber receive", &e2e);
    let p99 = own.value_at_quantile(0.99) as f64 / 1e3;
    println!(
        "bar: (a) p99 <= 100 us: {} ({p99:.1} us)",
        if p99 <= 100.0 { "met" } else { "NOT met" }
    );
}
