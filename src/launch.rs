//! One process set, from its config to a clean shutdown.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use shm_config::{Bus, SourceConfig, SystemConfig};

use crate::binaries;
use crate::claim::Claim;
use crate::collector::Collector;
use crate::supervisor::{Role, Spec, Stop, Supervisor};

/// Options of one run beyond the config.
pub struct LaunchOptions {
    /// Start `perf monitor` (if built) even when the config disables it; `false`
    /// follows the config.
    pub monitor: bool,
    /// After the source finished, wait this long for the last poses.
    pub linger: Duration,
    /// Stop the set after this long, as on SIGTERM.
    pub stop_after: Option<Duration>,
    /// Start `record` into this MCAP file (frames, poses, references, commands).
    pub record: Option<PathBuf>,
}

/// What a run leaves for the summary.
pub struct Outcome {
    pub collector: Collector,
    pub restarts: u32,
    pub interrupted: bool,
    /// The set ended because a child failed: which, and why (see
    /// [`Supervisor::failure`]).
    pub failure: Option<String>,
}

/// The effective config every child reads (so all agree), removed on drop: on
/// every way out of [`run`], not only the normal one.
struct EffectiveConfig(PathBuf);

impl EffectiveConfig {
    fn write(cfg: &SystemConfig) -> anyhow::Result<Self> {
        let mut cfg = cfg.clone();
        // Children read it from the temp dir: no path may stay relative.
        if let Ok(cwd) = std::env::current_dir() {
            cfg.resolve_paths(&cwd);
        }
        let path = crate::claim::config_path(&cfg.prefix(), std::process::id());
        std::fs::write(&path, cfg.to_toml_string())
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(Self(path))
    }
}

impl Drop for EffectiveConfig {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// The publisher process of the config's frame source: `replay` for recordings (a
/// PNG directory or an MCAP file), `synth live` for the synthetic camera, `camera`
/// for a V4L2 device. Recorded and rendered frames wait for the estimator before the
/// first frame (none is lost to a process still starting); a camera streams at once,
/// as the hardware does.
pub fn source_spec(cfg: &SystemConfig, cfg_path: &Path) -> anyhow::Result<Spec> {
    // In a simulated flight the vehicle ends the set; the camera renders until then.
    let role = if cfg.vehicle.enabled {
        Role::Service
    } else {
        Role::Source
    };
    let (name, subcommand, wait): (&str, Option<&str>, bool) = match &cfg.source {
        SourceConfig::Replay { .. } | SourceConfig::Mcap { .. } => ("replay", None, true),
        SourceConfig::Synth { .. } => ("synth", Some("live"), true),
        SourceConfig::V4l { device, .. } => {
            if !device.exists() {
                anyhow::bail!(
                    "source.device {} does not exist: is the camera plugged in? \
                     (`v4l2-ctl --list-devices` lists them)",
                    device.display()
                );
            }
            ("camera", None, false)
        }
    };
    let mut args: Vec<OsString> = subcommand.into_iter().map(OsString::from).collect();
    args.extend([
        "--config".into(),
        cfg_path.into(),
        "--prefix".into(),
        cfg.prefix.clone().into(),
    ]);
    if wait {
        args.push("--wait-for-estimator".into());
    }
    Ok(Spec {
        name: name.into(),
        program: binaries::require(name)?,
        args,
        role,
    })
}

/// The processes of the loop the config enables, in start order: the bridge, the
/// controller, and the simulated vehicle (which ends the set when its flight ends).
fn loop_specs(
    cfg: &SystemConfig,
    with_cfg: &dyn Fn(&[&str]) -> Vec<OsString>,
) -> anyhow::Result<Vec<Spec>> {
    let mut specs = Vec::new();
    let mut add = |on: bool, name: &str, sub: &[&str], role: Role| -> anyhow::Result<()> {
        if on {
            specs.push(Spec {
                name: name.into(),
                program: binaries::require(name)?,
                args: with_cfg(sub),
                role,
            });
        }
        Ok(())
    };
    add(cfg.bridge.enabled, "bridge", &["run"], Role::Service)?;
    add(cfg.controller.enabled, "controller", &[], Role::Service)?;
    add(cfg.vehicle.enabled, "vehicle", &[], Role::Source)?;
    Ok(specs)
}

/// One line naming the frame source, for the launcher's log.
pub fn describe_source(source: &SourceConfig) -> String {
    match source {
        SourceConfig::Replay { dir, .. } => format!("replay of {}", dir.display()),
        SourceConfig::Mcap { file, .. } => format!("replay of {} (MCAP)", file.display()),
        SourceConfig::Synth {
            scenario, frames, ..
        } => format!(
            "synthetic camera, live, scenario {}{}",
            scenario.display(),
            frames.map(|n| format!(", {n} frames")).unwrap_or_default()
        ),
        SourceConfig::V4l {
            device,
            width,
            height,
            fps,
            pixel_format,
        } => format!(
            "V4L2 camera {} {width}x{height} {pixel_format} at {fps} Hz",
            device.display()
        ),
    }
}

/// `record --out FILE` as one more service of the set (FILE made absolute: the
/// recording lands where the user asked, whatever the child's directory). Its
/// directory is created here: a recorder that cannot create its file would only be
/// restarted until the supervisor gives up.
fn record_spec(
    out: Option<&Path>,
    with_cfg: &dyn Fn(&[&str]) -> Vec<OsString>,
) -> anyhow::Result<Option<Spec>> {
    let Some(out) = out else { return Ok(None) };
    let out = std::path::absolute(out)
        .with_context(|| format!("cannot resolve --record {}", out.display()))?;
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create {} for --record", dir.display()))?;
    }
    let mut args = with_cfg(&[]);
    args.extend(["--out".into(), out.into_os_string()]);
    Ok(Some(Spec {
        name: "record".into(),
        program: binaries::require("record")?,
        args,
        role: Role::Service,
    }))
}

