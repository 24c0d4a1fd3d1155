//! The flight-mode state machine: which poses steer, where the setpoint goes, and
//! when to descend, stop, climb or disarm. It never sees raw poses, only their
//! consequences (fresh or not, how many in a row were valid, the estimate), so its
//! rules read like the mission:
//!
//! Search -> Acquire (a valid vision pose) -> Hover (N in a row) -> Descend (after
//! hover_s, Land plans) -> Touchdown (contact, or the surface stops the descent) ->
//! Idle. Hover/Descend -> Hold when no valid vision pose came for lost_timeout;
//! Hold -> Climb after climb_timeout; any of them -> Acquire -> back to what was
//! interrupted. The setpoint descends only inside the cone r0 + k * height, and never
//! without a valid pose: blind steering only holds or climbs.

use crate::config::{ModesConfig, Plan, PlanKind};
use crate::interface::Mode;
use nalgebra::Vector3;

/// Longest interval a setpoint ramp advances at once, s.
const MAX_DT_S: f64 = 0.1;

/// What the machine sees each step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeInputs {
    pub now_ns: u64,
    /// Capture stamp of the newest vision pose the estimator accepted.
    pub last_vision_ns: Option<u64>,
    /// Consecutive accepted vision poses (a refused or gated one resets it).
    pub vision_run: u32,
    /// A reference pose younger than the reference timeout was fused.
    pub reference_fresh: bool,
    /// Estimated camera position and velocity relative to T.
    pub position: Option<Vector3<f64>>,
    pub velocity: Option<Vector3<f64>>,
    /// Velocity relative to T as the newest poses say it, not propagated through the
    /// commands since (on the ground the vehicle does not follow them); None: use
    /// `velocity`.
    pub resting_velocity: Option<Vector3<f64>>,
    /// Whether the carrier lets the final stretch be flown.
    pub carrier: CarrierPhase,
    /// The vehicle reported ground contact.
    pub contact: bool,
}

/// What the carrier's reversals allow the final stretch of a descent (the last
/// `commit_height` above touchdown), where a reversal's swing would reach the surface.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CarrierPhase {
    /// No reversal near (or no carrier): descend.
    #[default]
    Clear,
    /// A reversal just past or due soon: do not enter the final stretch.
    Hold,
    /// A reversal under way or imminent: leave the final stretch, back up to its top
    /// (unless the gear is already at the surface).
    Abort,
}

/// How the position loop is to be run this step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Steering {
    /// Full position/velocity feedback on the setpoint.
    Track,
    /// No current pose: velocity-only, level, at the vertical speed of the velocity
    /// setpoint (0 or climbing: never negative).
    Blind,
    /// Thrust scaled by `fraction` (1 -> 0), level: the spool-down after touchdown.
    SpoolDown { fraction: f64 },
    /// Disarmed.
    Off,
}

/// The machine's decision for one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Guidance {
    pub mode: Mode,
    pub steering: Steering,
    /// Camera position and velocity setpoints relative to T.
    pub position_setpoint: Vector3<f64>,
    pub velocity_setpoint: Vector3<f64>,
    /// Horizontal tracking error and the cone radius at this height, metres.
    pub tracking_error: f64,
    pub cone_radius: f64,
}

/// See the module documentation.
#[derive(Debug, Clone)]
pub struct ModeMachine {
    cfg: ModesConfig,
    plan: Plan,
    touchdown_height: f64,
    approach_speed: f64,
    mode: Mode,
    /// Where Acquire falls back to when the poses stop again.
    acquire_from: Mode,
    /// Where Acquire leads to: Hover, or Descend when a descent was interrupted.
    resume: Mode,
    entered_ns: u64,
    lost_since_ns: u64,
    setpoint: Vector3<f64>,
    velocity_setpoint: Vector3<f64>,
    /// The setpoint follows the estimate until a tracking mode takes it over.
    setpoint_live: bool,
    last_ns: Option<u64>,
    touchdown_since: Option<u64>,
}

