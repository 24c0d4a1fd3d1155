//! A small closed-loop world of the tests' own (independent of the controller's
//! models): a rigid-body translational model with a first-order attitude response,
//! linear drag against gusty wind, a carrier that shuttles back and forth, a landing
//! surface, and a camera that sees the truth with noise, at 20 Hz, delivered late.
#![allow(dead_code)]

use controller::{Command, Controller, ControllerConfig, Measurement, Mode, Source};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use std::collections::VecDeque;

pub const MASS: f64 = 2.0;
pub const G: f64 = 9.81;
/// Attitude response of the "autopilot": two first-order stages of this time
/// constant, s (half a tilt step in ~0.145 s, like PX4's default attitude loop).
pub const ATT_TAU: f64 = 0.086;
pub const DRAG: f64 = 0.3; // N s / m
pub const T_BC: Vector3<f64> = Vector3::new(0.0, 0.0, -0.05);
pub const GEAR_BELOW_CAMERA: f64 = 0.10;

pub fn r_bc() -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0)))
}

#[derive(Debug, Clone, Copy)]
pub struct Scenario {
    pub latency_s: f64,
    pub pos_noise_m: f64,
    pub rot_noise_rad: f64,
    pub wind_mean: Vector3<f64>,
    pub gust_sigma: f64,
    pub carrier_speed: f64,
    /// Carrier reverses every this many seconds.
    pub carrier_half_period_s: f64,
    pub carrier_accel: f64,
    pub seed: u64,
    /// Every n-th frame is a fault (a pose 0.3 m off); 0 = none.
    pub fault_every: u64,
    /// Every n-th frame is simply not delivered; 0 = none.
    pub drop_every: u64,
    /// No poses at all between these times, s.
    pub blackout: Option<(f64, f64)>,
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            latency_s: 0.05,
            pos_noise_m: 0.0002,
            rot_noise_rad: 0.01f64.to_radians(),
            wind_mean: Vector3::new(1.0, 0.5, 0.0),
            gust_sigma: 0.5,
            carrier_speed: 0.0,
            carrier_half_period_s: 5.0,
            carrier_accel: 1.0,
            seed: 1,
            fault_every: 0,
            drop_every: 0,
            blackout: None,
        }
    }
}

/// The truth.
pub struct Plant {
    pub sc: Scenario,
    pub t: f64,
    /// CoG position and velocity in W.
    pub p: Vector3<f64>,
    pub v: Vector3<f64>,
    pub att: UnitQuaternion<f64>,
    pub thrust: f64,
    pub carrier_x: Vector3<f64>,
    pub carrier_v: Vector3<f64>,
    carrier_dir: f64,
    pub gust: Vector3<f64>,
    pub surface: f64,
    pub landed: bool,
    /// Camera position in T at first contact.
    pub touchdown: Option<Vector3<f64>>,
    rng: StdRng,
    cmd_att: UnitQuaternion<f64>,
    att_stage: UnitQuaternion<f64>,
    cmd_thrust: f64,
}

impl Plant {
    /// Starts hovering with the camera at `camera_in_t`.
    pub fn new(sc: Scenario, camera_in_t: Vector3<f64>, surface: f64) -> Self {
        let carrier_v = Vector3::new(sc.carrier_speed, 0.0, 0.0);
        Self {
            sc,
            t: 0.0,
            p: camera_in_t - T_BC,
            v: carrier_v,
            att: UnitQuaternion::identity(),
            thrust: MASS * G,
            carrier_x: Vector3::zeros(),
            carrier_v,
            carrier_dir: 1.0,
            gust: Vector3::zeros(),
            surface,
            landed: false,
            touchdown: None,
            rng: StdRng::seed_from_u64(sc.seed),
            cmd_att: UnitQuaternion::identity(),
            att_stage: UnitQuaternion::identity(),
            cmd_thrust: MASS * G,
        }
    }

    pub fn command(&mut self, c: &Command) {
        self.cmd_att = c.attitude;
        self.cmd_thrust = c.thrust_n;
    }

    pub fn camera_in_t(&self) -> Vector3<f64> {
        self.p + self.att * T_BC - self.carrier_x
    }

    pub fn camera_rotation(&self) -> UnitQuaternion<f64> {
        self.att * UnitQuaternion::from_rotation_matrix(&r_bc())
    }

