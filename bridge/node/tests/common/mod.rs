//! Helpers of the bridge process tests: a unique prefix and scratch directory per
//! test, the `bridge` binary started on a config with its stderr captured, and a
//! subscriber of the set's reference service.
//!
//! Every test makes a [`shm_config::LeftoverGuard`] its first local, so the shared
//! memory of its set is removed after the bridge and the subscriber are gone.

#![allow(dead_code)] // each test file uses a part

use std::io::{BufRead, BufReader};
use std::net::{TcpListener, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use shm_config::bus::MessageSubscriber;
use shm_config::{Bus, Prefix, ReferencePose, ServiceLimits};

/// A prefix no other test (or earlier run) uses.
pub fn unique_prefix(tag: &str) -> Prefix {
    shm_config::testing::unique_prefix("br", tag)
}

pub use shm_config::testing::Scratch;

/// A scratch directory of this suite, removed on drop.
pub fn scratch(tag: &str) -> Scratch {
    Scratch::new("bridge", tag)
}

/// A loopback UDP port free at the time of asking.
pub fn free_udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("a free UDP port")
        .port()
}

/// A loopback TCP port free at the time of asking.
pub fn free_tcp_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("a free TCP port")
        .port()
}

/// Writes `body` as the system config of `prefix` in `dir` (with a `[source]`, which
/// the config needs and the bridge ignores); returns its path.
pub fn write_config(dir: &Path, prefix: &Prefix, body: &str) -> PathBuf {
    let path = dir.join("groundstation.toml");
    let text = format!(
        "prefix = \"{prefix}\"\n[source]\nkind = \"replay\"\ndir = \"{}\"\n{body}",
        dir.display()
    );
    std::fs::write(&path, text).unwrap();
    path
}

/// The `bridge` binary of this build.
pub fn bridge_bin() -> &'static str {
    env!("CARGO_BIN_EXE_bridge")
}

/// Sends `sig` to `pid` (a process this test started).
pub fn signal(pid: u32, sig: i32) {
    // SAFETY: kill(2) on a child of this test.
    unsafe {
        libc::kill(pid as libc::pid_t, sig);
    }
}

/// A running `bridge` process with its stderr lines collected by a thread. Dropping
/// it kills the process if it still runs (a failed assertion leaves nothing behind).
pub struct BridgeProc {
    child: Child,
    lines: Arc<Mutex<Vec<String>>>,
    reader: Option<std::thread::JoinHandle<()>>,
}

impl BridgeProc {
    /// `bridge <args...>`.
    pub fn start(args: &[&str], config: &Path) -> Self {
        let mut child = Command::new(bridge_bin())
            .args(args)
            .arg("--config")
            .arg(config)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("starting bridge");
        let lines = Arc::new(Mutex::new(Vec::new()));
        let stderr = child.stderr.take().unwrap();
        let sink = Arc::clone(&lines);
        let reader = std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                sink.lock().unwrap().push(line);
            }
        });
        Self {
            child,
            lines,
            reader: Some(reader),
        }
    }

    pub fn id(&self) -> u32 {
        self.child.id()
    }

    /// The stderr lines so far.
    pub fn lines(&self) -> Vec<String> {
        self.lines.lock().unwrap().clone()
    }

    /// Waits up to `limit` for a stderr line containing `needle`.
    pub fn wait_line(&self, needle: &str, limit: Duration) -> bool {
        let until = Instant::now() + limit;
        while Instant::now() < until {
            if self.lines().iter().any(|l| l.contains(needle)) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        false
    }

    /// Waits up to `limit` for the process to exit on its own; its status and stderr.
    pub fn wait_exit(mut self, limit: Duration) -> (ExitStatus, Vec<String>) {
        let until = Instant::now() + limit;
        let status = loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                break s;
            }
            if Instant::now() > until {
                let _ = self.child.kill();
                panic!("bridge {} did not exit within {limit:?}", self.child.id());
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        if let Some(r) = self.reader.take() {
            let _ = r.join();
        }
        (status, self.lines())
    }

    /// SIGTERM, then waits (up to 5 s) for the exit; its status and stderr.
    pub fn stop(self) -> (ExitStatus, Vec<String>) {
        signal(self.child.id(), libc::SIGTERM);
        self.wait_exit(Duration::from_secs(5))
    }
}

impl Drop for BridgeProc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// The count of drop reason `name` in the bridge's exit line (`dropped: a 1, b 2`).
pub fn dropped(lines: &[String], name: &str) -> u64 {
    let last = lines
        .iter()
        .rev()
        .find(|l| l.contains("dropped:"))
        .unwrap_or_else(|| panic!("no counter line in {lines:#?}"));
    let tail = last.split("dropped:").nth(1).unwrap();
    tail.split(',')
        .filter_map(|kv| {
            let mut it = kv.split_whitespace();
            let (k, v) = (it.next()?, it.next()?);
            (k == name).then(|| v.parse().ok()).flatten()
        })
        .next()
        .unwrap_or(0)
}

