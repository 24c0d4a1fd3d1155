//! `Controller`: the pieces wired together. Poses go through a sanity check, are
//! moved from the camera to the CoG (the point whose acceleration the thrust sets)
//! and offered to the estimator; each `step` asks the mode machine what to do, runs
//! the position loop, records the commanded acceleration for the estimator's
//! latency compensation and returns a command that is finite whatever came in.

use crate::attitude::{attitude_from_axis, ThrustLimits};
use crate::carrier::{CarrierError, CarrierTracker};
use crate::config::{ConfigError, ControllerConfig, EstimatorKind};
use crate::control::{LoopInput, PositionController};
use crate::interface::{Command, Fusion, Measurement, Mode, Source, Telemetry};
use crate::modes::{CarrierPhase, ModeInputs, ModeMachine, Steering};
use crate::state::{
    ButterworthVelocity, Estimate, KalmanParams, LatencyKalman, PositionFix, VelocityEstimator,
    VelocityStep,
};
use crate::transient::StepTransient;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// Carrier reports further apart than this are not turned into velocity steps (the
/// estimator's disturbance state absorbs the change instead), s.
const MAX_STEP_GAP_S: f64 = 0.2;

/// A contact report counts for this long, ns.
const CONTACT_VALID_NS: u64 = 200_000_000;

/// R_BC: camera x = body forward, camera y = body right, camera z = body down.
fn r_bc() -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0)))
}

/// The rotation is a finite unit quaternion and the position finite and within 1 km.
fn is_sane(m: &Measurement) -> bool {
    let q = m.rotation.as_ref().coords;
    q.iter().all(|v| v.is_finite())
        && (q.norm() - 1.0).abs() < 1e-6
        && m.position.iter().all(|v| v.is_finite() && v.abs() < 1e3)
        && m.sigma
            .is_none_or(|s| s.iter().all(|v| v.is_finite() && *v > 0.0 && *v < 1e3))
}

/// See the module documentation.
pub struct Controller {
    cfg: ControllerConfig,
    estimator: Box<dyn VelocityEstimator>,
    position_loop: PositionController,
    modes: ModeMachine,
    carrier: CarrierTracker,
    /// The setpoint offset flying out the carrier's abrupt velocity steps.
    transient: StepTransient,
    /// R_TB of the newest accepted pose (level until one arrives).
    body_rotation: UnitQuaternion<f64>,
    last_vision_ns: Option<u64>,
    vision_run: u32,
    last_reference_ns: Option<u64>,
    /// The filter's newest fused pose was a reference (not vision).
    anchored_on_reference: bool,
    contact_ns: Option<u64>,
    last_fusion: Fusion,
    last_innovation: Option<Vector3<f64>>,
    refused: u64,
    gated: u64,
    blind_since: Option<u64>,
    /// The attitude loop's lagged response to the commanded acceleration.
    accel_effective: Vector3<f64>,
    /// The first of the attitude loop's two poles.
    accel_stage: Vector3<f64>,
    last_step_ns: Option<u64>,
    last_step_dt: f64,
    last_thrust: f64,
    last_estimate: Option<Estimate>,
    telemetry: Telemetry,
}

