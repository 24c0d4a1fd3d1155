//! The mode machine's rules, driven with synthetic inputs: acquisition, loss, climb,
//! the descent cone, touchdown and disarm; and a property: no input sequence makes the
//! setpoint descend without a current vision pose.

use controller::config::{ModesConfig, Plan, PlanKind};
use controller::modes::{CarrierPhase, ModeInputs, ModeMachine, Steering};
use controller::Mode;
use nalgebra::Vector3;
use proptest::prelude::*;

const STEP: u64 = 10_000_000; // 100 Hz
const FRAME: u64 = 50_000_000;

fn plan() -> Plan {
    Plan {
        hover_s: 0.5,
        kind: PlanKind::Land,
        ..Plan::default()
    }
}

fn machine() -> ModeMachine {
    ModeMachine::new(ModesConfig::default(), plan(), 0.10, 0.4)
}

/// Inputs with a vision pose of every frame (the newest at the frame before `now`),
/// `run` of them in a row, the vehicle resting at `position`.
fn seeing_at(now: u64, run: u32, position: Vector3<f64>, carrier: CarrierPhase) -> ModeInputs {
    ModeInputs {
        now_ns: now,
        last_vision_ns: Some(now - now % FRAME),
        vision_run: run,
        reference_fresh: false,
        position: Some(position),
        velocity: Some(Vector3::zeros()),
        resting_velocity: None,
        carrier,
        contact: false,
    }
}

/// A world where the vehicle sits exactly at the setpoint (perfect tracking) unless
/// `offset` says otherwise, with vision poses every 50 ms while `seeing`.
struct Driver {
    m: ModeMachine,
    now: u64,
    last_vision: Option<u64>,
    run: u32,
    position: Vector3<f64>,
}

impl Driver {
    fn new() -> Self {
        Self {
            m: machine(),
            now: 0,
            last_vision: None,
            run: 0,
            position: plan().setpoint,
        }
    }

    fn step(&mut self, seeing: bool, offset: Vector3<f64>) -> controller::modes::Guidance {
        if seeing && self.now.is_multiple_of(FRAME) {
            self.last_vision = Some(self.now);
            self.run += 1;
        }
        let g = self.m.step(&ModeInputs {
            now_ns: self.now,
            last_vision_ns: self.last_vision,
            vision_run: self.run,
            reference_fresh: false,
            position: Some(self.position + offset),
            velocity: Some(Vector3::zeros()),
            resting_velocity: None,
            carrier: CarrierPhase::Clear,
            contact: false,
        });
        self.position = g.position_setpoint;
        self.now += STEP;
        g
    }

    fn run_until(&mut self, mode: Mode, seeing: bool, limit_s: f64) -> bool {
        let end = self.now + (limit_s * 1e9) as u64;
        while self.now < end {
            if self.step(seeing, Vector3::zeros()).mode == mode {
                return true;
            }
        }
        false
    }
}

#[test]
fn search_acquire_hover_after_n_valid_poses() {
    let mut d = Driver::new();
    assert_eq!(d.step(false, Vector3::zeros()).mode, Mode::Search);
    assert!(d.run_until(Mode::Acquire, true, 0.1));
    assert_eq!(d.run, 1);
    assert!(d.run_until(Mode::Hover, true, 1.0));
    assert_eq!(d.run, ModesConfig::default().acquire_count);
}

#[test]
fn lost_holds_then_climbs_and_reacquires_into_the_interrupted_mode() {
    let cfg = ModesConfig::default();
    let mut d = Driver::new();
    assert!(d.run_until(Mode::Descend, true, 3.0));
    let lost_capture = d.last_vision.unwrap();
    assert!(d.run_until(Mode::Hold, false, 1.0));
    let z_at_hold = d.position.z;
    let held = (d.now - STEP - lost_capture) as f64 * 1e-9;
    assert!(
        (held - cfg.lost_timeout_s).abs() <= 0.011,
        "held after {held}"
    );
    let g = d.step(false, Vector3::zeros());
    assert_eq!(g.steering, Steering::Blind);
    assert_eq!(g.velocity_setpoint.z, 0.0);
    assert!(d.run_until(Mode::Climb, false, 5.0));
    let climbed = (d.now - STEP - lost_capture) as f64 * 1e-9;
    assert!((climbed - cfg.climb_timeout_s).abs() <= 0.011);
    let g = d.step(false, Vector3::zeros());
    assert_eq!(g.velocity_setpoint.z, cfg.climb_rate);
    assert!(g.position_setpoint.z >= z_at_hold);
    // Vision again: Acquire, then back to the descent it interrupted.
    d.run = 0;
    assert!(d.run_until(Mode::Acquire, true, 0.2));
    assert!(d.run_until(Mode::Descend, true, 1.0));
}