/// A subscriber of the set's reference service (the test is one more process).
/// Field order: the subscriber drops before its bus.
pub struct RefWatch {
    sub: MessageSubscriber<ReferencePose>,
    pub bus: Bus,
}

impl RefWatch {
    /// The camera poses (reference service).
    pub fn new(prefix: &Prefix) -> Self {
        let bus = Bus::new(prefix, &ServiceLimits::default(), "test").expect("bus");
        let sub = bus
            .references()
            .unwrap()
            .subscriber_builder()
            .create()
            .unwrap();
        Self { sub, bus }
    }

    /// The carrier states (carrier service).
    pub fn carrier(prefix: &Prefix) -> Self {
        let bus = Bus::new(prefix, &ServiceLimits::default(), "test-carrier").expect("bus");
        let sub = bus
            .carrier()
            .unwrap()
            .subscriber_builder()
            .create()
            .unwrap();
        Self { sub, bus }
    }

    /// Every reference waiting now.
    pub fn drain(&self) -> Vec<ReferencePose> {
        let mut out = Vec::new();
        while let Ok(Some(r)) = self.sub.receive() {
            out.push(*r);
        }
        out
    }

    /// Collects references into `out` until `done(out)` or `limit`; whether done.
    pub fn collect_until(
        &self,
        out: &mut Vec<ReferencePose>,
        limit: Duration,
        done: impl Fn(&[ReferencePose]) -> bool,
    ) -> bool {
        let until = Instant::now() + limit;
        loop {
            out.extend(self.drain());
            if done(out) {
                return true;
            }
            if Instant::now() > until {
                return false;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

/// `R` of a unit quaternion (w, x, y, z), written out (independent of nalgebra's).
pub fn quat_matrix(q: [f64; 4]) -> [[f64; 3]; 3] {
    let [w, x, y, z] = q;
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// A rigid transform as a 4 x 4 homogeneous matrix, multiplied by hand.
#[derive(Debug, Clone, Copy)]
pub struct Hom(pub [[f64; 4]; 4]);

impl Hom {
    pub fn new(r: [[f64; 3]; 3], t: [f64; 3]) -> Self {
        let mut m = [[0.0; 4]; 4];
        for i in 0..3 {
            m[i][..3].copy_from_slice(&r[i]);
            m[i][3] = t[i];
        }
        m[3][3] = 1.0;
        Hom(m)
    }

    pub fn mul(&self, o: &Hom) -> Hom {
        let mut m = [[0.0; 4]; 4];
        for (i, row) in m.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = (0..4).map(|k| self.0[i][k] * o.0[k][j]).sum();
            }
        }
        Hom(m)
    }

    /// The inverse of a rigid transform: (R^T, -R^T t).
    pub fn inverse(&self) -> Hom {
        let mut r = [[0.0; 3]; 3];
        let mut t = [0.0; 3];
        for (i, row) in r.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = self.0[j][i];
            }
        }
        for (i, ti) in t.iter_mut().enumerate() {
            *ti = -(0..3).map(|k| r[i][k] * self.0[k][3]).sum::<f64>();
        }
        Hom::new(r, t)
    }

    pub fn translation(&self) -> [f64; 3] {
        [self.0[0][3], self.0[1][3], self.0[2][3]]
    }

    /// The largest element difference of the rotation parts.
    pub fn rotation_diff(&self, r: &[[f64; 3]; 3]) -> f64 {
        let mut d: f64 = 0.0;
        for (i, row) in r.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                d = d.max((self.0[i][j] - v).abs());
            }
        }
        d
    }
}

/// Distance of two points.
pub fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// `Rx(a) Ry(b) Rz(c)` written out from the elementary rotations.
pub fn euler_xyz(a: f64, b: f64, c: f64) -> [[f64; 3]; 3] {
    let (sa, ca) = a.sin_cos();
    let (sb, cb) = b.sin_cos();
    let (sc, cc) = c.sin_cos();
    let rx = [[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]];
    let ry = [[cb, 0.0, sb], [0.0, 1.0, 0.0], [-sb, 0.0, cb]];
    let rz = [[cc, -sc, 0.0], [sc, cc, 0.0], [0.0, 0.0, 1.0]];
    mat_mul(&mat_mul(&rx, &ry), &rz)
}

pub fn mat_mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut m = [[0.0; 3]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    m
}

/// Whether `python3` can import every module of `modules`.
pub fn python_has(modules: &[&str]) -> bool {
    let code = modules
        .iter()
        .map(|m| format!("import {m}"))
        .collect::<Vec<_>>()
        .join("; ");
    Command::new("python3")
        .args(["-c", &code])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}
