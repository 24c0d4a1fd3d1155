//! The synthetic camera live: a [`SynthSource`] publishing on the frame service of a
//! process set, as a camera would.
//!
//! Each frame is rendered straight into a loaned shared-memory slice (zero-copy: no
//! frame buffer of our own), right after the previous frame went out, so a render
//! has a whole frame period (50 ms at 20 Hz, for a ~13 ms render) before its
//! deadline; a deeper render-ahead queue would only add latency to a live pose
//! feed and hold more samples on loan. At the deadline (absolute, on
//! CLOCK_MONOTONIC, so the rate never drifts) the frame is "exposed": stamped
//! (capture time = hand-out time, as replay stamps), its true pose published on the
//! reference service with `t_ns` = that capture time, then the frame is sent and the
//! frame event notified (the [`FrameOutlet`] replay uses, so both stamp alike).
//!
//! A frame that misses its deadline by more than half a period (a render starved
//! by other work) is counted late and the schedule shifts by the delay: later
//! frames keep their spacing instead of going out in a catch-up burst.
//!
//! The poses come from the scenario, from the set's vehicle service
//! ([`LiveOptions::follow_vehicle`]: a simulated vehicle in another process; a pose
//! older than a frame period is refused, [`timing`], so a vehicle that stopped never
//! yields frames claiming an exposure long past), or
//! from a pose feed ([`SynthSource::with_pose_feed`], in-process). A frame whose pose the
//! feed does not give, or whose render fails, is published flagged corrupt with an
//! empty payload, so every frame is accounted for downstream.
//!
//! Rendering runs on its own pool of lowered-priority threads ([`pool`]), so it
//! never takes the CPU the estimator needs. After the last frame the ports stay open
//! for [`crate::replay::END_LINGER`], so subscribers get the last samples.

pub mod cli; // `synth live`: its command line, setup and closing line
pub mod pool; // the render threads, scheduled below the estimator
pub mod timing; // the camera's own latency: pose age + render, and stale poses refused

use std::time::Duration;

use estimator::Pose;
use nalgebra::Vector3;
use shm_config::bus::MessageSubscriber;
use shm_config::{clock, Bus, ReferencePose};

use crate::replay::{FrameMeta, FrameOutlet, Sent};
use crate::synth::{SynthError, SynthSource};
pub use pool::{render_pool, RenderPriority};
pub use timing::CameraTiming;

/// How to publish.
#[derive(Debug, Clone)]
pub struct LiveOptions {
    /// Frames of one pass (default: the scenario's `frames`).
    pub frames: Option<u64>,
    /// Start the scenario again after its last frame.
    pub looping: bool,
    /// Publish each frame's true pose on the reference service.
    pub publish_truth: bool,
    /// Stop after this many frames (all passes together).
    pub max_frames: Option<u64>,
    /// Wait (up to `wait_timeout`) for an estimator before the first frame.
    pub wait_for_estimator: bool,
    pub wait_timeout: Duration,
    pub priority: RenderPriority,
    /// Take each frame's pose from the vehicle service (the newest pose there), not
    /// from the scenario.
    pub follow_vehicle: bool,
}

impl Default for LiveOptions {
    fn default() -> Self {
        Self {
            frames: None,
            looping: false,
            publish_truth: true,
            max_frames: None,
            wait_for_estimator: false,
            wait_timeout: Duration::from_secs(10),
            priority: RenderPriority::default(),
            follow_vehicle: false,
        }
    }
}

/// What a live run did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LiveStats {
    pub published: u64,
    /// Published flagged corrupt (no pose from the feed, or the render failed).
    pub corrupt: u64,
    /// Of those, following a vehicle: its newest pose was too old (or unstamped, or
    /// on another clock) to be the frame's exposure.
    pub stale: u64,
    /// Published more than half a period after their deadline.
    pub late: u64,
    pub interrupted: bool,
    /// Render time, ns: total and worst frame.
    pub render_total_ns: u64,
    pub render_max_ns: u64,
    /// Monotonic time of the first and last hand-out.
    pub first_ns: u64,
    pub last_ns: u64,
    /// Following a vehicle: exposure -> sent, split into pose age and render.
    pub timing: CameraTiming,
}