/// Closed form: inside the cone the setpoint falls at the plan's rate; outside it
/// holds.
#[test]
fn descent_only_inside_the_cone() {
    let cfg = ModesConfig::default();
    let mut d = Driver::new();
    assert!(d.run_until(Mode::Descend, true, 3.0));
    for _ in 0..5 {
        d.step(true, Vector3::zeros());
    }
    let z0 = d.step(true, Vector3::zeros()).position_setpoint.z;
    let n = 50;
    let mut z1 = z0;
    for _ in 0..n {
        z1 = d.step(true, Vector3::zeros()).position_setpoint.z;
    }
    let expected = plan().descent_rate * n as f64 * STEP as f64 * 1e-9;
    assert!(
        ((z0 - z1) - expected).abs() < 1e-9,
        "{} vs {expected}",
        z0 - z1
    );
    // Outside: an error just beyond r0 + k * height.
    let height = z1 - (plan().surface_height + 0.10);
    let radius = cfg.cone_r0 + cfg.cone_k * height;
    let off = Vector3::new(radius * 1.2, 0.0, 0.0);
    let g0 = d.step(true, off);
    assert!(g0.tracking_error > g0.cone_radius);
    for _ in 0..50 {
        let g = d.step(true, off);
        assert_eq!(g.position_setpoint.z, g0.position_setpoint.z);
        assert_eq!(g.velocity_setpoint.z, 0.0);
    }
    // Just inside again: descends.
    let g = d.step(true, Vector3::new(radius * 0.5, 0.0, 0.0));
    assert!(g.position_setpoint.z < g0.position_setpoint.z);
}

#[test]
fn touchdown_when_the_surface_stops_the_descent_then_disarm() {
    let cfg = ModesConfig::default();
    let mut d = Driver::new();
    assert!(d.run_until(Mode::Descend, true, 3.0));
    let surface_cam = plan().surface_height + 0.10;
    let mut touched = false;
    for _ in 0..2000 {
        // The vehicle cannot go below the surface.
        let sp = d.position;
        d.position.z = sp.z.max(surface_cam);
        let g = d.step(true, Vector3::zeros());
        d.position.z = d.position.z.max(surface_cam);
        if g.mode == Mode::Touchdown {
            touched = true;
            // Held up by the surface, or resting at its height.
            assert!(
                g.position_setpoint.z < surface_cam - cfg.touchdown_margin
                    || (d.position.z - surface_cam).abs() < cfg.touchdown_on_surface
            );
            break;
        }
    }
    assert!(touched);
    let g = d.step(true, Vector3::zeros());
    assert!(matches!(g.steering, Steering::SpoolDown { fraction } if fraction < 1.0));
    assert!(d.run_until(Mode::Idle, true, cfg.spool_down_s + 0.05));
    assert_eq!(d.step(true, Vector3::zeros()).steering, Steering::Off);
}

/// A vehicle that sank onto the surface while the cone held its setpoint a little
/// above it rests there: touchdown, though it is not commanded below where it is.
/// Hovering still, higher than `touchdown_on_surface` above it, is not.
#[test]
fn resting_on_the_surface_below_a_waiting_setpoint_is_touchdown() {
    let cfg = ModesConfig::default();
    let surface_cam = plan().surface_height + 0.10;
    let mut m = machine();
    let mut now: u64 = 0;
    let mut run = 0;
    let inputs = |now, run, position| seeing_at(now, run, position, CarrierPhase::Clear);
    // Through acquisition and the hover, at the setpoint.
    while m.mode() != Mode::Descend {
        if now.is_multiple_of(FRAME) {
            run += 1;
        }
        m.step(&inputs(now, run, plan().setpoint));
        now += STEP;
        assert!(now < 5_000_000_000, "never descended");
    }
    // Far outside the cone (the setpoint stops) at heights: 8 mm above the surface
    // stays in Descend; on it, touchdown within the dwell.
    let off = Vector3::new(0.05, 0.0, 0.0);
    for (height, expect) in [(0.008, false), (0.0, true)] {
        let mut touched = false;
        for _ in 0..100 {
            if now.is_multiple_of(FRAME) {
                run += 1;
            }
            let mut p = plan().setpoint + off;
            p.z = surface_cam + height;
            let g = m.step(&inputs(now, run, p));
            now += STEP;
            if g.mode == Mode::Touchdown {
                assert!(g.position_setpoint.z > surface_cam + cfg.touchdown_margin);
                touched = true;
                break;
            }
        }
        assert_eq!(touched, expect, "at {height} m above the surface");
    }
}

#[test]
fn contact_report_means_touchdown() {
    let mut m = machine();
    let mut now: u64 = 0;
    let mut run = 0;
    loop {
        if now.is_multiple_of(FRAME) {
            run += 1;
        }
        let g = m.step(&ModeInputs {
            now_ns: now,
            last_vision_ns: Some(now - now % FRAME),
            vision_run: run,
            reference_fresh: false,
            position: Some(plan().setpoint),
            velocity: Some(Vector3::zeros()),
            resting_velocity: None,
            carrier: CarrierPhase::Clear,
            contact: m.mode() == Mode::Descend,
        });
        if g.mode == Mode::Touchdown {
            break;
        }
        now += STEP;
        assert!(now < 5_000_000_000);
    }
}

