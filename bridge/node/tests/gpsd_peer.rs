//! The `bridge` process on a real gpsd: `gpsfake` replays an NMEA log written here
//! into gpsd, which serves its JSON on a loopback TCP port; the bridge's positions in
//! T equal the log's fixes brought into T by pymap3d (geodetic to ENU) and the
//! heading rotation in Python, independent of the bridge's geodesy.
//!
//! Needs Debian's `gpsd`, `gpsd-clients` (gpsfake), `python3-gps` and pymap3d; skipped
//! with a message without them. gpsfake ignores SIGTERM, so it runs in its own process
//! group; the guard interrupts it (it then stops and reaps its gpsd), killing the
//! group if that fails.

mod common;

use std::net::{SocketAddr, TcpStream};
use std::os::unix::process::CommandExt;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::*;
use shm_config::{LeftoverGuard, ReferenceSource, REF_POSITION_ONLY};

const ORIGIN: [f64; 3] = [42.3610, -71.0572, -12.0];
const HEADING_DEG: f64 = 30.0;
const FIXES: usize = 20;
/// Seconds of day of the first fix (10:20:30).
const T0_S: u64 = (10 * 60 + 20) * 60 + 30;
const GEOID_SEP: f64 = -30.9;

/// gpsfake's process group, killed and reaped on drop.
struct Gpsfake(Child);

impl Drop for Gpsfake {
    fn drop(&mut self) {
        let group = -(self.0.id() as libc::pid_t);
        // SIGINT: gpsfake stops its gpsd and reaps it (it ignores SIGTERM); SIGKILL to
        // the whole group only if it has not ended within 3 s.
        // SAFETY: kill(2) on the process group this test created (gpsfake leads it).
        unsafe {
            libc::kill(group, libc::SIGINT);
        }
        let until = Instant::now() + Duration::from_secs(3);
        while matches!(self.0.try_wait(), Ok(None)) && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(20));
        }
        // SAFETY: as above; harmless if the group is gone.
        unsafe {
            libc::kill(group, libc::SIGKILL);
        }
        let _ = self.0.wait();
        let _ = std::fs::remove_file(format!("/tmp/gpsfake-{}.sock", self.0.id()));
    }
}

fn nmea(body: &str) -> String {
    let sum = body.bytes().fold(0u8, |a, b| a ^ b);
    format!("${body}*{sum:02X}\r\n")
}

/// `ddmm.mmmmmm` / `dddmm.mmmmmm` and the hemisphere; and the value the text says.
fn degrees_minutes(v: f64, lat: bool) -> (String, char, f64) {
    let a = v.abs();
    let d = a.trunc();
    let m = format!("{:09.6}", (a - d) * 60.0);
    let text = if lat {
        format!("{:02}{m}", d as u32)
    } else {
        format!("{:03}{m}", d as u32)
    };
    let hemi = match (lat, v >= 0.0) {
        (true, true) => 'N',
        (true, false) => 'S',
        (false, true) => 'E',
        (false, false) => 'W',
    };
    let exact = (d + m.parse::<f64>().unwrap() / 60.0).copysign(v);
    (text, hemi, exact)
}

/// The log (GGA + RMC a fix) and each fix's (lat, lon, ellipsoid height) as written.
fn log() -> (String, Vec<[f64; 3]>) {
    let mut text = String::new();
    let mut fixes = Vec::new();
    for k in 0..FIXES {
        let s = k as f64;
        let (la, ns, lat) = degrees_minutes(ORIGIN[0] + 2.0e-6 * s + 1e-5, true);
        let (lo, ew, lon) = degrees_minutes(ORIGIN[1] - 3.0e-6 * s + 2e-5, false);
        let alt_msl = 20.0 + 0.5 * s;
        let t = format!("1020{:02}.00", 30 + k);
        text += &nmea(&format!(
            "GPGGA,{t},{la},{ns},{lo},{ew},1,09,0.8,{alt_msl:.1},M,{GEOID_SEP:.1},M,,"
        ));
        text += &nmea(&format!(
            "GPRMC,{t},A,{la},{ns},{lo},{ew},0.0,0.0,050324,,,A"
        ));
        fixes.push([lat, lon, alt_msl + GEOID_SEP]);
    }
    (text, fixes)
}

/// The fixes in T: pymap3d's ENU about the origin, X at the heading from north.
fn expected_in_t(fixes: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let pts = fixes
        .iter()
        .map(|f| format!("{:.12},{:.12},{:.6}", f[0], f[1], f[2]))
        .collect::<Vec<_>>()
        .join(";");
    let code = r#"
import math, sys, pymap3d
lat0, lon0, h0, hd = map(float, sys.argv[1:5])
b = math.radians(hd)
for p in sys.argv[5].split(";"):
    lat, lon, h = map(float, p.split(","))
    e, n, u = pymap3d.geodetic2enu(lat, lon, h, lat0, lon0, h0)
    # X_T = (sin b, cos b, 0) in ENU, Z_T = up, Y_T = Z_T x X_T = (-cos b, sin b, 0).
    print(e * math.sin(b) + n * math.cos(b), -e * math.cos(b) + n * math.sin(b), u)
"#;
    let out = Command::new("python3")
        .arg("-c")
        .arg(code)
        .args(ORIGIN.map(|v| v.to_string()))
        .arg(HEADING_DEG.to_string())
        .arg(pts)
        .output()
        .expect("python3");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        })
        .collect()
}

