//! Helpers of the system tests: locating (and if needed building) the binaries,
//! unique prefixes, test recordings, and watching a process set's poses.
//!
//! Every test uses its own prefix, so tests run in parallel and beside a real
//! ground station without seeing each other's services or files.

use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use shm_config::bus::{Bus, MessageSubscriber};
use shm_config::{PoseMsg, Prefix, ServiceLimits};

/// The workspace root.
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `../shared/samples/<name>` beside the workspace, if present.
pub fn samples(name: &str) -> Option<PathBuf> {
    let p = workspace().join("../shared/samples").join(name);
    p.join("frames").is_dir().then_some(p)
}

/// The directory of the workspace's binaries for this test build's profile.
fn bin_dir() -> PathBuf {
    // target/<profile>/deps/system_tests-<hash>
    let exe = std::env::current_exe().expect("test executable path");
    exe.parent()
        .and_then(Path::parent)
        .expect("target dir")
        .to_path_buf()
}

/// Path of the workspace binary `name`. The binaries are (re)built once per test
/// process, same target dir and profile as the tests, so they always run the code
/// the tests were compiled from (a stale estimator binary would differ from the
/// library the offline comparison uses).
pub fn binary(name: &str) -> PathBuf {
    static BUILT: OnceLock<()> = OnceLock::new();
    let path = bin_dir().join(name);
    {
        BUILT.get_or_init(|| {
            let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
            let mut cmd = Command::new(cargo);
            // `--bin` filters apply to every package: name the launcher's too.
            cmd.current_dir(workspace()).args([
                "build",
                "-p",
                "groundstation",
                "-p",
                "estimator",
                "-p",
                "capture",
                "-p",
                "bridge-node",
                "-p",
                "controller-node",
                "--bin",
                "bridge",
                "--bin",
                "controller",
                "--bin",
                "vehicle",
                "--bin",
                "groundstation",
                "--bin",
                "estimator",
                "--bin",
                "replay",
                "--bin",
                "synth",
            ]);
            if !cfg!(debug_assertions) {
                cmd.arg("--release");
            }
            let status = cmd.status().expect("running cargo build");
            assert!(status.success(), "building the binaries failed");
        });
    }
    assert!(path.is_file(), "{} missing", path.display());
    path
}

/// A prefix no other test (or earlier run) uses.
pub fn unique_prefix(tag: &str) -> Prefix {
    shm_config::testing::unique_prefix("st", tag)
}

pub use shm_config::testing::Scratch;

/// A scratch directory of this suite, removed on drop.
pub fn scratch(tag: &str) -> Scratch {
    Scratch::new("gs", tag)
}

/// A recording of the first `n` frames of `src` (frames + the matching truth rows)
/// in `dir`.
pub fn copy_recording(src: &Path, dir: &Path, n: usize) {
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    let mut names: Vec<_> = std::fs::read_dir(src.join("frames"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .collect();
    names.sort();
    for p in names.iter().take(n) {
        std::fs::copy(p, frames.join(p.file_name().unwrap())).unwrap();
    }
    let truth = std::fs::read_to_string(src.join("truth.csv")).unwrap();
    let kept: Vec<&str> = truth.lines().take(n + 1).collect();
    std::fs::write(dir.join("truth.csv"), kept.join("\n") + "\n").unwrap();
}

/// Renders `n` frames of a shipped scenario with `synth` into `dir`.
pub fn render_recording(scenario: &str, dir: &Path, n: usize) {
    let status = Command::new(binary("synth"))
        .arg("record")
        .arg(workspace().join("capture/scenarios").join(scenario))
        .arg("--out")
        .arg(dir)
        .arg("--frames")
        .arg(n.to_string())
        .status()
        .expect("running synth");
    assert!(status.success(), "synth record failed");
}

/// A test recording of `n` frames: copied from the flight samples when present,
/// else rendered from the descent scenario.
pub fn make_recording(dir: &Path, n: usize) {
    match samples("flight") {
        Some(src) => copy_recording(&src, dir, n),
        None => {
            eprintln!("../shared/samples not found: rendering the test frames");
            render_recording("descent.toml", dir, n)
        }
    }
}

/// Writes a system config for `prefix` replaying `dir` with the given `[source]`
/// extras, and returns its path.
pub fn write_config(at: &Path, prefix: &Prefix, dir: &Path, source_extra: &str) -> PathBuf {
    let text = format!(
        "prefix = \"{prefix}\"\n[source]\nkind = \"replay\"\ndir = \"{}\"\n{source_extra}\n\
         [monitor]\nenabled = false\n[supervisor]\nrestart_backoff_ms = 100\nshutdown_grace_ms = 5000\n",
        dir.display()
    );
    let path = at.join("groundstation.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Starts the launcher on `config`.
pub fn launch(config: &Path) -> Child {
    Command::new(binary("groundstation"))
        .args(["run", "--config"])
        .arg(config)
        .spawn()
        .expect("starting groundstation")
}

/// Sends `signal` to `pid`.
pub fn signal(pid: u32, signal: i32) {
    // SAFETY: kill(2) on a pid this test started (or found as its set's node).
    unsafe {
        libc::kill(pid as libc::pid_t, signal);
    }
}

/// Waits for `child` to exit, up to `limit` (then kills it and fails).
pub fn wait_exit(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let until = Instant::now() + limit;
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if Instant::now() > until {
            let _ = child.kill();
            panic!("process {} did not exit within {limit:?}", child.id());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A pose listener on a process set (the test is one more subscriber).
pub struct PoseWatch {
    pub bus: Bus,
    sub: MessageSubscriber<PoseMsg>,
}

impl PoseWatch {
    pub fn new(prefix: &Prefix) -> Self {
        let bus = Bus::new(prefix, &ServiceLimits::default(), "test").expect("bus");
        let sub = bus.poses().unwrap().subscriber_builder().create().unwrap();
        Self { bus, sub }
    }

    /// Collects poses into `out` until `done(out)` or `limit` passes.
    pub fn collect_until(
        &self,
        out: &mut Vec<PoseMsg>,
        limit: Duration,
        done: impl Fn(&[PoseMsg]) -> bool,
    ) -> bool {
        let until = Instant::now() + limit;
        while Instant::now() < until {
            while let Ok(Some(p)) = self.sub.receive() {
                out.push(*p);
            }
            if done(out) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        false
    }
}

/// Pid of the live iceoryx2 node `name` of the set `prefix`.
pub fn node_pid(prefix: &Prefix, name: &str) -> Option<u32> {
    shm_config::bus::alive_nodes(prefix)
        .ok()?
        .into_iter()
        .find(|(n, _)| n == name)
        .map(|(_, pid)| pid)
}
