//! 6-DOF rigid body: position and velocity in W, attitude R_WB as a unit quaternion,
//! body rates in B; Newton-Euler with the gyroscopic term, integrated by classical RK4
//! (fourth order, so free fall and torque-free spin are reproduced to rounding at
//! 1 ms steps; the quaternion is renormalised after each step).
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// The body's kinematic state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyState {
    /// CoG position in W, m.
    pub position: Vector3<f64>,
    /// CoG velocity in W, m/s.
    pub velocity: Vector3<f64>,
    /// R_WB.
    pub attitude: UnitQuaternion<f64>,
    /// Angular velocity of B relative to W, in B axes, rad/s.
    pub rates: Vector3<f64>,
}

/// Force (in W) and torque (in B, about the CoG) acting on the body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wrench {
    /// Total force in W, N (gravity included).
    pub force_world: Vector3<f64>,
    /// Torque about the CoG in B, N m.
    pub torque_body: Vector3<f64>,
}

#[derive(Clone, Copy)]
struct Raw {
    p: Vector3<f64>,
    v: Vector3<f64>,
    q: Quaternion<f64>,
    w: Vector3<f64>,
}

impl Raw {
    fn add(&self, d: &Raw, h: f64) -> Raw {
        Raw {
            p: self.p + d.p * h,
            v: self.v + d.v * h,
            q: self.q + d.q * h,
            w: self.w + d.w * h,
        }
    }
    fn state(&self) -> BodyState {
        BodyState {
            position: self.p,
            velocity: self.v,
            attitude: UnitQuaternion::new_normalize(self.q),
            rates: self.w,
        }
    }
}

/// One RK4 step of `dt_s` for a body of `mass_kg` and principal inertia `inertia`, with
/// the wrench given as a function of the (intermediate) state.
pub fn rk4_step<F>(
    state: &BodyState,
    mass_kg: f64,
    inertia: &Vector3<f64>,
    dt_s: f64,
    mut wrench: F,
) -> BodyState
where
    F: FnMut(&BodyState) -> Wrench,
{
    let mut deriv = |r: &Raw| -> Raw {
        let s = r.state();
        let wr = wrench(&s);
        let jw = inertia.component_mul(&r.w);
        let wdot = (wr.torque_body - r.w.cross(&jw)).component_div(inertia);
        let omega = Quaternion::from_imag(r.w);
        Raw {
            p: r.v,
            v: wr.force_world / mass_kg,
            q: r.q * omega * 0.5,
            w: wdot,
        }
    };
    let y = Raw {
        p: state.position,
        v: state.velocity,
        q: *state.attitude.quaternion(),
        w: state.rates,
    };
    let k1 = deriv(&y);
    let k2 = deriv(&y.add(&k1, dt_s / 2.0));
    let k3 = deriv(&y.add(&k2, dt_s / 2.0));
    let k4 = deriv(&y.add(&k3, dt_s));
    let h = dt_s / 6.0;
    let next = Raw {
        p: y.p + (k1.p + k2.p * 2.0 + k3.p * 2.0 + k4.p) * h,
        v: y.v + (k1.v + k2.v * 2.0 + k3.v * 2.0 + k4.v) * h,
        q: y.q + (k1.q + k2.q * 2.0 + k3.q * 2.0 + k4.q) * h,
        w: y.w + (k1.w + k2.w * 2.0 + k3.w * 2.0 + k4.w) * h,
    };
    next.state()
}
