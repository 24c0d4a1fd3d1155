//! Starting, watching and stopping the processes of the set.
//!
//! A process that exits without being asked to is restarted after a backoff that
//! doubles with each crash (reset once it ran `healthy_after`); before the restart
//! the stale iceoryx2 resources of its dead node are removed, so the new instance
//! finds free ports. The frame source is special: when it ENDS normally (a finished
//! recording) the whole set is done. Children run in their own process group, so a
//! Ctrl-C in the terminal reaches only the launcher, which then stops them in order
//! (source first, so no frame is left half-processed): SIGTERM, then SIGKILL after
//! the grace period.
//!
//! A launcher that dies without stopping them (SIGKILL, a crash) takes them along:
//! each child asks the kernel for SIGTERM on its parent's death (see [`spawn`]), so
//! a set never runs on without the supervisor that owns its prefix. When the set
//! ends because a child failed (a setup error, a crash loop given up on),
//! [`Supervisor::failure`] says which and why, in the child's own words.

use std::ffi::OsString;
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use shm_config::config::SupervisorConfig;
use shm_config::Prefix;

use crate::output::ChildOutput;

/// Exit code by which a child says its setup failed: restarting cannot help.
pub const EXIT_SETUP: i32 = shm_config::EXIT_SETUP as i32;

/// What a process's exit means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The frame source: a successful exit ends the set.
    Source,
    /// Runs until the set stops; any exit is a crash.
    Service,
}

/// How to run one process.
#[derive(Debug, Clone)]
pub struct Spec {
    pub name: String,
    pub program: PathBuf,
    pub args: Vec<OsString>,
    pub role: Role,
}

struct Proc {
    spec: Spec,
    child: Option<Child>,
    /// The running (or last) instance's stderr.
    output: Option<ChildOutput>,
    started: Instant,
    crashes: u32,
    backoff: Duration,
    restart_at: Option<Instant>,
    gave_up: bool,
}

/// Why [`Supervisor::poll`] says the set should stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stop {
    SourceFinished,
    GaveUp,
}

pub struct Supervisor {
    procs: Vec<Proc>,
    cfg: SupervisorConfig,
    prefix: Prefix,
    /// Restarts done, for reports and tests.
    pub restarts: u32,
    /// Why the set is ending in failure: the first child given up on, and why.
    pub failure: Option<String>,
}

impl Supervisor {
    pub fn new(cfg: &SupervisorConfig, prefix: &Prefix) -> Self {
        Self {
            procs: Vec::new(),
            cfg: cfg.clone(),
            prefix: prefix.clone(),
            restarts: 0,
            failure: None,
        }
    }

    /// Starts `spec` now.
    pub fn start(&mut self, spec: Spec) -> anyhow::Result<()> {
        let (child, output) = spawn(&spec)?;
        self.procs.push(Proc {
            spec,
            child: Some(child),
            output,
            started: Instant::now(),
            crashes: 0,
            backoff: Duration::from_millis(self.cfg.restart_backoff_ms),
            restart_at: None,
            gave_up: false,
        });
        Ok(())
    }

    /// Process ids of the running children, by name.
    pub fn pids(&self) -> Vec<(String, u32)> {
        self.procs
            .iter()
            .filter_map(|p| p.child.as_ref().map(|c| (p.spec.name.clone(), c.id())))
            .collect()
    }