/// Runs the set until its source finishes, a process is given up on, or SIGINT/SIGTERM.
/// `claim` is the held claim on the config's prefix (see [`crate::claim`]).
pub fn run(cfg: &SystemConfig, opts: &LaunchOptions, claim: &Claim) -> anyhow::Result<Outcome> {
    let prefix = cfg.prefix();
    // Leftovers of an earlier set with this prefix that was killed: its dead nodes
    // (the launcher's, at least) and its effective config. The claim guarantees no
    // launcher of the prefix is alive to own them.
    shm_config::bus::cleanup_dead_nodes(&prefix)?;
    let stale = claim.remove_stale_configs();
    if stale > 0 {
        eprintln!("groundstation: removed {stale} config(s) of a killed launcher of `{prefix}`");
    }
    // Observers (a monitor, a test) may attach first; a set's process started by
    // hand (not by a launcher, so without a claim) may not.
    let running: Vec<_> = shm_config::bus::alive_nodes(&prefix)?
        .into_iter()
        .filter(|(name, _)| {
            matches!(
                name.as_str(),
                "launcher"
                    | "estimator"
                    | "replay"
                    | "synth"
                    | "camera"
                    | "bridge"
                    | "controller"
                    | "vehicle"
            )
        })
        .collect();
    if !running.is_empty() {
        anyhow::bail!(
            "a process set with prefix `{prefix}` is already running ({running:?}); pick another --prefix"
        );
    }
    let effective = EffectiveConfig::write(cfg)?;
    let cfg_path = effective.0.clone();
    let with_cfg = |sub: &[&str]| -> Vec<OsString> {
        let mut v: Vec<OsString> = sub.iter().map(OsString::from).collect();
        v.extend(["--config".into(), cfg_path.clone().into_os_string()]);
        v.extend(["--prefix".into(), OsString::from(prefix.as_str())]);
        v
    };
    let source = source_spec(cfg, &cfg_path)?;
    let estimator = binaries::require("estimator")?;
    let loop_procs = loop_specs(cfg, &with_cfg)?;
    let recorder = record_spec(opts.record.as_deref(), &with_cfg)?;
    let bus = Bus::new(&prefix, &cfg.services, "launcher")?;
    let mut collector = Collector::new(&bus)?;
    let mut sup = Supervisor::new(&cfg.supervisor, &prefix);
    let mut specs = vec![Spec {
        name: "estimator".into(),
        program: estimator,
        args: with_cfg(&["run"]),
        role: Role::Service,
    }];
    if cfg.monitor.enabled || opts.monitor {
        match binaries::optional("perf") {
            Some(perf) => specs.push(Spec {
                name: "monitor".into(),
                program: perf,
                args: with_cfg(&["monitor"]),
                role: Role::Service,
            }),
            None => eprintln!("groundstation: `perf` not built; running without the monitor"),
        }
    }
    // Before the source, so the recording starts with the first frame.
    specs.extend(recorder);
    let (vehicle, others): (Vec<Spec>, Vec<Spec>) =
        loop_procs.into_iter().partition(|s| s.name == "vehicle");
    specs.extend(others);
    specs.push(source);
    // The vehicle last: its flight clock starts when it does, with the others up.
    specs.extend(vehicle);
    for spec in specs {
        if let Err(e) = sup.start(spec) {
            // Not half a set: stop what started.
            sup.shutdown();
            return Err(e);
        }
    }
    eprintln!(
        "groundstation: process set `{prefix}` up ({}): {:?}",
        describe_source(&cfg.source),
        sup.pids()
    );

    let mut interrupted = false;
    let mut finished_at: Option<Instant> = None;
    let started = Instant::now();
    loop {
        if opts.stop_after.is_some_and(|d| started.elapsed() >= d) {
            break;
        }
        // The supervisor's tick; SIGINT/SIGTERM end the wait early with an error.
        if bus.node().wait(Duration::from_millis(20)).is_err() {
            interrupted = true;
            break;
        }
        collector.drain();
        match sup.poll() {
            Some(Stop::SourceFinished) => finished_at = finished_at.or(Some(Instant::now())),
            Some(Stop::GaveUp) => break,
            None => {}
        }
        if finished_at.is_some_and(|t| t.elapsed() >= opts.linger) {
            break;
        }
    }
    sup.shutdown();
    collector.drain();
    drop(effective);
    let outcome = Outcome {
        collector,
        restarts: sup.restarts,
        interrupted,
        failure: sup.failure.take(),
    };
    drop(bus);
    Ok(outcome)
}