proptest! {
    /// Whatever the inputs, the setpoint never moves down unless a vision pose younger
    /// than the descent's pose-age limit (or a fresh reference) exists, and blind
    /// steering never asks to descend.
    #[test]
    fn never_descends_without_a_current_pose(
        events in proptest::collection::vec((0u8..4, -0.05f64..0.05, 0.3f64..1.5, any::<bool>()), 1..600)
    ) {
        let cfg = ModesConfig::default();
        let mut m = machine();
        let mut now = 0u64;
        let mut last_vision = None;
        let mut run = 0u32;
        let mut last_z: Option<f64> = None;
        for (kind, dx, z, reference) in events {
            match kind {
                0 => { last_vision = Some(now); run += 1; }
                1 => run = 0,
                _ => {}
            }
            let g = m.step(&ModeInputs {
                now_ns: now,
                last_vision_ns: last_vision,
                vision_run: run,
                reference_fresh: reference,
                position: Some(Vector3::new(plan().setpoint.x + dx, plan().setpoint.y, z)),
                velocity: Some(Vector3::zeros()),
                resting_velocity: None,
            carrier: CarrierPhase::Clear,
            contact: false,
            });
            let current = last_vision.is_some_and(|t| (now - t) as f64 * 1e-9 <= cfg.descend_max_pose_age_s);
            if let Some(z0) = last_z {
                if !current && !reference {
                    prop_assert!(g.position_setpoint.z >= z0 - 1e-12, "descended blind");
                }
            }
            if g.steering == Steering::Blind {
                prop_assert!(g.velocity_setpoint.z >= 0.0);
            }
            last_z = Some(g.position_setpoint.z);
            now += STEP * 3;
        }
    }
}

/// The carrier's phases in the final stretch: Hold stops a descent at the stretch's
/// top, Abort takes one already inside it back up there (never higher), and Abort
/// leaves a setpoint already at the surface alone.
#[test]
fn a_reversal_keeps_the_final_stretch_clear() {
    let cfg = ModesConfig::default();
    let touchdown = plan().surface_height + 0.10;
    let commit = touchdown + cfg.commit_height;
    let mut m = machine();
    let mut now: u64 = 0;
    let mut run = 0;
    let mut step = |m: &mut ModeMachine, phase: CarrierPhase, p: Option<Vector3<f64>>| {
        if now.is_multiple_of(FRAME) {
            run += 1;
        }
        let at = p.unwrap_or(m.plan().setpoint);
        let g = m.step(&seeing_at(now, run, at, phase));
        now += STEP;
        g
    };
    // Perfect tracking: the vehicle is where the setpoint was.
    let mut at = None;
    let mut hold_top = None;
    for _ in 0..2000 {
        let g = step(&mut m, CarrierPhase::Hold, at);
        at = Some(g.position_setpoint);
        if m.mode() == Mode::Descend && (g.position_setpoint.z - commit).abs() < 1e-12 {
            hold_top = Some(g.position_setpoint.z);
            break;
        }
    }
    assert!(
        hold_top.is_some(),
        "Hold stops the descent at the stretch's top"
    );
    for _ in 0..50 {
        let g = step(&mut m, CarrierPhase::Hold, at);
        assert_eq!(g.position_setpoint.z, commit);
        at = Some(g.position_setpoint);
    }
    // Clear: into the stretch, to halfway down it.
    let half = touchdown + cfg.commit_height / 2.0;
    loop {
        let g = step(&mut m, CarrierPhase::Clear, at);
        at = Some(g.position_setpoint);
        if g.position_setpoint.z < half {
            break;
        }
    }
    // Abort: back up, at the climb rate, to the top and no further.
    let z0 = at.unwrap().z;
    let g = step(&mut m, CarrierPhase::Abort, at);
    assert!(g.position_setpoint.z > z0);
    assert!(g.velocity_setpoint.z > 0.0);
    for _ in 0..200 {
        let g = step(&mut m, CarrierPhase::Abort, at);
        assert!(g.position_setpoint.z <= commit + 1e-12);
        at = Some(g.position_setpoint);
    }
    assert!((at.unwrap().z - commit).abs() < 1e-12);
    // Down to the surface with Clear; then Abort changes nothing there.
    loop {
        let g = step(&mut m, CarrierPhase::Clear, at);
        at = Some(g.position_setpoint);
        if g.position_setpoint.z <= touchdown {
            break;
        }
    }
    let z_surface = at.unwrap().z;
    let g = step(&mut m, CarrierPhase::Abort, at);
    assert!(g.position_setpoint.z <= z_surface);
}