    /// Reaps exited children, schedules and performs restarts.
    pub fn poll(&mut self) -> Option<Stop> {
        let now = Instant::now();
        let mut stop = None;
        for p in &mut self.procs {
            if let Some(child) = p.child.as_mut() {
                match child.try_wait() {
                    Ok(Some(status)) => {
                        p.child = None;
                        if p.spec.role == Role::Source && status.success() {
                            eprintln!("groundstation: {} finished", p.spec.name);
                            stop = Some(Stop::SourceFinished);
                            continue;
                        }
                        if status.code() == Some(EXIT_SETUP) {
                            p.gave_up = true;
                            let why = why(p);
                            self.failure.get_or_insert(format!(
                                "{} failed to start ({status}, a setup error: not restarted): {why}",
                                p.spec.name
                            ));
                            stop = Some(Stop::GaveUp);
                            continue;
                        }
                        crashed(p, status, &self.cfg, now);
                        if p.gave_up {
                            let why = why(p);
                            self.failure.get_or_insert(format!(
                                "{} crashed {} times, giving up (last: {status}): {why}",
                                p.spec.name, p.crashes
                            ));
                            stop = Some(Stop::GaveUp);
                        } else {
                            // The dead node's ports still hold service slots.
                            let _ = shm_config::bus::cleanup_dead_nodes(&self.prefix);
                        }
                    }
                    Ok(None) => {}
                    Err(e) => eprintln!("groundstation: cannot watch {}: {e}", p.spec.name),
                }
            }
            if p.restart_at.is_some_and(|t| t <= now) {
                p.restart_at = None;
                match spawn(&p.spec) {
                    Ok((c, output)) => {
                        p.child = Some(c);
                        p.output = output;
                        p.started = now;
                        self.restarts += 1;
                        eprintln!("groundstation: restarted {}", p.spec.name);
                    }
                    Err(e) => {
                        eprintln!("groundstation: {e:#}");
                        crashed_to_start(p, &self.cfg, now);
                        if p.gave_up {
                            self.failure.get_or_insert(format!("{e:#}; giving up"));
                            stop = Some(Stop::GaveUp);
                        }
                    }
                }
            }
        }
        stop
    }

    /// Stops every child, source first: SIGTERM, then SIGKILL after the grace period.
    pub fn shutdown(&mut self) {
        let grace = Duration::from_millis(self.cfg.shutdown_grace_ms);
        // Source first: no new frames while the estimator finishes its last one.
        self.procs.sort_by_key(|p| p.spec.role != Role::Source);
        for p in &mut self.procs {
            p.restart_at = None;
            let Some(child) = p.child.as_mut() else {
                continue;
            };
            terminate(child.id());
            let deadline = Instant::now() + grace;
            loop {
                match child.try_wait() {
                    Ok(Some(_)) | Err(_) => break,
                    Ok(None) if Instant::now() >= deadline => {
                        eprintln!("groundstation: {} ignored SIGTERM; killing it", p.spec.name);
                        let _ = child.kill();
                        let _ = child.wait();
                        break;
                    }
                    Ok(None) => std::thread::sleep(Duration::from_millis(10)),
                }
            }
            p.child = None;
        }
        // Their last lines (a summary, why a stop failed) before the launcher's.
        for p in &mut self.procs {
            if let Some(o) = p.output.as_mut() {
                o.wait_end(Duration::from_secs(1));
            }
        }
    }
}

/// Starts one instance of `spec`, its stderr forwarded (and remembered, for
/// [`Supervisor::failure`]).
///
/// Call only from the thread that runs the supervisor for the set's life (the
/// launcher's main thread): Linux sends the parent-death signal when the thread
/// that forked the child ends, not the process.
fn spawn(spec: &Spec) -> anyhow::Result<(Child, Option<ChildOutput>)> {
    let mut cmd = Command::new(&spec.program);
    cmd.args(&spec.args).process_group(0).stderr(Stdio::piped());
    die_with_launcher(&mut cmd);
    let mut child = cmd.spawn().map_err(|e| {
        anyhow::anyhow!(
            "cannot start {} ({}): {e}",
            spec.name,
            spec.program.display()
        )
    })?;
    let output = child
        .stderr
        .take()
        .map(|s| ChildOutput::forward(s, &spec.name));
    Ok((child, output))
}

/// Makes the child get SIGTERM when the launcher dies, however it dies: its own
/// process group shields it from the terminal's Ctrl-C, so nothing else would stop
/// it, and an orphaned set would go on holding the prefix's services. SIGTERM (not
/// SIGKILL) so that it still releases its shared memory as on a normal stop.
#[cfg(target_os = "linux")]
fn die_with_launcher(cmd: &mut Command) {
    // Taken before the fork: in the child, getpid would be the child's.
    let launcher = std::process::id() as libc::pid_t;
    // SAFETY: the hook runs in the forked child before exec and calls only
    // async-signal-safe functions (prctl, getppid); its errors are made without
    // allocating.
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(
                libc::PR_SET_PDEATHSIG,
                libc::SIGTERM as libc::c_ulong,
                0,
                0,
                0,
            ) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
            // The launcher may have died between the fork and the prctl, before
            // there was a death to signal: then the child was already reparented.
            if libc::getppid() != launcher {
                return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
            }
            Ok(())
        });
    }
}

