//! The world: vehicle, autopilot, motors, wind and carrier advanced together. The caller
//! gives every time step (no clock inside), so one model serves the real-time demo and
//! lock-stepped tests faster than real time; each step is cut into equal substeps of at
//! most `max_substep_s` (1 ms), in which the autopilot runs once, the motors follow
//! their lag exactly and the body is integrated by RK4.
use crate::aero::{body_drag, ground_effect_gain, rotor_drag};
use crate::autopilot::{AttitudeTarget, Autopilot};
use crate::carrier::Carrier;
use crate::config::{SimError, WorldConfig};
use crate::contact::{level_with_heading, Rest, Touchdown};
use crate::mixer::Mixer;
use crate::motor::Motors;
use crate::params::GRAVITY;
use crate::rigid_body::{rk4_step, BodyState, Wrench};
use crate::wind::Wind;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// How far below the surface a foot may start a substep and still come down onto it,
/// m: the round-off of the rest pose moved through T and back, far below any motion
/// of a substep, so a foot that went under the surface's edge from the side still
/// does not count as landing on it.
const CONTACT_TOLERANCE_M: f64 = 1e-6;

/// R_BC = diag(1, -1, -1): a half turn about body x (camera looks down, image x forward).
fn r_bc() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
}

/// The simulated landing.
#[derive(Debug, Clone)]
pub struct World {
    config: WorldConfig,
    t_s: f64,
    body: BodyState,
    motors: Motors,
    mixer: Mixer,
    autopilot: Autopilot,
    carrier: Carrier,
    wind: Wind,
    rest: Option<Rest>,
    touchdown: Option<Touchdown>,
    failsafe: bool,
    rejected_setpoints: u64,
    last_error: Option<SimError>,
}

