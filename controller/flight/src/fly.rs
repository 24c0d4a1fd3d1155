//! `fly`: one closed-loop flight on a simulated clock. Every event (a camera frame, a
//! pose reaching the controller, a reference, a carrier report, a controller step)
//! has an exact time in integer nanoseconds; between events the world is stepped in
//! increments of at most 1 ms. Nothing waits on the wall clock, so a flight runs as
//! fast as the renderer and the estimator allow and the same seed gives the same
//! flight (with `EstimateDelay::Fixed`).
//!
//! Order of events at one instant: poses due are delivered, then the frame is
//! captured, then references and the carrier report, then the controller steps, so a
//! zero-latency pose is used by a step at its own capture time.

use crate::carrier_link::CarrierLink;
use crate::clock::Periodic;
use crate::config::{ConfigError, EstimateDelay, FlightConfig, ReferencePolicy};
use crate::log::{FlightLog, FrameRow, StepRow, TouchdownRecord};
use crate::vision::{camera_scenario, Vision, VisionError};
use controller::{Controller, Measurement, Mode, Source};
use estimator::Pose;
use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use std::collections::BTreeMap;
use thiserror::Error;
use vehicle_sim::{AttitudeTarget, SimError, World};

/// World step between events, ns.
const WORLD_STEP_NS: u64 = 1_000_000;

