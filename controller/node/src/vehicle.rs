//! The `vehicle` process: the simulated quadrotor and its carrier, in real time.
//!
//! Physics steps every millisecond of the monotonic clock. The newest command on the
//! control service is the autopilot's setpoint (a command that stops coming trips the
//! autopilot's own failsafe, as on a real vehicle). Out go: the camera pose on the
//! vehicle service (the synthetic camera renders there), Vicon Tracker datagrams of the
//! vehicle and carrier bodies to the bridge (the real protocol, through a real socket),
//! and optionally the truth on the carrier and reference services. The flight ends
//! (exit 0, which ends the set) once the vehicle has rested for a while, or at the
//! time limit.

use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

use anyhow::Context;
use bridge::vicon::{self, ObjectName, ViconObject};
use nalgebra::{Isometry3, Vector3};
use shm_config::{
    monotonic_ns, Bus, ControlCommand, Inlet, Outlet, Prefix, ReferencePose, ReferenceSource,
    SystemConfig,
};
use vehicle_sim::{Touchdown, World};

use crate::convert;

/// How a flight ended, for the exit lines.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub flight_s: f64,
    pub touchdown: Option<Touchdown>,
    pub landed_on_surface: bool,
    pub commands: u64,
    pub bad_commands: u64,
    pub vicon_sent: u64,
    pub interrupted: bool,
}

/// A fixed-rate schedule on the monotonic clock.
struct Every {
    period_ns: u64,
    next_ns: u64,
}

impl Every {
    fn new(hz: f64, start_ns: u64) -> Self {
        Self {
            period_ns: (1e9 / hz) as u64,
            next_ns: start_ns,
        }
    }

    /// True once per period; a late call does not try to catch up.
    fn due(&mut self, now_ns: u64) -> bool {
        if now_ns < self.next_ns {
            return false;
        }
        self.next_ns = (self.next_ns + self.period_ns).max(now_ns);
        true
    }
}

/// The Vicon stream of the two bodies.
struct ViconSender {
    socket: UdpSocket,
    to: SocketAddr,
    vehicle: ObjectName,
    carrier: ObjectName,
    frame: u32,
    buf: Vec<u8>,
    sent: u64,
}

impl ViconSender {
    fn open(to: SocketAddr, vehicle: &str, carrier: &str) -> anyhow::Result<Self> {
        let local: SocketAddr = match to {
            SocketAddr::V4(a) if a.ip().is_loopback() => "127.0.0.1:0".parse()?,
            SocketAddr::V4(_) => "0.0.0.0:0".parse()?,
            SocketAddr::V6(_) => "[::]:0".parse()?,
        };
        let name =
            |n: &str| ObjectName::new(n).map_err(|e| anyhow::anyhow!("Vicon name `{n}`: {e}"));
        Ok(Self {
            socket: UdpSocket::bind(local).context("binding the Vicon sender")?,
            to,
            vehicle: name(vehicle)?,
            carrier: name(carrier)?,
            frame: 0,
            buf: Vec::with_capacity(256),
            sent: 0,
        })
    }

    fn send(&mut self, vehicle: &Isometry3<f64>, carrier: &Isometry3<f64>) {
        let objects = [
            ViconObject::from_pose(
                self.vehicle,
                vehicle.translation.vector,
                &vehicle.rotation.to_rotation_matrix(),
            ),
            ViconObject::from_pose(
                self.carrier,
                carrier.translation.vector,
                &carrier.rotation.to_rotation_matrix(),
            ),
        ];
        self.buf.clear();
        if vicon::encode(self.frame, &objects, 0, &mut self.buf).is_ok()
            && self.socket.send_to(&self.buf, self.to).is_ok()
        {
            self.sent += 1;
        }
        self.frame = self.frame.wrapping_add(1);
    }
}

