//! The launcher's own life: a failed set ends with a non-zero status naming the
//! child and its error; the children die with their launcher (even by SIGKILL) and
//! the next run on the prefix cleans what the dead set left; a prefix is claimed by
//! one set at a time, atomically.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};

use shm_config::bus::leftover_files;
use shm_config::{LeftoverGuard, Prefix};
use system_tests::*;

/// A launcher whose stderr the test reads (and echoes, for the test's log).
/// Dropped while still running, it is stopped (SIGTERM, then SIGKILL) with its
/// children, so a failing test leaves no process behind.
struct Launcher {
    child: Child,
    /// Everything on its stderr, once the pipe closed.
    stderr: Receiver<String>,
    /// Its children, once known (killed on drop if they outlived it).
    children: Vec<u32>,
}

impl Launcher {
    fn start(mut cmd: Command) -> Self {
        let mut child = cmd
            .stderr(Stdio::piped())
            .spawn()
            .expect("starting groundstation");
        let mut pipe = child.stderr.take().expect("stderr pipe");
        let (tx, stderr) = channel();
        std::thread::spawn(move || {
            let mut all = Vec::new();
            let mut buf = [0u8; 4096];
            while let Ok(n) = pipe.read(&mut buf) {
                if n == 0 {
                    break;
                }
                eprint!("{}", String::from_utf8_lossy(&buf[..n]));
                all.extend_from_slice(&buf[..n]);
            }
            let _ = tx.send(String::from_utf8_lossy(&all).into_owned());
        });
        Self {
            child,
            stderr,
            children: Vec::new(),
        }
    }

    fn run(config: &Path) -> Self {
        let mut cmd = Command::new(binary("groundstation"));
        cmd.args(["run", "--config"]).arg(config);
        Self::start(cmd)
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }

    fn running(&mut self) -> bool {
        self.child.try_wait().expect("try_wait").is_none()
    }

    /// Waits for the exit (bounded) and returns the status and everything on stderr.
    /// A process that inherited the launcher's stderr (a child that outlived it)
    /// keeps the pipe open: then what came so far is not waited for.
    fn finish(&mut self, limit: Duration) -> (ExitStatus, String) {
        let status = wait_exit(&mut self.child, limit);
        let err = self
            .stderr
            .recv_timeout(Duration::from_secs(10))
            .unwrap_or_else(|_| "(stderr still open)".into());
        (status, err)
    }

    /// SIGTERM, as Ctrl-C or a service manager stops it.
    fn stop(&mut self) -> (ExitStatus, String) {
        signal(self.pid(), libc::SIGTERM);
        self.finish(Duration::from_secs(60))
    }
}

impl Drop for Launcher {
    fn drop(&mut self) {
        if self.running() {
            signal(self.pid(), libc::SIGTERM);
            let until = Instant::now() + Duration::from_secs(30);
            while self.running() && Instant::now() < until {
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
        for &pid in &self.children {
            if !gone(pid) {
                signal(pid, libc::SIGKILL);
            }
        }
    }
}

/// Pids whose parent is `pid` (from /proc: this kernel may lack .../children).
fn children_of(pid: u32) -> Vec<u32> {
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|&p| stat_of(p).is_some_and(|(_, ppid)| ppid == pid))
        .collect()
}

/// (state, ppid) of `pid` from /proc/PID/stat.
fn stat_of(pid: u32) -> Option<(char, u32)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // "pid (comm) S ppid ...": comm may hold spaces and parentheses.
    let rest = &stat[stat.rfind(')')? + 1..];
    let mut fields = rest.split_whitespace();
    let state = fields.next()?.chars().next()?;
    let ppid = fields.next()?.parse().ok()?;
    Some((state, ppid))
}

/// Whether `pid` has exited (a zombie waiting for a reaper counts as exited).
fn gone(pid: u32) -> bool {
    stat_of(pid).is_none_or(|(state, _)| state == 'Z' || state == 'X')
}