#[derive(Debug, Error)]
pub enum FlightError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("controller: {0}")]
    Controller(#[from] controller::ConfigError),
    #[error("simulator: {0}")]
    Sim(#[from] SimError),
    #[error(transparent)]
    Vision(#[from] VisionError),
}

/// Where a flight is, for a progress display.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    pub t_s: f64,
    pub duration_s: f64,
    pub mode: Mode,
}

/// A pose (or refusal) on its way to the controller.
#[derive(Debug, Clone, Copy)]
struct InFlight {
    capture_ns: u64,
    pose: Option<Pose>,
}

fn pose_of(world: &World) -> Pose {
    let c = world.camera_in_target();
    Pose::new(c.translation.vector, c.rotation)
}

fn ns_of_ms(ms: f64) -> u64 {
    (ms * 1e6).round().max(0.0) as u64
}

/// Whether the reference policy gives the controller the reference at `now`.
fn reference_wanted(policy: ReferencePolicy, ctl: &Controller, now: u64) -> bool {
    match policy {
        ReferencePolicy::Never => false,
        ReferencePolicy::Always => true,
        ReferencePolicy::SearchAndLost => ctl.takes_reference(now),
    }
}

/// Flies `cfg`; `progress` is called once a camera frame.
pub fn fly(
    cfg: &FlightConfig,
    mut progress: impl FnMut(&Progress),
) -> Result<FlightLog, FlightError> {
    let resolved = cfg.resolve()?;
    let mut world = World::new(resolved.world.clone())?;
    let mut ctl = Controller::new(resolved.controller)?;
    let mut vision = Vision::new(
        camera_scenario(cfg.frame_rate_hz, cfg.seed, cfg.faults).map_err(VisionError::from)?,
    )?;
    let mut carrier = CarrierLink::new(cfg.carrier_via_vicon);
    let mut noise = StdRng::seed_from_u64(cfg.seed ^ 0x005e_ed0f_7ef5);
    let duration_ns = (resolved.duration_s * 1e9).round() as u64;
    let after_touchdown_ns = (cfg.after_touchdown_s * 1e9).round() as u64;
    let added_ns = ns_of_ms(cfg.added_latency_ms);

    let mut frames = Periodic::new(cfg.frame_rate_hz);
    let mut steps = Periodic::new(cfg.controller_rate_hz);
    let mut references = Periodic::new(cfg.reference_rate_hz);
    // Keyed by (delivery time, capture time): delivery order is time order even when
    // measured delays vary from frame to frame.
    let mut pending: BTreeMap<(u64, u64), InFlight> = BTreeMap::new();

    let mut log = FlightLog {
        config: cfg.clone(),
        commanded: resolved.controller.plan.setpoint,
        lost_timeout_s: resolved.controller.modes.lost_timeout_s,
        frames: Vec::new(),
        steps: Vec::new(),
        touchdown: None,
        flown_s: 0.0,
        carrier_refused: 0,
        setpoints_refused: 0,
    };
    let mut seen_target = false;
    let mut in_view_throughout = true;
    let mut now: u64 = 0;
    loop {
        // 1. Poses due.
        while let Some(entry) = pending.first_entry() {
            if entry.key().0 > now {
                break;
            }
            let d = entry.remove();
            match d.pose {
                Some(p) => {
                    ctl.on_pose(&Measurement {
                        capture_ns: d.capture_ns,
                        position: p.position,
                        rotation: p.rotation,
                        sigma: None,
                        source: Source::Vision,
                    });
                }
                None => ctl.on_refused(d.capture_ns),
            }
        }
        // 2. A camera frame.
        if frames.due(now) {
            let truth = pose_of(&world);
            let t_s = now as f64 * 1e-9;
            let blackout = cfg.blackouts_s.iter().any(|w| t_s >= w[0] && t_s < w[1]);
            let reference = cfg.estimator_reference.then_some(truth);
            let s = vision.sight(&truth, now, blackout, reference.as_ref())?;
            let delay = match cfg.estimate_delay {
                EstimateDelay::Measured => s.estimate_ns,
                EstimateDelay::Fixed { ms } => ns_of_ms(ms),
            } + added_ns;
            let pose = s.estimate.ok().map(|f| f.pose);
            seen_target |= pose.is_some();
            if seen_target && world.touchdown().is_none() {
                in_view_throughout &= s.in_view;
            }
            let delivered_ns = now.saturating_add(delay);
            pending.insert(
                (delivered_ns, now),
                InFlight {
                    capture_ns: now,
                    pose,
                },
            );
            log.frames.push(FrameRow {
                t_ns: now,
                truth,
                estimate: pose,
                reason: s.estimate.err(),
                source: s.source,
                in_view: s.in_view,
                delivered_ns,
            });
            progress(&Progress {
                t_s,
                duration_s: resolved.duration_s,
                mode: ctl.mode(),
            });
        }
        // 3. Reference and carrier report.
        if references.due(now) {
            if reference_wanted(cfg.reference, &ctl, now) {
                let truth = pose_of(&world);
                let n = Vector3::from_fn(|_, _| {
                    cfg.reference_noise_m * noise.sample::<f64, _>(StandardNormal)
                });
                ctl.on_reference(&Measurement {
                    capture_ns: now,
                    position: truth.position + n,
                    rotation: truth.rotation,
                    sigma: None,
                    source: Source::Reference,
                });
            }
            let report = carrier.report(
                now,
                &world.carrier_in_world(),
                world.carrier_velocity_world(),
            );
            match report {
                Some(v) if ctl.on_carrier(now, v).is_ok() => {}
                _ => log.carrier_refused += 1,
            }
        }
        // 4. The controller.
        if steps.due(now) {
            if cfg.contact_report && world.landed() {
                ctl.on_contact(now);
            }
            let cmd = ctl.step(now);
            let target = AttitudeTarget {
                attitude: cmd.attitude,
                thrust_n: cmd.thrust_n,
            };
            if !world.set_target(target, now as f64 * 1e-9) {
                log.setpoints_refused += 1;
            }
            let tel = ctl.telemetry();
            log.steps.push(StepRow {
                t_ns: now,
                mode: cmd.mode,
                setpoint: cmd.position_setpoint,
                yaw_setpoint: cmd.yaw_setpoint,
                attitude: cmd.attitude,
                thrust_n: cmd.thrust_n,
                command_valid: cmd.valid,
                estimated_position: tel.position,
                estimated_velocity: tel.velocity,
                truth: pose_of(&world),
                truth_velocity: world.camera_velocity_in_target(),
            });
        }
        if log.touchdown.is_none() {
            if let Some(td) = world.touchdown() {
                log.touchdown = Some(TouchdownRecord {
                    t_ns: (td.t_s * 1e9).round() as u64,
                    camera: Pose::new(
                        td.camera_in_target.translation.vector,
                        td.camera_in_target.rotation,
                    ),
                    on_surface: td.on_surface,
                    vertical_speed: td.vertical_speed,
                    horizontal_speed: td.horizontal_speed_rel_surface,
                    target_in_view_throughout: in_view_throughout,
                });
            }
        }
        let settled = log
            .touchdown
            .is_some_and(|td| now >= td.t_ns.saturating_add(after_touchdown_ns))
            && matches!(ctl.mode(), Mode::Idle);
        let overdue = log
            .touchdown
            .is_some_and(|td| now >= td.t_ns.saturating_add(after_touchdown_ns + 5_000_000_000));
        if now >= duration_ns || settled || overdue {
            break;
        }
        // Advance to the next event.
        let mut next = frames
            .next_ns()
            .min(steps.next_ns())
            .min(references.next_ns())
            .min(duration_ns);
        if let Some((&(at, _), _)) = pending.first_key_value() {
            next = next.min(at);
        }
        while now < next {
            let dt = (next - now).min(WORLD_STEP_NS);
            world.try_step(dt as f64 * 1e-9)?;
            now += dt;
        }
    }
    log.flown_s = now as f64 * 1e-9;
    Ok(log)
}