/// Removes what the set left in shared memory (call after [`run`] returned and its
/// ports were dropped); returns how many files there were besides iceoryx2's node
/// registry, which outlives its nodes by design (a clean run returns 0).
/// Files are removed only when no node of the set is alive any more: an observer
/// still attached (a monitor, a test) owns its part and removes it when it leaves.
pub fn clean(cfg: &SystemConfig) -> anyhow::Result<usize> {
    let prefix = cfg.prefix();
    shm_config::bus::cleanup_dead_nodes(&prefix)?;
    let alive = shm_config::bus::alive_nodes(&prefix)?;
    if !alive.is_empty() {
        eprintln!(
            "groundstation: {} observer node(s) of `{prefix}` still attached; leaving their files",
            alive.len()
        );
        return Ok(0);
    }
    // iceoryx2 keeps one node-registry segment (`*.global_mgmt`) after its last node
    // has gone, by design: removed here like the rest, but not a leftover to report.
    let removed = shm_config::bus::remove_leftover_files(&prefix);
    Ok(removed
        .iter()
        .filter(|f| f.extension().is_none_or(|e| e != "global_mgmt"))
        .count())
}

/// Claims the prefix, runs the set, prints the summary (when asked) and removes what
/// the set left in shared memory. A set that ended because a child failed is an
/// error naming the child and why (the launcher then exits non-zero); one stopped by
/// SIGINT/SIGTERM or whose source finished is not.
pub fn run_and_report(
    cfg: &SystemConfig,
    summary: bool,
    stop_after: Option<Duration>,
    record: Option<PathBuf>,
) -> anyhow::Result<()> {
    let opts = LaunchOptions {
        monitor: false,
        linger: Duration::from_millis(500),
        stop_after,
        record,
    };
    // Before anything starts, and held until the set's files are gone.
    let claim = Claim::take(&cfg.prefix())?;
    let outcome = run(cfg, &opts, &claim)?;
    // A set that failed before any pose has nothing to sum up.
    let nothing = outcome.failure.is_some() && outcome.collector.tally.poses == 0;
    if summary && !nothing {
        let t = &outcome.collector.tally;
        println!("{}", crate::summary::render(t));
        if !t.modes.is_empty() {
            println!("{}", crate::summary::control(t));
        }
    }
    if outcome.restarts > 0 {
        println!("restarts: {}", outcome.restarts);
    }
    let interrupted = outcome.interrupted;
    let failure = outcome.failure.clone();
    drop(outcome);
    let left = clean(cfg)?;
    if left > 0 {
        eprintln!("groundstation: removed {left} leftover shared-memory files");
    }
    drop(claim);
    if let Some(failure) = failure {
        anyhow::bail!("{failure}");
    }
    if interrupted {
        eprintln!("groundstation: stopped");
    }
    Ok(())
}

/// `groundstation clean`: removes the dead nodes and files of a set that was killed.
pub fn clean_killed(prefix: &shm_config::Prefix) -> anyhow::Result<()> {
    // Refused while a launcher runs the set; its killed predecessor's config goes too.
    let claim = Claim::take(prefix)?;
    claim.remove_stale_configs();
    let cleaned = shm_config::bus::cleanup_dead_nodes(prefix)?;
    if cleaned.alive > 0 {
        anyhow::bail!(
            "{} nodes of `{prefix}` are alive; stop them first",
            cleaned.alive
        );
    }
    let n = shm_config::bus::remove_leftover_files(prefix).len();
    eprintln!(
        "groundstation: removed {} dead nodes and {n} files of `{prefix}`",
        cleaned.dead_removed
    );
    Ok(())
}