impl ModeMachine {
    /// `camera_above_gear` fixes the camera height at touchdown.
    pub fn new(cfg: ModesConfig, plan: Plan, camera_above_gear: f64, approach_speed: f64) -> Self {
        Self {
            cfg,
            plan,
            touchdown_height: plan.touchdown_height(camera_above_gear),
            approach_speed,
            mode: Mode::Search,
            acquire_from: Mode::Search,
            resume: Mode::Hover,
            entered_ns: 0,
            lost_since_ns: 0,
            setpoint: plan.setpoint,
            velocity_setpoint: Vector3::zeros(),
            setpoint_live: false,
            last_ns: None,
            touchdown_since: None,
        }
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }

    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// Camera height at which the gear meets the surface.
    pub fn touchdown_height(&self) -> f64 {
        self.touchdown_height
    }

    fn enter(&mut self, mode: Mode, now_ns: u64) {
        self.mode = mode;
        self.entered_ns = now_ns;
        self.touchdown_since = None;
    }

    fn since(now_ns: u64, t_ns: u64) -> f64 {
        now_ns.saturating_sub(t_ns) as f64 * 1e-9
    }

    /// Moves the setpoint towards `target` at the approach speed; returns true when
    /// it is there.
    fn approach(&mut self, target: Vector3<f64>, dt: f64, axes: Vector3<f64>) -> bool {
        let delta = (target - self.setpoint).component_mul(&axes);
        let dist = delta.norm();
        let step = self.approach_speed * dt;
        if dist <= step || dist < 1e-9 {
            self.setpoint += delta;
            self.velocity_setpoint = self
                .velocity_setpoint
                .component_mul(&(Vector3::repeat(1.0) - axes));
            true
        } else {
            self.setpoint += delta * (step / dist);
            let v = delta * (self.approach_speed / dist);
            self.velocity_setpoint = self
                .velocity_setpoint
                .component_mul(&(Vector3::repeat(1.0) - axes))
                + v;
            false
        }
    }

    fn lost_fallback(&self, now_ns: u64) -> Mode {
        if self.acquire_from == Mode::Search {
            Mode::Search
        } else if Self::since(now_ns, self.lost_since_ns) >= self.cfg.climb_timeout_s {
            Mode::Climb
        } else {
            Mode::Hold
        }
    }

    /// One decision at `inp.now_ns`.
    pub fn step(&mut self, inp: &ModeInputs) -> Guidance {
        let now = inp.now_ns;
        let dt = self
            .last_ns
            .map_or(0.0, |t| Self::since(now, t).min(MAX_DT_S));
        self.last_ns = Some(now);
        let vision_fresh = inp
            .last_vision_ns
            .is_some_and(|t| Self::since(now, t) <= self.cfg.lost_timeout_s);
        let seeing = vision_fresh && inp.vision_run >= 1;
        self.transition(inp, vision_fresh, seeing);
        self.guide(inp, dt)
    }

    fn transition(&mut self, inp: &ModeInputs, vision_fresh: bool, seeing: bool) {
        let now = inp.now_ns;
        match self.mode {
            Mode::Idle => {}
            Mode::Touchdown => {
                if Self::since(now, self.entered_ns) >= self.cfg.spool_down_s {
                    self.enter(Mode::Idle, now);
                }
            }
            Mode::Search | Mode::Hold | Mode::Climb => {
                if self.mode == Mode::Hold
                    && Self::since(now, self.lost_since_ns) >= self.cfg.climb_timeout_s
                {
                    self.enter(Mode::Climb, now);
                }
                if seeing {
                    self.acquire_from = self.mode;
                    self.enter(Mode::Acquire, now);
                }
            }
            Mode::Acquire => {
                if seeing && inp.vision_run >= self.cfg.acquire_count {
                    self.setpoint_live = true;
                    self.enter(self.resume, now);
                } else if !vision_fresh {
                    let back = self.lost_fallback(now);
                    self.enter(back, now);
                }
            }
            Mode::Hover | Mode::Descend => {
                if !vision_fresh {
                    self.resume = self.mode;
                    self.lost_since_ns = inp.last_vision_ns.unwrap_or(now);
                    self.acquire_from = Mode::Hold;
                    self.enter(Mode::Hold, now);
                    if Self::since(now, self.lost_since_ns) >= self.cfg.climb_timeout_s {
                        self.enter(Mode::Climb, now);
                    }
                } else if self.mode == Mode::Hover
                    && self.plan.kind == PlanKind::Land
                    && Self::since(now, self.entered_ns) >= self.plan.hover_s
                {
                    self.enter(Mode::Descend, now);
                } else if self.mode == Mode::Descend && self.touched_down(inp) {
                    self.enter(Mode::Touchdown, now);
                }
            }
        }
    }