impl World {
    /// A world from a validated `config`, at t = 0, the vehicle hovering (or with motors
    /// stopped) at the initial pose, holding that pose as its first setpoint.
    pub fn new(config: WorldConfig) -> Result<World, SimError> {
        config.validate()?;
        let mixer = Mixer::new(&config.vehicle).ok_or(SimError::DegenerateRotorLayout)?;
        let carrier = Carrier::new(config.carrier.clone());
        let init = &config.initial;
        let r_tb = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), init.heading_rad);
        let p_tb = init.camera_in_target_m - r_tb * config.mount.t_bc_m;
        let t_w = carrier.pose_world();
        let body = BodyState {
            position: t_w.transform_point(&p_tb.into()).coords,
            velocity: init.velocity_world_mps,
            attitude: t_w.rotation * r_tb,
            rates: Vector3::zeros(),
        };
        let (speed, thrust) = if init.motors_spinning {
            (
                config.vehicle.hover_rotor_speed(),
                config.vehicle.weight_n(),
            )
        } else {
            (0.0, 0.0)
        };
        let motors = Motors::new(&config.vehicle, speed);
        let autopilot = Autopilot::new(
            config.autopilot.clone(),
            config.vehicle.mass_kg,
            AttitudeTarget {
                attitude: r_tb,
                thrust_n: thrust,
            },
            0.0,
        );
        let wind = Wind::new(config.wind.clone(), config.seed);
        Ok(World {
            config,
            t_s: 0.0,
            body,
            motors,
            mixer,
            autopilot,
            carrier,
            wind,
            rest: None,
            touchdown: None,
            failsafe: false,
            rejected_setpoints: 0,
            last_error: None,
        })
    }

    /// Give the autopilot a setpoint sent at `t_s` (its age counts towards the timeout).
    /// Returns false, and keeps the previous setpoint, when it has a non-finite value or
    /// a quaternion that cannot be normalised; non-unit quaternions are normalised.
    pub fn set_target(&mut self, target: AttitudeTarget, t_s: f64) -> bool {
        let ok = self.autopilot.set_target(target, t_s);
        if !ok {
            self.rejected_setpoints += 1;
        }
        ok
    }

    /// Advance by `dt_s`; a bad step (non-finite, negative, longer than `max_step_s`) is
    /// skipped and kept in `last_error`.
    pub fn step(&mut self, dt_s: f64) {
        if let Err(e) = self.try_step(dt_s) {
            self.last_error = Some(e);
        }
    }

    /// Advance by `dt_s`, or say why not (nothing changes then).
    pub fn try_step(&mut self, dt_s: f64) -> Result<(), SimError> {
        if !(dt_s.is_finite() && dt_s >= 0.0 && dt_s <= self.config.max_step_s) {
            return Err(SimError::BadTimeStep(dt_s));
        }
        if dt_s == 0.0 {
            return Ok(());
        }
        let n = (dt_s / self.config.max_substep_s).ceil().max(1.0) as u64;
        let h = dt_s / n as f64;
        for _ in 0..n {
            self.substep(h);
        }
        Ok(())
    }

    fn substep(&mut self, h: f64) {
        let p = &self.config.vehicle;
        let r_wt = self.carrier.rotation_world();
        let demand = self.autopilot.update(self.t_s, h, &self.body, &r_wt);
        self.failsafe = demand.failsafe;
        if self.rest.is_some() {
            self.autopilot.reset_integrators();
        }
        let commands = self
            .mixer
            .speed_commands(demand.thrust_n, &demand.torque_nm);
        self.motors.step(commands, h);
        let speeds = self.motors.speeds();

        // Thrust per rotor with ground effect over what lies under each hub (held over the substep).
        let t_w = self.carrier.pose_world();
        let thrusts: [f64; 4] = std::array::from_fn(|i| {
            let hub_w = self.body.position + self.body.attitude * p.rotor_position(i);
            let hub_t = t_w.inverse_transform_point(&hub_w.into());
            let gain = if p.ground_effect {
                let level = self.carrier.config().ground_level(hub_t.x, hub_t.y);
                ground_effect_gain(p.rotor_radius_m, hub_t.z - level, p.ground_effect_max_gain)
            } else {
                1.0
            };
            p.motor_constant * speeds[i] * speeds[i] * gain
        });

        let before = self.body;
        let t_before = t_w;
        if let Some(rest) = self.rest {
            let up = (self.body.attitude * Vector3::z()).z * thrusts.iter().sum::<f64>();
            if up > p.weight_n() * p.liftoff_thrust_ratio {
                self.rest = None;
            } else {
                self.advance_environment(h);
                self.pin(rest);
                return;
            }
        }

        let wind = self.wind.velocity_world();
        let wrench = |s: &BodyState| -> Wrench {
            let air_w = s.velocity - wind;
            let air_b = s.attitude.inverse() * air_w;
            let mut f_b = Vector3::zeros();
            let mut tau = Vector3::zeros();
            for (i, &thrust) in thrusts.iter().enumerate() {
                let r = p.rotor_position(i);
                let hub_air = air_b + s.rates.cross(&r);
                let f = Vector3::new(0.0, 0.0, thrust)
                    + rotor_drag(p.rotor_drag_coefficient, speeds[i], &hub_air);
                f_b += f;
                tau += r.cross(&f)
                    + Vector3::new(
                        0.0,
                        0.0,
                        p.rotors[i].spin.yaw_sign() * p.moment_constant * thrust,
                    );
            }
            let force_world = s.attitude * f_b
                + body_drag(p.air_density, p.body_drag_area_m2, &air_w)
                + Vector3::new(0.0, 0.0, -p.mass_kg * GRAVITY);
            Wrench {
                force_world,
                torque_body: tau,
            }
        };
        let next = rk4_step(&self.body, p.mass_kg, &p.inertia_diag, h, wrench);
        let sane = next
            .position
            .iter()
            .chain(next.velocity.iter())
            .chain(next.rates.iter())
            .all(|x| x.is_finite())
            && next.attitude.coords.iter().all(|x| x.is_finite());
        if sane {
            self.body = next;
        }
        self.advance_environment(h);
        self.detect_contact(&before, &t_before);
    }

    fn advance_environment(&mut self, h: f64) {
        self.carrier.step(h);
        self.wind.step(h);
        self.t_s += h;
    }

    /// Hold the body where it rests.
    fn pin(&mut self, rest: Rest) {
        match rest {
            Rest::Surface {
                attitude_t,
                position_t,
            } => {
                let t_w = self.carrier.pose_world();
                self.body.position = t_w.transform_point(&position_t.into()).coords;
                self.body.attitude = t_w.rotation * attitude_t;
                self.body.velocity = self.carrier.velocity_world();
            }
            Rest::Floor {
                attitude_w,
                position_w,
            } => {
                self.body.position = position_w;
                self.body.attitude = attitude_w;
                self.body.velocity = Vector3::zeros();
            }
        }
        self.body.rates = Vector3::zeros();
    }

    fn detect_contact(&mut self, before: &BodyState, t_before: &Isometry3<f64>) {
        let c = self.carrier.config().clone();
        let t_now = self.carrier.pose_world();
        let mount = &self.config.mount;
        for foot in mount.feet() {
            let old = t_before
                .inverse_transform_point(&(before.position + before.attitude * foot).into());
            let new_w = self.body.position + self.body.attitude * foot;
            let new = t_now.inverse_transform_point(&new_w.into());
            // From above, or from the surface itself: a vehicle that lifted off sits
            // with its feet exactly at the surface level (to round-off), and a tilt in
            // its first free substep moves a foot down from there. A strict `old.z >
            // level` missed that foot, which then sank through the surface for good.
            let onto_surface = c.over_surface(new.x, new.y)
                && old.z >= c.surface_height_m - CONTACT_TOLERANCE_M
                && new.z <= c.surface_height_m;
            let onto_floor = !c.over_surface(new.x, new.y) && new.z <= c.floor_z_m;
            if !(onto_surface || onto_floor) {
                continue;
            }
            let foot_v = self.body.velocity + self.body.attitude * self.body.rates.cross(&foot);
            let ground_v = if onto_surface {
                self.carrier.velocity_world()
            } else {
                Vector3::zeros()
            };
            let rel = foot_v - ground_v;
            if self.touchdown.is_none() {
                self.touchdown = Some(Touchdown {
                    t_s: self.t_s,
                    camera_in_target: self.camera_in_target(),
                    on_surface: onto_surface,
                    vertical_speed: -rel.z,
                    horizontal_speed_rel_surface: rel.xy().norm(),
                });
            }
            let level = if onto_surface {
                c.surface_height_m
            } else {
                c.floor_z_m
            };
            let p_tb = t_now
                .inverse_transform_point(&self.body.position.into())
                .coords;
            let r_tb = level_with_heading(&(t_now.rotation.inverse() * self.body.attitude));
            let position_t = Vector3::new(p_tb.x, p_tb.y, level - mount.gear_z_m);
            let rest = if onto_surface {
                Rest::Surface {
                    attitude_t: r_tb,
                    position_t,
                }
            } else {
                Rest::Floor {
                    attitude_w: t_now.rotation * r_tb,
                    position_w: t_now.transform_point(&position_t.into()).coords,
                }
            };
            self.rest = Some(rest);
            self.pin(rest);
            return;
        }
    }

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.t_s
    }
    /// The camera in T: translation p_TC, rotation R_TC.
    pub fn camera_in_target(&self) -> Isometry3<f64> {
        let t_w = self.carrier.pose_world();
        let r_tb = t_w.rotation.inverse() * self.body.attitude;
        let p_tb = t_w
            .inverse_transform_point(&self.body.position.into())
            .coords;
        let p_tc = p_tb + r_tb * self.config.mount.t_bc_m;
        Isometry3::from_parts(Translation3::from(p_tc), r_tb * r_bc())
    }
    /// d/dt p_TC, in T axes, m/s.
    pub fn camera_velocity_in_target(&self) -> Vector3<f64> {
        let v_wc = self.body.velocity
            + self.body.attitude * self.body.rates.cross(&self.config.mount.t_bc_m);
        self.carrier.rotation_world().inverse() * (v_wc - self.carrier.velocity_world())
    }
    /// The body in W: translation p_WB, rotation R_WB.
    pub fn vehicle_in_world(&self) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.body.position), self.body.attitude)
    }
    /// CoG velocity in W, m/s.
    pub fn vehicle_velocity_world(&self) -> Vector3<f64> {
        self.body.velocity
    }
    /// Body rates (B axes), rad/s.
    pub fn vehicle_rates_body(&self) -> Vector3<f64> {
        self.body.rates
    }
    /// T in W.
    pub fn carrier_in_world(&self) -> Isometry3<f64> {
        self.carrier.pose_world()
    }
    /// Velocity of T in W, m/s.
    pub fn carrier_velocity_world(&self) -> Vector3<f64> {
        self.carrier.velocity_world()
    }
    /// The first contact, if there was one.
    pub fn touchdown(&self) -> Option<Touchdown> {
        self.touchdown
    }
    /// Whether the vehicle rests on the surface or the floor.
    pub fn landed(&self) -> bool {
        self.rest.is_some()
    }
    /// Whether it rests on the carrier's surface (riding along).
    pub fn landed_on_surface(&self) -> bool {
        matches!(self.rest, Some(Rest::Surface { .. }))
    }
    /// Rotor speeds, rad/s, PX4 order.
    pub fn motor_speeds(&self) -> [f64; 4] {
        self.motors.speeds()
    }
    /// Wind velocity in W now, m/s.
    pub fn wind_world(&self) -> Vector3<f64> {
        self.wind.velocity_world()
    }
    /// Whether the autopilot flew the failsafe in the last substep (stale setpoint).
    pub fn failsafe(&self) -> bool {
        self.failsafe
    }
    /// How many setpoints were refused.
    pub fn rejected_setpoints(&self) -> u64 {
        self.rejected_setpoints
    }
    /// The last refused `step`, if any.
    pub fn last_error(&self) -> Option<&SimError> {
        self.last_error.as_ref()
    }
    /// The configuration the world was built from.
    pub fn config(&self) -> &WorldConfig {
        &self.config
    }
    /// The carrier's position along its travel (Y_T from the middle), m.
    pub fn carrier_travel_position(&self) -> f64 {
        self.carrier.travel_position()
    }
}
