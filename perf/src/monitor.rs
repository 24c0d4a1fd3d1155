//! `perf monitor`: attaches to a running process set and reports its latency live.
//!
//! It subscribes to the pose service (each pose carries the stamps of every stage its
//! frame went through), to the frame service (headers only: rates, corrupt frames) and
//! to the reference service (live accuracy), and sleeps in a WaitSet woken by their
//! Event services plus a periodic tick that rolls the reporting interval. It cannot slow
//! the pipeline: every service has safe overflow (checked at start), so when the monitor
//! lags its own queue loses the oldest samples and a publisher never waits; samples are
//! released as soon as they are read (a frame's pixels are never touched).

use crate::display::render;
use crate::interval_log::IntervalLog;
use crate::tally::{IntervalSummary, Tally};
use anyhow::{bail, Context, Result};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::waitset::{WaitSetAttachmentError, WaitSetRunResult};
use shm_config::bus::{Bus, Ipc};
use shm_config::config::ServiceLimits;
use shm_config::monotonic_ns;
use shm_config::names::Prefix;
use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::path::PathBuf;
use std::time::{Duration, Instant, SystemTime};

/// What to watch and how.
#[derive(Debug, Clone)]
pub struct MonitorOptions {
    pub prefix: Prefix,
    /// The QoS of the process set (from its system config).
    pub limits: ServiceLimits,
    /// Capture->pose budget for the over-budget count, ns (0: none).
    pub budget_ns: u64,
    /// Reporting interval.
    pub period: Duration,
    /// Interval log to write.
    pub log: Option<PathBuf>,
    /// Stop after this long and print the summary (else until SIGINT/SIGTERM).
    pub duration: Option<Duration>,
    /// Pose/reference time pairing tolerance, ns.
    pub reference_tolerance_ns: u64,
    /// Print every interval (else only the final summary).
    pub live: bool,
}

/// Refuses a service whose overflow policy would let a slow monitor block its publisher.
fn check_overflow(has_safe_overflow: bool, service: &str) -> Result<()> {
    if !has_safe_overflow {
        bail!(
            "service `{service}` was created without safe overflow: a slow subscriber could \
             block its publisher, so the monitor will not attach (recreate the process set)"
        );
    }
    Ok(())
}