    /// Contact reported, or: commanded below the measured height, the measured height
    /// near the surface and hardly moving, for the dwell time.
    fn touched_down(&mut self, inp: &ModeInputs) -> bool {
        if inp.contact {
            return true;
        }
        let (Some(p), Some(v)) = (inp.position, inp.resting_velocity.or(inp.velocity)) else {
            self.touchdown_since = None;
            return false;
        };
        let c = &self.cfg;
        // Held up by the surface (commanded below where it stays), or at the
        // touchdown height itself: a vehicle that sank onto the surface while its
        // setpoint waited a little above it (the cone) is resting there too, and its
        // estimator, which sees it not follow the commands, would otherwise drift.
        let supported = p.z - self.setpoint.z > c.touchdown_margin
            || (p.z - self.touchdown_height).abs() < c.touchdown_on_surface;
        let resting = supported
            && v.z.abs() < c.touchdown_speed
            && (p.z - self.touchdown_height).abs() < c.touchdown_window;
        if !resting {
            self.touchdown_since = None;
            return false;
        }
        let since = *self.touchdown_since.get_or_insert(inp.now_ns);
        Self::since(inp.now_ns, since) >= c.touchdown_dwell_s
    }

    fn guide(&mut self, inp: &ModeInputs, dt: f64) -> Guidance {
        let now = inp.now_ns;
        // Which mode's steering applies: Acquire keeps doing what it came from.
        let acting = if self.mode == Mode::Acquire {
            self.acquire_from
        } else {
            self.mode
        };
        let current = inp
            .last_vision_ns
            .is_some_and(|t| Self::since(now, t) <= self.cfg.descend_max_pose_age_s);
        // Without the target acquired, a current pose of either kind steers: a
        // reference, or a vision pose of the run that is re-acquiring it (steering
        // blind on those would drop what they say just as they return).
        let tracking = match acting {
            Mode::Hover | Mode::Descend => true,
            Mode::Search | Mode::Hold | Mode::Climb => inp.reference_fresh || current,
            Mode::Idle | Mode::Touchdown | Mode::Acquire => false,
        };
        if tracking && !self.setpoint_live {
            // Take the setpoint over from where the vehicle is: no jump; but a lost
            // target never lowers it (the vehicle may be a little below the setpoint
            // it was descending to).
            if let Some(p) = inp.position {
                let keep_height = matches!(acting, Mode::Hold | Mode::Climb);
                let z = if keep_height {
                    p.z.max(self.setpoint.z)
                } else {
                    p.z
                };
                self.setpoint = Vector3::new(p.x, p.y, z);
            }
            self.velocity_setpoint = Vector3::zeros();
            self.setpoint_live = true;
        }
        if !tracking {
            self.setpoint_live = false;
        }
        let z_before = self.setpoint.z;
        let mut steering = if tracking {
            Steering::Track
        } else {
            Steering::Blind
        };
        let horizontal = Vector3::new(1.0, 1.0, 0.0);
        let target = self.plan.setpoint;
        let mut error = 0.0;
        let mut radius = self.cfg.cone_r0;
        if let Some(p) = inp.position {
            error = (p - self.setpoint).xy().norm();
            radius += self.cfg.cone_k * (p.z - self.touchdown_height).max(0.0);
        }
        match acting {
            Mode::Search | Mode::Hover => {
                if tracking {
                    self.approach(target, dt, Vector3::repeat(1.0));
                }
            }
            Mode::Descend => {
                let arrived = self.approach(target, dt, horizontal);
                let floor = self.touchdown_height - self.cfg.press_depth;
                self.approach_z_hold();
                // The cone gates the approach; once the setpoint is at the surface
                // (pressing), horizontal error can no longer be mended by waiting.
                let inside = error <= radius || self.setpoint.z <= self.touchdown_height;
                // A carrier reversal just past or due holds the setpoint above the final
                // stretch; once inside it the descent goes on (taking it back up was
                // tried: with the cone slowing the stretch at 100 ms latency, the
                // windows between reversals became too short to ever land).
                let commit = self.touchdown_height + self.cfg.commit_height;
                let in_stretch = self.setpoint.z < commit;
                let at_surface = self.setpoint.z <= self.touchdown_height;
                let stop = match inp.carrier {
                    CarrierPhase::Hold | CarrierPhase::Abort if !in_stretch => commit,
                    _ => floor,
                };
                if inp.carrier == CarrierPhase::Abort && in_stretch && !at_surface {
                    // Out of the final stretch before the swing: a stretch stalled by
                    // the cone must not still hang over the surface when the carrier
                    // turns. It is flown again in the next window.
                    let rate = self.cfg.climb_rate;
                    self.setpoint.z = (self.setpoint.z + rate * dt).min(commit);
                    self.velocity_setpoint.z = if self.setpoint.z < commit { rate } else { 0.0 };
                } else if arrived && inside && current && self.setpoint.z > stop {
                    let rate = self.plan.descent_rate;
                    self.setpoint.z = (self.setpoint.z - rate * dt).max(stop);
                    self.velocity_setpoint.z = if self.setpoint.z > stop { -rate } else { 0.0 };
                }
            }
            Mode::Hold | Mode::Climb => {
                let rate = if acting == Mode::Climb {
                    self.cfg.climb_rate
                } else {
                    0.0
                };
                self.velocity_setpoint = Vector3::zeros();
                let below_ceiling = inp.position.is_none_or(|p| p.z < self.cfg.climb_ceiling);
                if tracking {
                    if self.setpoint.z < self.cfg.climb_ceiling {
                        self.setpoint.z = (self.setpoint.z + rate * dt).min(self.cfg.climb_ceiling);
                        self.velocity_setpoint.z = rate;
                    }
                } else if below_ceiling {
                    self.velocity_setpoint.z = rate;
                }
            }
            Mode::Touchdown => {
                let spool = self.cfg.spool_down_s;
                let fraction = if spool > 0.0 {
                    (1.0 - Self::since(now, self.entered_ns) / spool).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                steering = Steering::SpoolDown { fraction };
                self.velocity_setpoint = Vector3::zeros();
            }
            Mode::Idle | Mode::Acquire => {
                steering = Steering::Off;
                self.velocity_setpoint = Vector3::zeros();
            }
        }
        if !current && !inp.reference_fresh && self.setpoint.z < z_before {
            // No current pose of any kind: the setpoint may not go down (a Hover
            // approaching its height from above waits for the next pose).
            self.setpoint.z = z_before;
            self.velocity_setpoint.z = self.velocity_setpoint.z.max(0.0);
        }
        if steering == Steering::Blind {
            // Never descend blind, whatever a ramp left behind.
            self.velocity_setpoint.x = 0.0;
            self.velocity_setpoint.y = 0.0;
            self.velocity_setpoint.z = self.velocity_setpoint.z.max(0.0);
        }
        Guidance {
            mode: self.mode,
            steering,
            position_setpoint: self.setpoint,
            velocity_setpoint: self.velocity_setpoint,
            tracking_error: error,
            cone_radius: radius,
        }
    }

    /// In Descend the height is only ever moved by the ramp: a held descent keeps its
    /// height and has no vertical feed-forward.
    fn approach_z_hold(&mut self) {
        self.velocity_setpoint.z = 0.0;
    }
}
