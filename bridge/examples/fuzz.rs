//! Throws N random and mutated packets (default 10 000 000) at every parser of
//! the bridge and counts panics (caught with `catch_unwind`), accepted and
//! refused inputs, and the rate.
//!
//! `cargo run -p bridge --release --example fuzz -- [N]`

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Instant;

use bridge::gpsd::GpsdFixBuilder;
use bridge::natnet::{NatNetAdapter, UpAxis};
use bridge::nmea::NmeaFixBuilder;
use bridge::vicon::{self, ObjectName, ViconFrame, ViconObject};
use natnet::{PlannedBody, SyntheticServer, Version};

/// xorshift64*: fast, good enough to pick bytes.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Half the time random bytes, half a seed with a few bytes changed, inserted,
/// removed, or cut.
fn make_input(rng: &mut Rng, seeds: &[Vec<u8>], buf: &mut Vec<u8>) {
    buf.clear();
    if rng.next() & 1 == 0 {
        let n = rng.below(300);
        buf.extend((0..n).map(|_| rng.next() as u8));
        return;
    }
    buf.extend_from_slice(&seeds[rng.below(seeds.len())]);
    for _ in 0..1 + rng.below(4) {
        let len = buf.len();
        match rng.below(5) {
            0 | 1 if len > 0 => {
                let i = rng.below(len);
                buf[i] = rng.next() as u8;
            }
            2 => {
                let i = rng.below(len + 1);
                buf.insert(i, rng.next() as u8);
            }
            3 if len > 0 => {
                buf.remove(rng.below(len));
            }
            _ => buf.truncate(rng.below(len + 1)),
        }
    }
}

struct Tally {
    ok: u64,
    err: u64,
    panics: u64,
}

fn run(name: &str, n: u64, seeds: &[Vec<u8>], mut parse: impl FnMut(&[u8]) -> bool) {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15 ^ name.len() as u64);
    let mut buf = Vec::with_capacity(4096);
    let mut t = Tally {
        ok: 0,
        err: 0,
        panics: 0,
    };
    let start = Instant::now();
    for _ in 0..n {
        make_input(&mut rng, seeds, &mut buf);
        match catch_unwind(AssertUnwindSafe(|| parse(&buf))) {
            Ok(true) => t.ok += 1,
            Ok(false) => t.err += 1,
            Err(_) => t.panics += 1,
        }
    }
    let s = start.elapsed().as_secs_f64();
    println!(
        "{name:7} inputs {n:>10}  accepted {:>10}  refused {:>10}  panics {:>3}  {:.2} M inputs/s",
        t.ok,
        t.err,
        t.panics,
        n as f64 / s / 1e6
    );
}

fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .and_then(|a| a.replace('_', "").parse().ok())
        .unwrap_or(10_000_000);
    std::panic::set_hook(Box::new(|_| {})); // counted, not printed

    let name = |s| ObjectName::new(s).expect("seed names fit");
    let objs = [
        ViconObject {
            name: name("drone"),
            translation_mm: [1.0, 2.0, 3.0],
            euler_xyz_rad: [0.1, 0.2, 0.3],
        },
        ViconObject {
            name: name("carrier"),
            translation_mm: [-1.0, 0.0, 9.0],
            euler_xyz_rad: [0.0; 3],
        },
    ];
    let mut vicon_seeds = Vec::new();
    for (k, pad) in [(1, 0), (2, 16)] {
        let mut v = Vec::new();
        let _ = vicon::encode(7, &objs[..k], pad, &mut v);
        vicon_seeds.push(v);
    }
    let mut frame = ViconFrame::default();
    run("vicon", n, &vicon_seeds, |b| {
        vicon::decode_into(b, &mut frame).is_ok()
    });

    let server = SyntheticServer::new(Version::V4_1, 1_000_000);
    let natnet_seeds: Vec<Vec<u8>> = [1usize, 3]
        .iter()
        .filter_map(|&k| {
            let bodies: Vec<PlannedBody> = (0..k)
                .map(|i| PlannedBody::tracked(i as i32, [0.1, 0.2, 0.3], [0.0, 0.0, 0.0, 1.0]))
                .collect();
            server.datagram(9, 0.5, &bodies).ok()
        })
        .collect();
    if let Ok(mut adapter) = NatNetAdapter::new(Version::V4_1, UpAxis::Y) {
        run("natnet", n, &natnet_seeds, |b| adapter.ingest(b).is_ok());
    }

    let nmea_seeds: Vec<Vec<u8>> = [
        "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47",
        "$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A",
        "$GPGST,172814.0,0.006,0.023,0.020,273.6,0.023,0.020,0.031*6A",
    ]
    .iter()
    .map(|s| s.as_bytes().to_vec())
    .collect();
    // Every other input gets a correct checksum, so mutations reach the
    // sentence parsers and not only the checksum check.
    let mut nmea = NmeaFixBuilder::new();
    let mut fix_sum = false;
    let mut line = Vec::with_capacity(256);
    run("nmea", n, &nmea_seeds, |b| {
        fix_sum = !fix_sum;
        line.clear();
        line.extend_from_slice(b);
        if let (true, Some(star)) = (
            fix_sum && b.first() == Some(&b'$'),
            b.iter().rposition(|&c| c == b'*'),
        ) {
            let x = b[1..star].iter().fold(0u8, |a, &c| a ^ c);
            line.truncate(star + 1);
            line.extend_from_slice(format!("{x:02X}").as_bytes());
        }
        nmea.push(&line).is_ok()
    });

    let gpsd_seeds: Vec<Vec<u8>> = [
        r#"{"class":"TPV","device":"/dev/ttyACM0","status":2,"mode":3,"time":"2024-03-05T10:20:30.000Z","lat":42.36,"lon":-71.05,"altHAE":35.2,"altMSL":66.1,"geoidSep":-30.9,"epx":2.1,"epy":2.5,"epv":4.8}"#,
        r#"{"class":"SKY","device":"/dev/ttyACM0","time":"2024-03-05T10:20:30.000Z","hdop":1.1,"uSat":12,"satellites":[{"PRN":1,"el":45.0,"az":120.0,"ss":38.0,"used":true}]}"#,
        r#"{"class":"GST","device":"/dev/ttyACM0","time":"2024-03-05T10:20:30.000Z","rms":1.2,"lat":0.018,"lon":0.014,"alt":0.031}"#,
    ]
    .iter()
    .map(|s| s.as_bytes().to_vec())
    .collect();
    let mut gpsd = GpsdFixBuilder::new();
    run("gpsd", n, &gpsd_seeds, |b| gpsd.push(b).is_ok());
}