/// A vehicle pose with the time it held.
type Stamped = (Pose, u64);

/// A synthetic camera ready to publish: renderer built, services open.
pub struct LiveSynth<'a> {
    bus: &'a Bus,
    source: SynthSource,
    outlet: FrameOutlet,
    pool: rayon::ThreadPool,
    opts: LiveOptions,
    /// The vehicle's poses (with `follow_vehicle`) and the newest one seen, with
    /// the time it held.
    vehicle: Option<(MessageSubscriber<ReferencePose>, Option<Stamped>)>,
    /// Recent render time, ns (a following camera starts rendering this long before
    /// its deadline, so the pose it renders is as fresh as it can be).
    render_ns: u64,
}

impl<'a> LiveSynth<'a> {
    /// Opens the services and starts the render threads (setup errors).
    pub fn open(source: SynthSource, opts: &LiveOptions, bus: &'a Bus) -> anyhow::Result<Self> {
        let vehicle = match opts.follow_vehicle {
            true => Some((
                bus.vehicle()?
                    .subscriber_builder()
                    .create()
                    .map_err(|e| anyhow::anyhow!("subscribing to the vehicle poses: {e:?}"))?,
                None,
            )),
            false => None,
        };
        Ok(Self {
            pool: render_pool(opts.priority)?,
            outlet: FrameOutlet::open(bus, "synth")?,
            source,
            opts: opts.clone(),
            bus,
            vehicle,
            render_ns: 0,
        })
    }

    pub fn source(&self) -> &SynthSource {
        &self.source
    }

    /// Publishes until the scenario (or `max_frames`) ends or a termination signal.
    pub fn run(mut self) -> anyhow::Result<LiveStats> {
        let mut stats = LiveStats::default();
        self.publish(&mut stats)?;
        if !stats.interrupted {
            self.outlet.linger(self.bus);
        }
        Ok(stats)
    }

    fn publish(&mut self, stats: &mut LiveStats) -> anyhow::Result<()> {
        if self.opts.wait_for_estimator {
            self.outlet
                .wait_for_estimator(self.bus, self.opts.wait_timeout)?;
        }
        self.outlet.connect();
        let frames = self.opts.frames.unwrap_or(self.source.scenario().frames);
        let period_ns = (1e9 / self.source.rate()) as u64;
        let pass_ns = self.source.scenario().t_ns(frames);
        let passes = if self.opts.looping { u64::MAX } else { 1 };
        let limit = self.opts.max_frames.unwrap_or(u64::MAX);
        // The first frame goes out one period from now: its render fits before.
        let mut anchor = clock::monotonic_ns() + period_ns.max(20_000_000);
        for pass in 0..passes {
            if pass > 0 {
                self.source.rewind();
                anchor += pass_ns;
            }
            for k in 0..frames {
                if stats.published >= limit {
                    return Ok(());
                }
                if self.bus.node().wait(Duration::ZERO).is_err() {
                    stats.interrupted = true;
                    return Ok(());
                }
                let t_ns = self.source.scenario().t_ns(k);
                let deadline = anchor + t_ns;
                let meta = FrameMeta {
                    source_index: k,
                    source_t_ns: t_ns,
                    looped: pass > 0 && k == 0,
                    exposure_ns: None,
                };
                let sent = self.frame(meta, deadline, stats)?;
                let now = clock::monotonic_ns();
                if stats.published == 0 {
                    stats.first_ns = now;
                }
                stats.last_ns = now;
                stats.published += 1;
                stats.corrupt += u64::from(matches!(sent, Sent::Corrupt(_)));
                let behind = now.saturating_sub(deadline);
                if behind > period_ns / 2 {
                    stats.late += 1;
                    anchor += behind;
                }
            }
        }
        Ok(())
    }