#[cfg(not(target_os = "linux"))]
fn die_with_launcher(_cmd: &mut Command) {}

/// The line in which the instance of `p` that just exited said why it failed.
fn why(p: &mut Proc) -> String {
    let program = p.spec.program.file_stem().and_then(|s| s.to_str());
    let names: Vec<&str> = std::iter::once(p.spec.name.as_str())
        .chain(program)
        .collect();
    p.output
        .as_mut()
        .and_then(|o| o.reason(&names, Duration::from_secs(2)))
        .unwrap_or_else(|| "it printed no error".into())
}

fn crashed(p: &mut Proc, status: ExitStatus, cfg: &SupervisorConfig, now: Instant) {
    eprintln!(
        "groundstation: {} exited unexpectedly ({status})",
        p.spec.name
    );
    if now.duration_since(p.started) >= Duration::from_millis(cfg.healthy_after_ms) {
        p.backoff = Duration::from_millis(cfg.restart_backoff_ms);
    }
    crashed_to_start(p, cfg, now);
}

fn crashed_to_start(p: &mut Proc, cfg: &SupervisorConfig, now: Instant) {
    p.crashes += 1;
    if cfg.max_restarts != 0 && p.crashes > cfg.max_restarts {
        eprintln!(
            "groundstation: {} crashed {} times; giving up",
            p.spec.name, p.crashes
        );
        p.gave_up = true;
        return;
    }
    eprintln!(
        "groundstation: restarting {} in {:?}",
        p.spec.name, p.backoff
    );
    p.restart_at = Some(now + p.backoff);
    p.backoff = (p.backoff * 2).min(Duration::from_millis(cfg.restart_backoff_max_ms));
}

fn terminate(pid: u32) {
    // SAFETY: plain kill(2) on our own child's pid.
    unsafe {
        libc::kill(pid as libc::pid_t, libc::SIGTERM);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A child that writes `line` to stderr and exits with `code`.
    fn failing(line: &str, code: i32) -> Spec {
        Spec {
            name: "fake".into(),
            program: "/bin/sh".into(),
            args: vec![
                "-c".into(),
                format!("echo '{line}' >&2; exit {code}").into(),
            ],
            role: Role::Service,
        }
    }

    /// Polls until the supervisor says stop (bounded: a hung test fails).
    fn until_stop(sup: &mut Supervisor) -> Option<Stop> {
        let until = Instant::now() + Duration::from_secs(60);
        while Instant::now() < until {
            if let Some(stop) = sup.poll() {
                return Some(stop);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        None
    }

    #[test]
    fn a_setup_error_ends_the_set_naming_the_child_and_its_line() {
        let prefix = shm_config::testing::unique_prefix("gsu", "setup");
        let _guard = shm_config::LeftoverGuard(prefix.clone());
        let mut sup = Supervisor::new(&SupervisorConfig::default(), &prefix);
        sup.start(failing("fake: no such recording", EXIT_SETUP))
            .unwrap();
        assert_eq!(until_stop(&mut sup), Some(Stop::GaveUp));
        let failure = sup.failure.clone().expect("a failure");
        assert!(
            failure.starts_with("fake failed to start")
                && failure.contains("fake: no such recording"),
            "{failure}"
        );
        assert_eq!(sup.restarts, 0);
    }

    #[test]
    fn a_crash_loop_gives_up_naming_the_childs_last_line() {
        let prefix = shm_config::testing::unique_prefix("gsu", "crash");
        let _guard = shm_config::LeftoverGuard(prefix.clone());
        let cfg = SupervisorConfig {
            restart_backoff_ms: 1,
            restart_backoff_max_ms: 2,
            max_restarts: 2,
            ..SupervisorConfig::default()
        };
        let mut sup = Supervisor::new(&cfg, &prefix);
        sup.start(failing("fake: lost the camera", 1)).unwrap();
        assert_eq!(until_stop(&mut sup), Some(Stop::GaveUp));
        let failure = sup.failure.clone().expect("a failure");
        assert!(
            failure.starts_with("fake crashed 3 times")
                && failure.contains("fake: lost the camera"),
            "{failure}"
        );
        assert_eq!(sup.restarts, 2);
        sup.shutdown();
    }
}