    pub fn step(&mut self, dt: f64) {
        // Carrier: shuttles at +-speed with bounded acceleration.
        if self.sc.carrier_speed > 0.0 {
            let k = (self.t / self.sc.carrier_half_period_s).floor() as i64;
            self.carrier_dir = if k % 2 == 0 { 1.0 } else { -1.0 };
            let target = self.carrier_dir * self.sc.carrier_speed;
            let dv = (target - self.carrier_v.x)
                .clamp(-self.sc.carrier_accel * dt, self.sc.carrier_accel * dt);
            self.carrier_v.x += dv;
        }
        self.carrier_x += self.carrier_v * dt;
        // Gusts: first-order Gauss-Markov, 2 s correlation.
        let n = Normal::new(0.0, 1.0).unwrap();
        let tau = 2.0;
        let s = self.sc.gust_sigma * (2.0 * dt / tau).sqrt();
        for i in 0..2 {
            self.gust[i] += -self.gust[i] * dt / tau + s * n.sample(&mut self.rng);
        }
        // Attitude and thrust follow the command with first-order lags.
        let a = 1.0 - (-dt / ATT_TAU).exp();
        self.att_stage = self.att_stage.slerp(&self.cmd_att, a);
        self.att = self.att.slerp(&self.att_stage, a);
        self.thrust += (1.0 - (-dt / 0.02).exp()) * (self.cmd_thrust - self.thrust);
        if self.landed {
            self.v = self.carrier_v;
            self.p += self.v * dt;
            self.t += dt;
            return;
        }
        let wind = self.sc.wind_mean + self.gust;
        let f = self.thrust * (self.att * Vector3::z()) + DRAG * (wind - self.v)
            - Vector3::z() * MASS * G;
        self.v += f / MASS * dt;
        self.p += self.v * dt;
        let gear = self.camera_in_t().z - GEAR_BELOW_CAMERA;
        if gear <= self.surface {
            self.p.z += self.surface - gear;
            self.touchdown.get_or_insert(self.camera_in_t());
            if self.v.z < 0.5 {
                self.landed = true;
            }
        }
        self.t += dt;
    }

    /// The camera's pose as measured (noisy), stamped with `t_ns`.
    pub fn measure(&mut self, t_ns: u64) -> Measurement {
        let n = Normal::new(0.0, 1.0).unwrap();
        let dp = Vector3::from_fn(|_, _| self.sc.pos_noise_m * n.sample(&mut self.rng));
        let dr = Vector3::from_fn(|_, _| self.sc.rot_noise_rad * n.sample(&mut self.rng));
        Measurement {
            capture_ns: t_ns,
            position: self.camera_in_t() + dp,
            rotation: self.camera_rotation() * UnitQuaternion::from_scaled_axis(dr),
            sigma: None,
            source: Source::Vision,
        }
    }
}

/// One closed-loop run's record.
#[derive(Debug, Default)]
pub struct Record {
    /// (t, camera in T truth, setpoint, mode)
    pub samples: Vec<(f64, Vector3<f64>, Vector3<f64>, Mode)>,
    /// Largest commanded tilt after the first 5 s (start transient excluded), rad.
    pub max_tilt_cmd: f64,
    pub touchdown: Option<Vector3<f64>>,
    pub final_mode: Option<Mode>,
}

/// Runs `duration_s` with the controller at 100 Hz, the plant at 1 kHz, poses at
/// 20 Hz delivered `latency_s` after capture.
pub fn run(
    cfg: ControllerConfig,
    sc: Scenario,
    start: Vector3<f64>,
    duration_s: f64,
) -> (Record, Controller, Plant) {
    let mut ctl = Controller::new(cfg).expect("config");
    let mut plant = Plant::new(sc, start, cfg.plan.surface_height);
    let mut queue: VecDeque<(u64, Measurement)> = VecDeque::new();
    let mut rec = Record::default();
    let dt = 0.001;
    let steps = (duration_s / dt) as u64;
    let mut frame = 0u64;
    for k in 0..steps {
        let t_ns = k * 1_000_000;
        let t = k as f64 * dt;
        if k.is_multiple_of(50) {
            frame += 1;
            let in_blackout = sc.blackout.is_some_and(|(a, b)| t >= a && t < b);
            let dropped = sc.drop_every > 0 && frame.is_multiple_of(sc.drop_every);
            // Measure every frame (same random draws whatever is delivered).
            let mut m = plant.measure(t_ns);
            if sc.fault_every > 0 && frame.is_multiple_of(sc.fault_every) {
                m.position += Vector3::new(0.3, -0.2, 0.1);
            }
            if !in_blackout && !dropped {
                let deliver = t_ns + (sc.latency_s * 1e9) as u64;
                queue.push_back((deliver, m));
            }
        }
        while queue.front().is_some_and(|(d, _)| *d <= t_ns) {
            let (_, m) = queue.pop_front().unwrap();
            ctl.on_pose(&m);
        }
        if k.is_multiple_of(20) {
            let _ = ctl.on_carrier(t_ns, plant.carrier_v);
        }
        if k.is_multiple_of(10) {
            let c = ctl.step(t_ns);
            let tilt = (c.attitude * Vector3::z()).z.clamp(-1.0, 1.0).acos();
            if t > 5.0 && c.mode != Mode::Idle && c.mode != Mode::Touchdown {
                rec.max_tilt_cmd = rec.max_tilt_cmd.max(tilt);
            }
            plant.command(&c);
            rec.samples
                .push((t, plant.camera_in_t(), c.position_setpoint, c.mode));
        }
        plant.step(dt);
    }
    rec.touchdown = plant.touchdown;
    rec.final_mode = Some(ctl.mode());
    (rec, ctl, plant)
}

/// Per-axis RMS of truth - setpoint over samples in [from, to] s.
pub fn rms(rec: &Record, from: f64, to: f64) -> Vector3<f64> {
    let mut acc = Vector3::zeros();
    let mut n = 0.0;
    for (t, p, sp, _) in &rec.samples {
        if *t >= from && *t <= to {
            acc += (p - sp).map(|e| e * e);
            n += 1.0;
        }
    }
    (acc / n).map(f64::sqrt)
}