    /// Renders the next frame into a loaned sample and publishes it at `deadline`.
    ///
    /// A camera following a vehicle is exposed when it samples the vehicle's pose: it
    /// waits until one render time before the deadline, takes the newest pose, and the
    /// frame carries that pose's time as its capture time (what a real camera's
    /// exposure stamp is); it is published as soon as it is rendered. A pose older
    /// than a frame period is refused (the frame goes out corrupt, counted stale).
    fn frame(
        &mut self,
        mut meta: FrameMeta,
        mut deadline: u64,
        stats: &mut LiveStats,
    ) -> anyhow::Result<Sent> {
        let size = (self.source.width(), self.source.height());
        let period_ns = (1e9 / self.source.rate()) as u64;
        let mut sampled_ns = 0;
        if self.vehicle.is_some() {
            clock::sleep_until_ns(deadline.saturating_sub(self.render_ns));
        }
        let pose = match self.source.next_pose() {
            Ok(p) => match &mut self.vehicle {
                None => Ok(p),
                Some((sub, newest)) => {
                    let newest = newest_vehicle_pose(sub, newest);
                    sampled_ns = clock::monotonic_ns();
                    let frame = meta.source_index;
                    match newest {
                        Some((pose, t_ns)) => {
                            let max_age = timing::MAX_POSE_AGE_PERIODS * period_ns;
                            match timing::check_pose_age(t_ns, sampled_ns, max_age) {
                                Ok(_) => {
                                    meta.exposure_ns = Some(t_ns);
                                    deadline = 0;
                                    Ok(pose)
                                }
                                Err(why) => {
                                    stats.stale += 1;
                                    Err(SynthError::VehiclePose {
                                        frame,
                                        why: why.to_string(),
                                    })
                                }
                            }
                        }
                        None => Err(SynthError::NoPose { frame }),
                    }
                }
            },
            Err(e) => Err(e),
        };
        let pose = match pose {
            Ok(p) => p,
            Err(e) => {
                return self
                    .outlet
                    .send((0, 0), meta, Some(deadline), None, |_| Err(e))
            }
        };
        let truth = self.opts.publish_truth.then_some(pose);
        let (source, pool, render_ns) = (&mut self.source, &self.pool, &mut self.render_ns);
        let deadline = (deadline > 0).then_some(deadline);
        let sent = self
            .outlet
            .send(size, meta, deadline, truth.as_ref(), |buf| {
                let t0 = clock::monotonic_ns();
                // On the render pool: this thread sleeps until the frame is done.
                let done = pool.install(|| source.next_frame_at(&pose, buf));
                let took = clock::monotonic_ns() - t0;
                stats.render_total_ns += took;
                stats.render_max_ns = stats.render_max_ns.max(took);
                // A slow mean: one slow frame must not make every later one early.
                *render_ns = if *render_ns == 0 {
                    took
                } else {
                    (*render_ns * 7 + took) / 8
                };
                done.map(|_| ())
            })?;
        if let (Sent::Frame(_), Some(exposure)) = (sent, meta.exposure_ns) {
            stats
                .timing
                .record(exposure, sampled_ns, clock::monotonic_ns());
        }
        Ok(sent)
    }
}

/// The newest valid vehicle pose: drains what arrived since the last frame and keeps
/// the latest one with a finite position and a unit quaternion (a malformed message
/// is skipped, never rendered).
fn newest_vehicle_pose(
    sub: &MessageSubscriber<ReferencePose>,
    newest: &mut Option<Stamped>,
) -> Option<Stamped> {
    while let Ok(Some(r)) = sub.receive() {
        let [w, x, y, z] = r.quaternion_wxyz;
        let norm = (w * w + x * x + y * y + z * z).sqrt();
        let finite = r
            .position
            .iter()
            .chain(&r.quaternion_wxyz)
            .all(|v| v.is_finite());
        if finite && (norm - 1.0).abs() < 1e-3 {
            let [px, py, pz] = r.position;
            let pose = Pose::from_wxyz(Vector3::new(px, py, pz), w, x, y, z);
            *newest = Some((pose, r.t_ns));
        }
    }
    *newest
}