/// Runs until the duration passed or a termination signal; returns the run's summary.
pub fn run(opts: &MonitorOptions) -> Result<IntervalSummary> {
    let bus = Bus::new(&opts.prefix, &opts.limits, "perf-monitor")?;
    let names = bus.names().clone();
    let poses = bus.poses()?;
    let frames = bus.frames()?;
    let refs = bus.references()?;
    let controls = bus.controls()?;
    check_overflow(poses.static_config().has_safe_overflow(), &names.poses)?;
    check_overflow(frames.static_config().has_safe_overflow(), &names.frames)?;
    check_overflow(refs.static_config().has_safe_overflow(), &names.reference)?;
    check_overflow(controls.static_config().has_safe_overflow(), &names.control)?;
    let sub_err = |what: &'static str| {
        move |e: &dyn std::fmt::Debug| anyhow::anyhow!("subscribing to {what}: {e:?}")
    };
    let pose_sub = poses
        .subscriber_builder()
        .create()
        .map_err(|e| sub_err("poses")(&e))?;
    let frame_sub = bus.frame_subscriber(&frames)?;
    let ref_sub = refs
        .subscriber_builder()
        .create()
        .map_err(|e| sub_err("references")(&e))?;
    let control_sub = controls
        .subscriber_builder()
        .create()
        .map_err(|e| sub_err("commands")(&e))?;
    let pose_listener = bus.listener(&bus.event(&names.poses_event)?)?;
    let frame_listener = bus.listener(&bus.event(&names.frames_event)?)?;
    let ref_listener = bus.listener(&bus.event(&names.reference_event)?)?;
    let control_listener = bus.listener(&bus.event(&names.control_event)?)?;

    let waitset = WaitSetBuilder::new()
        .create::<Ipc>()
        .map_err(|e| anyhow::anyhow!("creating the WaitSet: {e:?}"))?;
    let attach = |e: WaitSetAttachmentError| anyhow::anyhow!("attaching to the WaitSet: {e:?}");
    let _g_pose = waitset
        .attach_notification(&pose_listener)
        .map_err(attach)?;
    let _g_frame = waitset
        .attach_notification(&frame_listener)
        .map_err(attach)?;
    let _g_ref = waitset.attach_notification(&ref_listener).map_err(attach)?;
    let _g_control = waitset
        .attach_notification(&control_listener)
        .map_err(attach)?;
    // Ticks finer than the period so that --for ends on time.
    let tick = opts.period.min(Duration::from_millis(250));
    let g_tick = waitset.attach_interval(tick).map_err(attach)?;

    let mut log = match &opts.log {
        Some(path) => {
            let file =
                File::create(path).with_context(|| format!("creating {}", path.display()))?;
            let comment = format!("perf monitor of process set `{}`", opts.prefix);
            Some(IntervalLog::create(
                BufWriter::new(file),
                SystemTime::now(),
                &comment,
            )?)
        }
        None => None,
    };
    let tty = std::io::stdout().is_terminal();
    let start = Instant::now();
    let mut last_roll = start;
    let mut silence = crate::silence::SilenceWatch::default();
    let mut tally = Tally::new(opts.budget_ns, opts.reference_tolerance_ns);
    let mut failure: Option<anyhow::Error> = None;
    let mut receive_errors = 0u64;

    // Only SIGINT/SIGTERM end it: a SIGCONT or SIGURG wakes the WaitSet and is waited through.
    let result = shm_config::wake::wait_and_process(&waitset, |id| {
        // Drain every queue on any wake-up (a publisher that forgets to notify is still
        // read at the tick rate). Listeners are emptied so the WaitSet sleeps again.
        let _ = pose_listener.try_wait(|_| {});
        let _ = frame_listener.try_wait(|_| {});
        let _ = ref_listener.try_wait(|_| {});
        let _ = control_listener.try_wait(|_| {});
        drain(&pose_sub, &mut receive_errors, |p| {
            tally.on_pose(p, monotonic_ns())
        });
        // Frames are `[u8]` slices, which iceoryx2 receives through another impl.
        loop {
            match frame_sub.receive() {
                Ok(Some(s)) => tally.on_frame(s.user_header()),
                Ok(None) => break,
                Err(_) => {
                    receive_errors += 1;
                    break;
                }
            }
        }
        drain(&ref_sub, &mut receive_errors, |r| tally.on_reference(r));
        drain(&control_sub, &mut receive_errors, |c| tally.on_command(c));
        if id.has_event_from(&g_tick) {
            let done = opts.duration.is_some_and(|d| start.elapsed() >= d);
            if last_roll.elapsed() >= opts.period || done {
                let seconds = last_roll.elapsed().as_secs_f64();
                last_roll = Instant::now();
                let elapsed = start.elapsed().as_secs_f64();
                match tally.roll(elapsed, seconds, log.as_mut()) {
                    Ok(s) => {
                        let heard = s.counts.frames + s.counts.poses;
                        if let Some(w) = silence.observe(elapsed, heard, opts.prefix.as_str()) {
                            eprintln!("{w}");
                        }
                        if opts.live {
                            show(&s, tty, &opts.prefix);
                        }
                    }
                    Err(e) => {
                        failure = Some(e.into());
                        return CallbackProgression::Stop;
                    }
                }
            }
            if done {
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    });
    if let Some(e) = failure {
        return Err(e.context("writing the interval log"));
    }
    let result = result.map_err(|e| anyhow::anyhow!("waiting for samples: {e:?}"))?;
    // Interrupted: the partial last interval still counts.
    if !matches!(result, WaitSetRunResult::StopRequest) {
        let seconds = last_roll.elapsed().as_secs_f64();
        tally.roll(start.elapsed().as_secs_f64(), seconds, log.as_mut())?;
    }
    let total = tally.total();
    if let Some(log) = log.as_mut() {
        log.comment(&render("run summary", &total))?;
        log.flush()?;
    }
    if receive_errors > 0 {
        eprintln!("perf monitor: {receive_errors} receive errors (publisher gone mid-read?)");
    }
    Ok(total)
}

/// Takes every message waiting on `sub`; a receive error is counted and ends the drain.
fn drain<T>(sub: &Subscriber<Ipc, T, ()>, errors: &mut u64, mut take: impl FnMut(&T))
where
    T: std::fmt::Debug + ZeroCopySend,
{
    loop {
        match sub.receive() {
            Ok(Some(s)) => take(s.payload()),
            Ok(None) => break,
            Err(_) => {
                *errors += 1;
                break;
            }
        }
    }
}

fn show(s: &IntervalSummary, tty: bool, prefix: &Prefix) {
    let mut out = std::io::stdout().lock();
    if tty {
        // Redraw in place: clear the screen, cursor home.
        let _ = write!(out, "\x1b[2J\x1b[H");
    }
    let _ = writeln!(out, "{}", render(&format!("perf monitor [{prefix}]"), s));
    let _ = out.flush();
}