/// Files of the launcher of `prefix` outside shared memory: its effective config
/// (`groundstation-<prefix>-<pid>.toml`) and its claim on the prefix, wherever
/// the launcher keeps them (the temp dir, /dev/shm, $XDG_RUNTIME_DIR).
fn launcher_files(prefix: &Prefix) -> Vec<PathBuf> {
    let mut dirs = vec![std::env::temp_dir(), PathBuf::from("/dev/shm")];
    if let Some(d) = std::env::var_os("XDG_RUNTIME_DIR") {
        dirs.push(d.into());
    }
    let config_head = format!("groundstation-{prefix}-");
    let lock = format!("groundstation-{prefix}.lock");
    let mut out = Vec::new();
    for dir in dirs {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let is_config = name.strip_prefix(&config_head).is_some_and(|rest| {
                rest.strip_suffix(".toml")
                    .is_some_and(|pid| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()))
            });
            if is_config || name == lock {
                out.push(e.path());
            }
        }
    }
    out
}

/// Nothing of the set `prefix` is left: no shared memory, no launcher file.
fn assert_nothing_left(prefix: &Prefix) {
    let left = leftover_files(prefix);
    assert!(left.is_empty(), "shared memory left behind: {left:?}");
    let files = launcher_files(prefix);
    assert!(files.is_empty(), "launcher files left behind: {files:?}");
}

/// A looping replay of a short recording: runs until stopped.
fn looping_config(scratch: &Path, prefix: &Prefix) -> PathBuf {
    let rec = scratch.join("rec");
    make_recording(&rec, 8);
    write_config(scratch, prefix, &rec, "loop = true\nfps = 40.0")
}

/// Waits (bounded) for `n` more poses of the set.
fn poses_flow(watch: &PoseWatch, n: usize) -> bool {
    let mut poses = Vec::new();
    watch.collect_until(&mut poses, Duration::from_secs(90), |p| p.len() >= n)
}

/// The launcher's last stderr line, which must say why it failed.
fn last_line(err: &str) -> &str {
    err.lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("")
}

/// Runs a set that cannot start and checks how the launcher ends: non-zero, with a
/// last line naming `child` and quoting the child's own line about why.
fn check_setup_failure(cmd: Command, prefix: &Prefix, child: &str) {
    let mut launcher = Launcher::start(cmd);
    let (status, err) = launcher.finish(Duration::from_secs(120));
    assert!(
        !status.success(),
        "launcher succeeded on a broken set:\n{err}"
    );
    let own = err
        .lines()
        .find(|l| l.starts_with(&format!("{child}: ")))
        .unwrap_or_else(|| panic!("{child} printed no error line:\n{err}"));
    let last = last_line(&err);
    assert!(
        last.starts_with("groundstation: ") && last.contains(child) && last.contains(own),
        "last line `{last}` does not name {child} and its error `{own}`:\n{err}"
    );
    assert_nothing_left(prefix);
}

/// A recording that is not there, from `run` and from `demo --frames`.
#[test]
fn a_missing_recording_fails_the_launcher_naming_the_replay() {
    let scratch = scratch("norec");
    let prefix = unique_prefix("norec");
    let _guard = LeftoverGuard(prefix.clone());
    let cfg = write_config(&scratch.0, &prefix, &scratch.0.join("not-here"), "");
    let mut cmd = Command::new(binary("groundstation"));
    cmd.args(["run", "--config"]).arg(&cfg);
    check_setup_failure(cmd, &prefix, "replay");

    let prefix = unique_prefix("nofr");
    let _guard = LeftoverGuard(prefix.clone());
    let mut cmd = Command::new(binary("groundstation"));
    cmd.args([
        "demo",
        "--no-monitor",
        "--prefix",
        prefix.as_str(),
        "--frames",
    ])
    .arg(scratch.0.join("nonexistent"));
    check_setup_failure(cmd, &prefix, "replay");
}

/// A camera file that is not a camera: the estimator's setup error ends the set.
#[test]
fn a_bad_camera_file_fails_the_launcher_naming_the_estimator() {
    let scratch = scratch("badcam");
    let prefix = unique_prefix("badcam");
    let _guard = LeftoverGuard(prefix.clone());
    let camera = scratch.0.join("camera.yaml");
    std::fs::write(&camera, "this: [is not, a camera\n").unwrap();
    let cfg = looping_config(&scratch.0, &prefix);
    let mut text = std::fs::read_to_string(&cfg).unwrap();
    text += &format!("[calibration]\ncamera = \"{}\"\n", camera.display());
    std::fs::write(&cfg, text).unwrap();
    let mut cmd = Command::new(binary("groundstation"));
    cmd.args(["run", "--config"]).arg(&cfg);
    check_setup_failure(cmd, &prefix, "estimator");
}