fn have_gpsfake() -> bool {
    Command::new("gpsfake")
        .arg("-h")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

#[test]
fn gpsd_fixes_are_positions_in_t() {
    // gpsfake runs on the system python3 with python3-gps; pymap3d is for the truth.
    if !have_gpsfake() {
        eprintln!(
            "SKIPPED gpsd_fixes_are_positions_in_t: no working gpsfake \
             (apt-get install -y gpsd gpsd-clients python3-gps)"
        );
        return;
    }
    if !python_has(&["pymap3d"]) {
        eprintln!(
            "SKIPPED gpsd_fixes_are_positions_in_t: python3 lacks pymap3d (pip install pymap3d)"
        );
        return;
    }
    let prefix = unique_prefix("gps");
    let _guard = LeftoverGuard(prefix.clone());
    let scratch = scratch("gpsd");
    let (text, fixes) = log();
    let expected = expected_in_t(&fixes);
    assert_eq!(expected.len(), FIXES);
    let log_path = scratch.0.join("fixes.nmea");
    std::fs::write(&log_path, text).unwrap();

    let port = free_tcp_port();
    // -n: gpsd reads the log without waiting for a client; -1: once; -c: 0.05 s a
    // sentence; -P: gpsd's client port (loopback only); -q: quiet.
    let _fake = Gpsfake(
        Command::new("gpsfake")
            .args(["-q", "-n", "-1", "-c", "0.05", "-P", &port.to_string()])
            .arg(&log_path)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .process_group(0)
            .spawn()
            .expect("starting gpsfake"),
    );
    let gpsd: SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
    let until = Instant::now() + Duration::from_secs(10);
    while TcpStream::connect_timeout(&gpsd, Duration::from_millis(100)).is_err() {
        assert!(Instant::now() < until, "gpsd did not listen on {gpsd}");
        std::thread::sleep(Duration::from_millis(20));
    }

    let body = format!(
        "[bridge]\nenabled = true\nreport_period_s = 0\nstale_timeout_ms = 5000\n\
         [bridge.gps]\nlink = {{ kind = \"gpsd\", address = \"{gpsd}\" }}\n\
         origin = {ORIGIN:?}\nheading_deg = {HEADING_DEG:?}\n"
    );
    let cfg = write_config(&scratch.0, &prefix, &body);
    let watch = RefWatch::new(&prefix);
    let bridge = BridgeProc::start(&["run"], &cfg);
    let mut got = Vec::new();
    // The log lasts 2 s; the last fix's time says it is through.
    let last_ns = (T0_S + FIXES as u64 - 1) * 1_000_000_000;
    watch.collect_until(&mut got, Duration::from_secs(8), |v| {
        v.iter().any(|r| r.sensor_t_ns == last_ns)
    });
    let (status, lines) = bridge.stop();
    drop(watch);
    assert!(status.success(), "bridge: {status}, {lines:#?}");

    let mut matched = std::collections::BTreeSet::new();
    let mut worst: f64 = 0.0;
    for r in &got {
        assert_eq!(r.source, ReferenceSource::Gps as u32);
        assert_ne!(r.flags & REF_POSITION_ONLY, 0, "no attitude from GPS alone");
        assert_eq!(r.fix, 1, "GGA quality 1");
        let k = if r.sensor_t_ns > 0 {
            let s = (r.sensor_t_ns as f64 / 1e9).round() as u64;
            assert!((T0_S..T0_S + FIXES as u64).contains(&s), "time {s}");
            (s - T0_S) as usize
        } else {
            // gpsd's first TPV of a device may lack the time: the nearest fix.
            (0..FIXES)
                .min_by(|&a, &b| {
                    dist(r.position, expected[a]).total_cmp(&dist(r.position, expected[b]))
                })
                .unwrap()
        };
        let d = dist(r.position, expected[k]);
        assert!(
            d < 2e-3,
            "fix {k}: {:?} vs {:?} ({d} m)",
            r.position,
            expected[k]
        );
        worst = worst.max(d);
        matched.insert(k);
    }
    eprintln!(
        "gpsd: {} references, fixes {matched:?} matched, worst {:.2} mm",
        got.len(),
        worst * 1e3
    );
    assert!(
        matched.len() >= FIXES / 2,
        "only fixes {matched:?} came through; bridge said {lines:#?}"
    );
}