impl Controller {
    pub fn new(cfg: ControllerConfig) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let e = &cfg.estimator;
        let estimator: Box<dyn VelocityEstimator> = match e.kind {
            EstimatorKind::Kalman => Box::new(LatencyKalman::new(KalmanParams {
                accel_noise: e.accel_noise,
                disturbance_noise: [
                    e.disturbance_noise,
                    e.disturbance_noise,
                    e.disturbance_noise_z,
                ],
                gate_chi2: e.gate_chi2,
                gate_restart_after: e.gate_restart_after,
                restart_consistency_m: e.restart_consistency_m,
                history_s: e.history_s,
                max_future_s: e.max_future_s,
                initial_velocity_sigma: 0.5,
                initial_disturbance_sigma: 1.0,
            })),
            EstimatorKind::Butterworth => Box::new(ButterworthVelocity::new(
                e.butterworth_cutoff_hz,
                e.pose_rate_hz,
            )),
        };
        let limits = ThrustLimits {
            mass_kg: cfg.vehicle.mass_kg,
            gravity: cfg.vehicle.gravity,
            tilt_max_rad: cfg.control.tilt_max_rad,
            thrust_min_n: cfg.control.thrust_min_n,
            thrust_max_n: cfg.control.thrust_max_n,
        };
        let modes = ModeMachine::new(
            cfg.modes,
            cfg.plan,
            cfg.vehicle.camera_above_gear,
            cfg.control.approach_speed,
        );
        let hover = cfg.vehicle.mass_kg * cfg.vehicle.gravity;
        Ok(Self {
            estimator,
            position_loop: PositionController::new(cfg.control, limits),
            modes,
            carrier: CarrierTracker::new(cfg.carrier),
            transient: StepTransient::new(cfg.carrier.step_omega, cfg.carrier.step_accel_max),
            body_rotation: UnitQuaternion::identity(),
            last_vision_ns: None,
            vision_run: 0,
            last_reference_ns: None,
            anchored_on_reference: false,
            contact_ns: None,
            last_fusion: Fusion::None,
            last_innovation: None,
            refused: 0,
            gated: 0,
            blind_since: None,
            accel_effective: Vector3::zeros(),
            accel_stage: Vector3::zeros(),
            last_step_ns: None,
            last_step_dt: 0.0,
            last_thrust: hover,
            last_estimate: None,
            telemetry: Telemetry {
                now_ns: 0,
                mode: Mode::Search,
                position: None,
                velocity: None,
                disturbance: None,
                position_setpoint: cfg.plan.setpoint,
                innovation: None,
                last_fusion: Fusion::None,
                tracking_error: 0.0,
                cone_radius: cfg.modes.cone_r0,
                carrier_velocity: Vector3::zeros(),
                refused: 0,
                gated: 0,
            },
            cfg,
        })
    }

    pub fn mode(&self) -> Mode {
        self.modes.mode()
    }

    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    pub fn telemetry(&self) -> Telemetry {
        self.telemetry
    }

    /// Camera pose -> CoG fix with the measurement's own attitude. Its sigma is the
    /// measurement's own, but never below `floor_sigma`: a pose's sigma is its fit's,
    /// which does not know the model errors it leaves (on renders the moire y at
    /// heading 0 is off by up to 1 mm in runs of frames), so the real-time process
    /// (poses with sigmas) and the lock-stepped flights (without) weigh them alike.
    fn fix_of(&self, m: &Measurement, floor_sigma: f64) -> (PositionFix, UnitQuaternion<f64>) {
        let r_tb = m.rotation * UnitQuaternion::from_rotation_matrix(&r_bc()).inverse();
        let position = m.position - r_tb * self.cfg.vehicle.t_bc;
        let sigma = m.sigma.map_or(Vector3::repeat(floor_sigma), |s| {
            Vector3::new(s[0], s[1], s[2]).map(|v| v.max(floor_sigma))
        });
        (
            PositionFix {
                capture_ns: m.capture_ns,
                position,
                sigma,
            },
            r_tb,
        )
    }

    /// A vision (or, routed on, reference) pose. Returns what the estimator made of it.
    pub fn on_pose(&mut self, m: &Measurement) -> Fusion {
        if m.source == Source::Reference {
            return self.on_reference(m);
        }
        if !is_sane(m) {
            self.on_refused(m.capture_ns);
            self.last_fusion = Fusion::Malformed;
            return Fusion::Malformed;
        }
        let (fix, r_tb) = self.fix_of(m, self.cfg.estimator.vision_sigma_m);
        let res = self.estimator.fuse(&fix);
        self.last_fusion = res.fusion;
        self.last_innovation = res.innovation.or(self.last_innovation);
        match res.fusion {
            Fusion::Accepted { .. } | Fusion::Initialised => {
                self.vision_run = self.vision_run.saturating_add(1);
                self.last_vision_ns = Some(
                    self.last_vision_ns
                        .map_or(m.capture_ns, |t| t.max(m.capture_ns)),
                );
                self.body_rotation = r_tb;
            }
            Fusion::Gated { .. } | Fusion::Malformed => {
                self.vision_run = 0;
                self.gated += 1;
            }
            // Captured before the newest reference the filter took: the target was
            // seen all the same. Counting it lets vision take over from the reference
            // (a camera's poses always arrive later than a mocap's); once vision
            // steers, references stop and the next poses are newer than the last.
            Fusion::Stale if self.anchored_on_reference => {
                self.vision_run = self.vision_run.saturating_add(1);
                self.last_vision_ns = Some(
                    self.last_vision_ns
                        .map_or(m.capture_ns, |t| t.max(m.capture_ns)),
                );
            }
            Fusion::Stale | Fusion::Future | Fusion::None => {}
        }
        if matches!(res.fusion, Fusion::Accepted { .. } | Fusion::Initialised) {
            self.anchored_on_reference = false;
        }
        res.fusion
    }

    /// A frame the estimator refused (no pose): breaks the run of valid poses.
    pub fn on_refused(&mut self, _capture_ns: u64) {
        self.vision_run = 0;
        self.refused += 1;
    }

    /// Whether a reference captured at `t_ns` would be fused: not on the ground, and
    /// not while vision steers with a current pose, so a reference that disagrees
    /// with the target never pulls a landing. Between vision poses that stopped
    /// (the target left the view in a reversal's tilt, a faulted frame) the
    /// reference keeps the estimate from dead-reckoning on: the descent itself still
    /// waits for vision (`modes`).
    pub fn takes_reference(&self, t_ns: u64) -> bool {
        match self.modes.mode() {
            Mode::Touchdown | Mode::Idle => false,
            Mode::Hover | Mode::Descend => self.last_vision_ns.is_none_or(|v| {
                t_ns.saturating_sub(v) as f64 * 1e-9 > self.cfg.modes.reference_after_vision_s
            }),
            Mode::Search | Mode::Acquire | Mode::Hold | Mode::Climb => true,
        }
    }

    /// A reference pose: fused when `takes_reference` says so.
    pub fn on_reference(&mut self, m: &Measurement) -> Fusion {
        if !self.takes_reference(m.capture_ns) {
            return Fusion::None;
        }
        if !is_sane(m) {
            return Fusion::Malformed;
        }
        let (fix, r_tb) = self.fix_of(m, self.cfg.estimator.reference_sigma_m);
        let res = self.estimator.fuse(&fix);
        if matches!(res.fusion, Fusion::Accepted { .. } | Fusion::Initialised) {
            self.anchored_on_reference = true;
            self.last_reference_ns = Some(
                self.last_reference_ns
                    .map_or(m.capture_ns, |t| t.max(m.capture_ns)),
            );
            if self.last_vision_ns.is_none() {
                self.body_rotation = r_tb;
            }
        }
        res.fusion
    }

    /// The carrier's velocity in W at `t_ns`. A change of it since the previous report
    /// is handed to the estimator as a step of T's velocity, dated midway between the
    /// two reports: the poses captured after it (which arrive a latency later) are then
    /// predicted with it instead of being gated as outliers.
    pub fn on_carrier(&mut self, t_ns: u64, velocity: Vector3<f64>) -> Result<(), CarrierError> {
        let before = self.carrier.last_report();
        let abrupt = self.carrier.on_report(t_ns, velocity)?;
        let flying = !matches!(self.modes.mode(), Mode::Idle | Mode::Touchdown);
        if let (Some((t0, v0)), Some((t1, v1))) = (before, self.carrier.last_report()) {
            let gap_s = t1.saturating_sub(t0) as f64 * 1e-9;
            let dv = v1 - v0;
            let t_step = t0 + (t1.saturating_sub(t0)) / 2;
            if let (true, Some(step)) = (flying, abrupt) {
                self.transient.on_step(t_step, step);
            }
            if flying && t1 > t0 && gap_s <= MAX_STEP_GAP_S && dv != Vector3::zeros() {
                self.estimator.record_velocity_step(VelocityStep {
                    t_ns: t_step,
                    dv,
                    // Uniform over the gap between the reports, and the reports'
                    // own lag.
                    time_variance_s2: gap_s * gap_s / 12.0
                        + self.cfg.carrier.step_time_sigma_s.powi(2),
                });
            }
        }
        Ok(())
    }

    /// The vehicle reports ground contact (landing gear switch, autopilot's land
    /// detector).
    pub fn on_contact(&mut self, t_ns: u64) {
        self.contact_ns = Some(t_ns);
    }

    /// What the carrier allows the final stretch of a descent: a reversal throws the
    /// vehicle several centimetres off (the carrier's velocity step takes the
    /// airframe a few tenths of a second to follow), so the gear must not meet the
    /// surface just after one, nor just before the next is due.
    fn carrier_phase(&self, now_ns: u64) -> CarrierPhase {
        let m = &self.cfg.modes;
        let secs = |a: u64, b: u64| b.saturating_sub(a) as f64 * 1e-9;
        let recent = self
            .carrier
            .last_reversal_ns()
            .is_some_and(|t| secs(t, now_ns) < m.reversal_settle_s);
        // Due within `within`, or overdue: a reversal a little later than the last
        // interval predicts (the reports date it to within their spacing) still
        // counts until it is seen or a settle time has passed without it.
        let due = |within: f64| {
            self.carrier.next_reversal_ns().is_some_and(|t| {
                if t >= now_ns {
                    secs(now_ns, t) < within
                } else {
                    secs(t, now_ns) < m.reversal_settle_s
                }
            })
        };
        // One reversal seen, its interval not yet known: a shuttle whose next turn
        // cannot be predicted; wait (boundedly) for the second to learn it.
        let learning = self.carrier.next_reversal_ns().is_none()
            && self
                .carrier
                .last_reversal_ns()
                .is_some_and(|t| secs(t, now_ns) < m.reversal_learn_s);
        let swinging = self
            .carrier
            .last_reversal_ns()
            .is_some_and(|t| secs(t, now_ns) < m.reversal_abort_s);
        if swinging || due(m.reversal_abort_s) {
            CarrierPhase::Abort
        } else if recent || due(m.reversal_lookahead_s) || learning {
            CarrierPhase::Hold
        } else {
            CarrierPhase::Clear
        }
    }

    fn camera_of(&self, cog: Vector3<f64>) -> Vector3<f64> {
        cog + self.body_rotation * self.cfg.vehicle.t_bc
    }

    /// One control step at `now_ns`.
    pub fn step(&mut self, now_ns: u64) -> Command {
        let dt = self
            .last_step_ns
            .map_or(0.0, |t| (now_ns.saturating_sub(t) as f64 * 1e-9).min(0.1));
        if dt > 0.0 {
            self.last_step_dt = dt;
        }
        self.last_step_ns = Some(now_ns);
        let est = self.estimator.estimate(now_ns);
        self.last_estimate = est;
        let secs = |t: u64| now_ns.saturating_sub(t) as f64 * 1e-9;
        let inputs = ModeInputs {
            now_ns,
            last_vision_ns: self.last_vision_ns,
            vision_run: self.vision_run,
            reference_fresh: self
                .last_reference_ns
                .is_some_and(|t| secs(t) <= self.cfg.modes.reference_timeout_s),
            position: est.map(|e| self.camera_of(e.position)),
            velocity: est.map(|e| e.velocity),
            resting_velocity: self.estimator.anchored().map(|e| e.velocity),
            carrier: self.carrier_phase(now_ns),
            contact: self
                .contact_ns
                .is_some_and(|t| now_ns.saturating_sub(t) <= CONTACT_VALID_NS),
        };
        let g = self.modes.step(&inputs);
        let heading = -self.cfg.plan.yaw;
        let level = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), heading);
        let setpoint_cog = g.position_setpoint - level * self.cfg.vehicle.t_bc;
        let carrier_v = self.carrier.velocity(now_ns);
        let offset = self.transient.advance(now_ns);
        // What moves the vehicle relative to the world: the carrier's smooth
        // acceleration and the shaped return after its steps.
        let motion_ff = self.carrier.acceleration(now_ns) + offset.acceleration;
        let mut ff = motion_ff;
        let hover = self.cfg.vehicle.mass_kg * self.cfg.vehicle.gravity;
        let (attitude, thrust, relative_accel, valid, velocity_used) = match (g.steering, est) {
            (Steering::Track, Some(e)) => {
                self.blind_since = None;
                ff += self.cfg.vehicle.drag_per_s * (carrier_v + e.velocity);
                let out = self.position_loop.update(
                    now_ns,
                    &LoopInput {
                        position: e.position,
                        velocity: e.velocity,
                        disturbance: e.disturbance,
                        position_setpoint: setpoint_cog + offset.position,
                        velocity_setpoint: g.velocity_setpoint + offset.velocity,
                        position_feedback: true,
                        feedforward: ff,
                        heading,
                    },
                );
                (
                    out.attitude,
                    out.thrust_n,
                    out.relative_accel,
                    true,
                    e.velocity,
                )
            }
            (Steering::Track, None) | (Steering::Blind, _) => {
                let since = *self.blind_since.get_or_insert(now_ns);
                let w = (-secs(since) / self.cfg.modes.velocity_decay_s).exp();
                let decay = Vector3::new(w, w, 1.0);
                // Horizontal velocity and disturbance fade as they go unobserved. The
                // vertical velocity (dead-reckoned through the commands) is damped in
                // full, and an estimated upward disturbance is not trusted: it is often
                // the drag of the interrupted descent, which vanishes as the vehicle
                // stops, and trusting it would let the vehicle sink blind.
                // The estimator's dead reckoning integrated that disturbance since the
                // newest pose; take it back out of the vertical velocity.
                let unseen = self.estimator.newest_capture_ns().map_or(0.0, secs);
                let (v, d) = est.map_or((Vector3::zeros(), Vector3::zeros()), |e| {
                    let mut d = e.disturbance.component_mul(&decay);
                    let mut v = e.velocity.component_mul(&decay);
                    let distrusted = d.z.max(0.0);
                    d.z -= distrusted;
                    v.z -= distrusted * unseen;
                    (v, d)
                });
                let out = self.position_loop.update(
                    now_ns,
                    &LoopInput {
                        position: Vector3::zeros(),
                        velocity: v,
                        disturbance: d,
                        position_setpoint: Vector3::zeros(),
                        velocity_setpoint: g.velocity_setpoint,
                        position_feedback: false,
                        // Blind, the velocity estimate fades (above), so the shaped
                        // offset would have nothing consistent to be tracked against.
                        feedforward: ff - offset.acceleration,
                        heading,
                    },
                );
                let relative = out.relative_accel - offset.acceleration;
                (out.attitude, out.thrust_n, relative, false, v)
            }
            (Steering::SpoolDown { fraction }, _) => {
                self.position_loop.reset();
                let t = self.last_thrust.min(hover) * fraction;
                (level, t, Vector3::zeros(), false, Vector3::zeros())
            }
            (Steering::Off, _) => {
                self.position_loop.reset();
                (level, 0.0, Vector3::zeros(), false, Vector3::zeros())
            }
        };
        if !matches!(g.steering, Steering::SpoolDown { .. }) {
            self.last_thrust = thrust;
        }
        // In flight the vehicle's own acceleration (through the attitude loop's lag)
        // minus the carrier's whole acceleration (no lag: an abrupt reversal's
        // velocity step moves the relative pose at once) is what the estimator
        // predicts with. On the ground (spool-down, idle) nothing moves relative to T.
        let flying = matches!(g.steering, Steering::Track | Steering::Blind);
        let vehicle_accel = if flying {
            relative_accel + motion_ff
        } else {
            Vector3::zeros()
        };
        // The estimator predicts with the first-order responses of the attitude loop
        // (horizontal: the thrust axis tilts) and of the motors (vertical).
        let lag = |tau: f64| {
            if tau > 0.0 {
                1.0 - (-self.last_step_dt / tau).exp()
            } else {
                1.0
            }
        };
        // Horizontal: two equal poles (the attitude loop responds like a critically
        // damped second order); vertical: one pole (the motors).
        let (a_xy, a_z) = (
            lag(self.cfg.vehicle.attitude_tau_s),
            lag(self.cfg.vehicle.thrust_tau_s),
        );
        let first = Vector3::new(a_xy, a_xy, 1.0);
        let second = Vector3::new(a_xy, a_xy, a_z);
        self.accel_stage += first.component_mul(&(vehicle_accel - self.accel_stage));
        self.accel_effective += second.component_mul(&(self.accel_stage - self.accel_effective));
        // The carrier's own motion reaches the estimator as velocity steps (on_carrier).
        self.estimator
            .record_acceleration(now_ns, self.accel_effective);

        let mut cmd = Command {
            mode: g.mode,
            attitude,
            thrust_n: thrust,
            position_setpoint: g.position_setpoint,
            velocity_setpoint: g.velocity_setpoint,
            yaw_setpoint: self.cfg.plan.yaw,
            pose_capture_ns: self.estimator.newest_capture_ns().unwrap_or(0),
            valid,
        };
        let finite = cmd.attitude.coords.iter().all(|v| v.is_finite())
            && cmd.thrust_n.is_finite()
            && cmd
                .position_setpoint
                .iter()
                .chain(cmd.velocity_setpoint.iter())
                .all(|v| v.is_finite());
        if !finite {
            // Unreachable with validated config and sane-checked inputs; if it ever
            // happens, level at hover thrust and start the estimate afresh.
            self.estimator.reset();
            self.position_loop.reset();
            self.accel_effective = Vector3::zeros();
            self.accel_stage = Vector3::zeros();
            cmd.attitude = attitude_from_axis(&Vector3::z(), 0.0);
            cmd.thrust_n = if g.mode == Mode::Idle { 0.0 } else { hover };
            cmd.position_setpoint = self.cfg.plan.setpoint;
            cmd.velocity_setpoint = Vector3::zeros();
            cmd.valid = false;
        }
        self.telemetry = Telemetry {
            now_ns,
            mode: g.mode,
            position: inputs.position,
            velocity: est.map(|_| velocity_used),
            disturbance: est.map(|e| e.disturbance),
            position_setpoint: cmd.position_setpoint,
            innovation: self.last_innovation,
            last_fusion: self.last_fusion,
            tracking_error: g.tracking_error,
            cone_radius: g.cone_radius,
            carrier_velocity: carrier_v,
            refused: self.refused,
            gated: self.gated,
        };
        cmd
    }
}