/// SIGKILL of the launcher: every child exits too, and the next run on the same
/// prefix starts, runs, and after SIGTERM exits 0 leaving nothing behind (not
/// even what the killed launcher could not remove).
#[test]
fn a_killed_launcher_takes_its_children_and_the_next_run_cleans_up() {
    let scratch = scratch("sigkill");
    let prefix = unique_prefix("sigk");
    let _guard = LeftoverGuard(prefix.clone());
    let cfg = looping_config(&scratch.0, &prefix);
    let watch = PoseWatch::new(&prefix);
    let mut first = Launcher::run(&cfg);
    assert!(poses_flow(&watch, 3), "the first set never ran");
    first.children = children_of(first.pid());
    assert!(
        first.children.len() >= 2,
        "children of the launcher: {:?}",
        first.children
    );
    signal(first.pid(), libc::SIGKILL);
    let _ = first.finish(Duration::from_secs(30));
    let until = Instant::now() + Duration::from_secs(60);
    while first.children.iter().any(|&p| !gone(p)) && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(50));
    }
    let orphans: Vec<u32> = first
        .children
        .iter()
        .copied()
        .filter(|&p| !gone(p))
        .collect();
    assert!(
        orphans.is_empty(),
        "children outlived their launcher: {orphans:?}"
    );
    drop(watch);

    // A new watch: none of the first set's poses may count for the second.
    let watch = PoseWatch::new(&prefix);
    let mut second = Launcher::run(&cfg);
    assert!(
        poses_flow(&watch, 3),
        "the next set on the prefix never ran"
    );
    // Leave first, so the launcher is the last one out and removes everything.
    drop(watch);
    let (status, err) = second.stop();
    assert!(
        status.success(),
        "launcher stopped by SIGTERM: {status}\n{err}"
    );
    assert_nothing_left(&prefix);
}

/// Two launchers started together on one prefix: exactly one runs, the other exits
/// non-zero at once naming the holder; once the first stopped, the prefix is free.
#[test]
fn a_prefix_runs_one_set_at_a_time() {
    let scratch = scratch("claim");
    let prefix = unique_prefix("claim");
    let _guard = LeftoverGuard(prefix.clone());
    let cfg = looping_config(&scratch.0, &prefix);
    let watch = PoseWatch::new(&prefix);
    let mut sets = [Launcher::run(&cfg), Launcher::run(&cfg)];
    let until = Instant::now() + Duration::from_secs(60);
    let loser = loop {
        if let Some(i) = (0..2).find(|&i| !sets[i].running()) {
            break i;
        }
        assert!(
            Instant::now() < until,
            "both sets on `{prefix}` are running"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let [a, b] = &mut sets;
    let (loser, winner) = if loser == 0 { (a, b) } else { (b, a) };
    let (status, err) = loser.finish(Duration::from_secs(30));
    assert!(!status.success(), "the second set exited 0:\n{err}");
    let want = format!(
        "prefix `{prefix}` is in use by groundstation pid {}",
        winner.pid()
    );
    assert!(err.contains(&want), "no `{want}` in:\n{err}");
    // The first keeps running.
    assert!(poses_flow(&watch, 3), "the running set stopped");
    assert!(winner.running(), "the running set exited");
    drop(watch);
    let (status, err) = winner.stop();
    assert!(
        status.success(),
        "launcher stopped by SIGTERM: {status}\n{err}"
    );

    let watch = PoseWatch::new(&prefix);
    let mut next = Launcher::run(&cfg);
    assert!(
        poses_flow(&watch, 3),
        "no set could start after the first stopped"
    );
    drop(watch);
    let (status, err) = next.stop();
    assert!(
        status.success(),
        "launcher stopped by SIGTERM: {status}\n{err}"
    );
    assert_nothing_left(&prefix);
}
