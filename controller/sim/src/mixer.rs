//! Quad-X control allocation: collective thrust and body torques to rotor thrusts and
//! speed commands, with saturation handled the way PX4 does with airmode off: roll and
//! pitch first (collective is lowered at the top, roll/pitch scaled down at the
//! bottom, thrust is never added), then as much yaw as still fits.
use crate::params::QuadrotorParams;
use nalgebra::{Matrix4, Vector3, Vector4};

/// The allocation for one airframe.
#[derive(Debug, Clone, PartialEq)]
pub struct Mixer {
    /// Inverse of the effectiveness matrix [thrust; roll; pitch; yaw] = B f.
    inverse: Matrix4<f64>,
    max_thrust: f64,
    motor_constant: f64,
}

impl Mixer {
    /// The mixer of `params`; `None` when the rotors cannot produce independent
    /// thrust, roll, pitch and yaw (e.g. all on one line, or all turning one way).
    pub fn new(params: &QuadrotorParams) -> Option<Self> {
        let mut b = Matrix4::zeros();
        for (i, r) in params.rotors.iter().enumerate() {
            b[(0, i)] = 1.0;
            b[(1, i)] = r.y_m;
            b[(2, i)] = -r.x_m;
            b[(3, i)] = r.spin.yaw_sign() * params.moment_constant;
        }
        let inverse = b.try_inverse()?;
        if !inverse.iter().all(|x| x.is_finite()) {
            return None;
        }
        Some(Self {
            inverse,
            max_thrust: params.max_rotor_thrust_n(),
            motor_constant: params.motor_constant,
        })
    }

    /// Rotor thrusts, N, each in [0, max], for `collective_n` and `torque_nm` (body).
    /// Non-finite inputs are read as zero.
    pub fn thrusts(&self, collective_n: f64, torque_nm: &Vector3<f64>) -> [f64; 4] {
        let fin = |x: f64| if x.is_finite() { x } else { 0.0 };
        let fmax = self.max_thrust;
        let t = fin(collective_n).clamp(0.0, 4.0 * fmax);
        let col: Vector4<f64> = self.inverse.column(0) * t;
        let mut rp: Vector4<f64> =
            self.inverse.column(1) * fin(torque_nm.x) + self.inverse.column(2) * fin(torque_nm.y);
        let yaw: Vector4<f64> = self.inverse.column(3) * fin(torque_nm.z);

        // Roll/pitch wider than the whole range: scale down to fit.
        let range = rp.max() - rp.min();
        if range > fmax {
            rp *= fmax / range;
        }
        let mut f = col + rp;
        // Top saturation: take collective away.
        let over = f.max() - fmax;
        if over > 0.0 {
            f.add_scalar_mut(-over);
        }
        // Bottom saturation: keep thrust, shrink roll/pitch about the collective.
        if f.min() < 0.0 {
            let base = f - rp;
            let mut s: f64 = 1.0;
            for i in 0..4 {
                if rp[i] < 0.0 {
                    s = s.min((base[i].max(0.0)) / -rp[i]);
                }
            }
            f = base + rp * s.clamp(0.0, 1.0);
        }
        // Yaw: the largest share in [0, 1] that keeps every rotor within range.
        let mut s: f64 = 1.0;
        for i in 0..4 {
            if yaw[i] > 0.0 {
                s = s.min((fmax - f[i]).max(0.0) / yaw[i]);
            } else if yaw[i] < 0.0 {
                s = s.min(f[i].max(0.0) / -yaw[i]);
            }
        }
        let f = f + yaw * s.clamp(0.0, 1.0);
        std::array::from_fn(|i| f[i].clamp(0.0, fmax))
    }

    /// Rotor speed commands, rad/s, for `collective_n` and `torque_nm`.
    pub fn speed_commands(&self, collective_n: f64, torque_nm: &Vector3<f64>) -> [f64; 4] {
        self.thrusts(collective_n, torque_nm)
            .map(|f| (f / self.motor_constant).sqrt())
    }
}
