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

use std::ffi::OsString;
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus};
use std::time::{Duration, Instant};

use shm_config::config::SupervisorConfig;
use shm_config::Prefix;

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
}

impl Supervisor {
    pub fn new(cfg: &SupervisorConfig, prefix: &Prefix) -> Self {
        Self {
            procs: Vec::new(),
            cfg: cfg.clone(),
            prefix: prefix.clone(),
            restarts: 0,
        }
    }

    /// Starts `spec` now.
    pub fn start(&mut self, spec: Spec) -> anyhow::Result<()> {
        let child = spawn(&spec)?;
        self.procs.push(Proc {
            spec,
            child: Some(child),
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
                            eprintln!(
                                "groundstation: {} cannot start (setup error above); not restarting",
                                p.spec.name
                            );
                            p.gave_up = true;
                            stop = Some(Stop::GaveUp);
                            continue;
                        }
                        crashed(p, status, &self.cfg, now);
                        if p.gave_up {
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
                    Ok(c) => {
                        p.child = Some(c);
                        p.started = now;
                        self.restarts += 1;
                        eprintln!("groundstation: restarted {}", p.spec.name);
                    }
                    Err(e) => {
                        eprintln!("groundstation: {e:#}");
                        crashed_to_start(p, &self.cfg, now);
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
    }
}

fn spawn(spec: &Spec) -> anyhow::Result<Child> {
    Command::new(&spec.program)
        .args(&spec.args)
        .process_group(0)
        .spawn()
        .map_err(|e| {
            anyhow::anyhow!(
                "cannot start {} ({}): {e}",
                spec.name,
                spec.program.display()
            )
        })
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