/// Flies until the vehicle has rested `end_after_landed_s`, the time limit, or SIGTERM.
pub fn run(cfg: &SystemConfig, prefix: &Prefix) -> anyhow::Result<Outcome> {
    let v = &cfg.vehicle;
    let mut world = World::new(v.world.clone()).context("vehicle.world")?;
    let mut vicon = match v.vicon_to {
        Some(to) => Some(ViconSender::open(to, &v.vehicle_body, &v.carrier_body)?),
        None => None,
    };
    let bus = Bus::new(prefix, &cfg.services, "vehicle").context("opening the bus")?;
    let names = bus.names().clone();
    let commands: Inlet<ControlCommand> = Inlet::new(&bus, &bus.controls()?, None)?;
    let mut camera: Outlet<ReferencePose> =
        Outlet::new(&bus, &bus.vehicle()?, &names.vehicle_event)?;
    let mut carrier_out: Option<Outlet<ReferencePose>> = match v.publish_carrier {
        true => Some(Outlet::new(&bus, &bus.carrier()?, &names.carrier_event)?),
        false => None,
    };
    let mut truth_out: Option<Outlet<ReferencePose>> = match v.publish_truth {
        true => Some(Outlet::new(
            &bus,
            &bus.references()?,
            &names.reference_event,
        )?),
        false => None,
    };

    let start = monotonic_ns();
    let mut publish = Every::new(v.publish_hz, start);
    let mut mocap = Every::new(v.vicon_hz, start);
    let mut last = start;
    let mut seq = 0u64;
    let mut out = Outcome {
        flight_s: 0.0,
        touchdown: None,
        landed_on_surface: false,
        commands: 0,
        bad_commands: 0,
        vicon_sent: 0,
        interrupted: false,
    };
    let mut rested_since: Option<f64> = None;
    eprintln!(
        "vehicle: simulated x500 at ({:.3}, {:.3}, {:.3}) in T, carrier {} m/s, surface {:.2} m",
        world.camera_in_target().translation.x,
        world.camera_in_target().translation.y,
        world.camera_in_target().translation.z,
        v.world.carrier.speed_mps,
        v.world.carrier.surface_height_m
    );
    loop {
        // The 1 ms sleep is the node's: SIGINT/SIGTERM end it with an error.
        if bus.node().wait(Duration::from_millis(1)).is_err() {
            out.interrupted = true;
            break;
        }
        let now = monotonic_ns();
        let t_s = (now - start) as f64 * 1e-9;
        if let Some(c) = commands.newest() {
            out.commands += 1;
            match convert::attitude_target(&c) {
                Some(target) => {
                    world.set_target(target, t_s);
                }
                None => out.bad_commands += 1,
            }
        }
        world.step(((now - last) as f64 * 1e-9).min(0.05));
        last = now;
        if publish.due(now) {
            let pose = world.camera_in_target();
            let vel = world.camera_velocity_in_target();
            let msg = convert::pose_msg(&pose, Some(vel), seq, now, ReferenceSource::Truth);
            camera.send(msg);
            if let Some(o) = truth_out.as_mut() {
                o.send(msg);
            }
            seq += 1;
        }
        if mocap.due(now) {
            let carrier = world.carrier_in_world();
            if let Some(s) = vicon.as_mut() {
                s.send(&world.vehicle_in_world(), &carrier);
            }
            if let Some(o) = carrier_out.as_mut() {
                let vel: Vector3<f64> = world.carrier_velocity_world();
                o.send(convert::pose_msg(
                    &carrier,
                    Some(vel),
                    seq,
                    now,
                    ReferenceSource::Truth,
                ));
            }
        }
        if out.touchdown.is_none() {
            if let Some(td) = world.touchdown() {
                report_touchdown(&td, cfg);
                out.touchdown = Some(td);
            }
        }
        rested_since = match (world.landed(), rested_since) {
            (true, None) => Some(t_s),
            (true, since) => since,
            (false, _) => None,
        };
        let rested = rested_since.is_some_and(|s| t_s - s >= v.end_after_landed_s);
        if rested || t_s >= v.max_flight_s {
            break;
        }
    }
    out.flight_s = world.time_s();
    out.landed_on_surface = world.landed_on_surface();
    out.vicon_sent = vicon.map_or(0, |s| s.sent);
    Ok(out)
}

fn report_touchdown(td: &Touchdown, cfg: &SystemConfig) {
    let p = td.camera_in_target.translation.vector;
    let sp = cfg.controller.law.plan.setpoint;
    let err = ((p.x - sp[0]).powi(2) + (p.y - sp[1]).powi(2)).sqrt();
    println!(
        "vehicle: touchdown at t = {:.2} s on the {}: camera at ({:.4}, {:.4}) in T, {:.1} mm from the commanded point, {:.2} m/s down, {:.2} m/s across",
        td.t_s,
        if td.on_surface { "landing surface" } else { "FLOOR" },
        p.x,
        p.y,
        err * 1e3,
        td.vertical_speed,
        td.horizontal_speed_rel_surface
    );
}
