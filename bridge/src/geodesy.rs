//! WGS84 geodesy in closed form: geodetic to ECEF (exact), ECEF to the local
//! East-North-Up frame of an origin (a rotation), and ECEF back to geodetic
//! (iterated to sub-micrometre, used only by tests and diagnostics).
//!
//! Why closed forms and not a flat-earth approximation: over a 1 km landing area
//! the flat-earth error reaches centimetres, larger than the estimator's error
//! budget the reference must check.

use nalgebra::{Matrix3, Vector3};

/// WGS84 semi-major axis, metres.
pub const WGS84_A: f64 = 6_378_137.0;
/// WGS84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// WGS84 first eccentricity squared, `f (2 - f)`.
pub const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);

/// A geodetic position on WGS84: latitude and longitude in radians, height
/// above the ellipsoid in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geodetic {
    /// Latitude, radians, north positive.
    pub lat_rad: f64,
    /// Longitude, radians, east positive.
    pub lon_rad: f64,
    /// Height above the WGS84 ellipsoid, metres (not above mean sea level).
    pub height_m: f64,
}

impl Geodetic {
    /// From degrees (NMEA and gpsd speak degrees).
    pub fn from_degrees(lat_deg: f64, lon_deg: f64, height_m: f64) -> Self {
        Self {
            lat_rad: lat_deg.to_radians(),
            lon_rad: lon_deg.to_radians(),
            height_m,
        }
    }

    /// Whether the numbers are finite and the latitude is within +-90 degrees.
    pub fn is_valid(&self) -> bool {
        self.lat_rad.is_finite()
            && self.lon_rad.is_finite()
            && self.height_m.is_finite()
            && self.lat_rad.abs() <= std::f64::consts::FRAC_PI_2
    }

    /// Earth-centred, Earth-fixed coordinates, metres:
    /// `N = a / sqrt(1 - e2 sin^2 lat)`,
    /// `x = (N + h) cos lat cos lon`, `y = (N + h) cos lat sin lon`,
    /// `z = (N (1 - e2) + h) sin lat`.
    pub fn to_ecef(&self) -> Vector3<f64> {
        let (sl, cl) = self.lat_rad.sin_cos();
        let (so, co) = self.lon_rad.sin_cos();
        let n = WGS84_A / (1.0 - WGS84_E2 * sl * sl).sqrt();
        Vector3::new(
            (n + self.height_m) * cl * co,
            (n + self.height_m) * cl * so,
            (n * (1.0 - WGS84_E2) + self.height_m) * sl,
        )
    }

    /// From ECEF, by fixed-point iteration on latitude (converges to 1e-12 rad
    /// in a few steps anywhere outside the Earth's centre).
    pub fn from_ecef(p: &Vector3<f64>) -> Self {
        let lon = p.y.atan2(p.x);
        let r = p.x.hypot(p.y);
        let mut lat = p.z.atan2(r * (1.0 - WGS84_E2));
        let mut h = 0.0;
        for _ in 0..10 {
            let sl = lat.sin();
            let n = WGS84_A / (1.0 - WGS84_E2 * sl * sl).sqrt();
            h = if lat.cos().abs() > 1e-9 {
                r / lat.cos() - n
            } else {
                p.z.abs() - n * (1.0 - WGS84_E2)
            };
            lat = p.z.atan2(r * (1.0 - WGS84_E2 * n / (n + h)));
        }
        Self {
            lat_rad: lat,
            lon_rad: lon,
            height_m: h,
        }
    }
}

/// The rotation from ECEF to the ENU frame at `origin`: rows are East, North,
/// Up expressed in ECEF.
pub fn ecef_to_enu_rotation(origin: &Geodetic) -> Matrix3<f64> {
    let (sl, cl) = origin.lat_rad.sin_cos();
    let (so, co) = origin.lon_rad.sin_cos();
    Matrix3::new(-so, co, 0.0, -sl * co, -sl * so, cl, cl * co, cl * so, sl)
}

/// A local East-North-Up frame about a surveyed origin, with its ECEF origin
/// and rotation computed once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnuFrame {
    origin: Geodetic,
    origin_ecef: Vector3<f64>,
    r_enu_ecef: Matrix3<f64>,
}

impl EnuFrame {
    /// The ENU frame at `origin`.
    pub fn new(origin: Geodetic) -> Self {
        Self {
            origin,
            origin_ecef: origin.to_ecef(),
            r_enu_ecef: ecef_to_enu_rotation(&origin),
        }
    }

    /// The origin.
    pub fn origin(&self) -> &Geodetic {
        &self.origin
    }

    /// A geodetic point in this ENU frame, metres. The difference is taken in
    /// ECEF before rotating, so nothing is lost to cancellation beyond
    /// double precision of the ~6.4e6 m coordinates (~1e-9 m).
    pub fn to_enu(&self, p: &Geodetic) -> Vector3<f64> {
        self.r_enu_ecef * (p.to_ecef() - self.origin_ecef)
    }

    /// An ENU point back to geodetic.
    pub fn to_geodetic(&self, enu: &Vector3<f64>) -> Geodetic {
        Geodetic::from_ecef(&(self.origin_ecef + self.r_enu_ecef.transpose() * enu))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ecef_closed_form_at_known_points() {
        // Equator / prime meridian: x = a.
        let p = Geodetic::from_degrees(0.0, 0.0, 0.0).to_ecef();
        assert!((p - Vector3::new(WGS84_A, 0.0, 0.0)).norm() < 1e-9);
        // North pole: z = b = a (1 - f).
        let p = Geodetic::from_degrees(90.0, 0.0, 0.0).to_ecef();
        assert!((p.z - WGS84_A * (1.0 - WGS84_F)).abs() < 1e-9);
        assert!(p.x.abs() < 1e-6);
        // 90 E, 100 m up: y = a + 100.
        let p = Geodetic::from_degrees(0.0, 90.0, 100.0).to_ecef();
        assert!((p.y - (WGS84_A + 100.0)).abs() < 1e-9);
    }

    #[test]
    fn enu_axes_are_east_north_up_and_orthonormal() {
        let o = Geodetic::from_degrees(42.36, -71.09, 10.0);
        let r = ecef_to_enu_rotation(&o);
        assert!((r * r.transpose() - Matrix3::identity()).norm() < 1e-15);
        assert!((r.determinant() - 1.0).abs() < 1e-15);
        let f = EnuFrame::new(o);
        // 1 m straight up is (0, 0, 1).
        let up = f.to_enu(&Geodetic {
            height_m: 11.0,
            ..o
        });
        assert!((up - Vector3::z()).norm() < 1e-9);
        // A tiny step east in longitude is +E with length (N + h) cos(lat) dlon.
        let dlon = 1e-7;
        let e = f.to_enu(&Geodetic {
            lon_rad: o.lon_rad + dlon,
            ..o
        });
        let sl = o.lat_rad.sin();
        let n = WGS84_A / (1.0 - WGS84_E2 * sl * sl).sqrt();
        assert!((e.x - (n + 10.0) * o.lat_rad.cos() * dlon).abs() < 1e-6);
        assert!(e.y.abs() < 1e-6 && e.z.abs() < 1e-6);
    }

    #[test]
    fn geodetic_round_trip() {
        for &(lat, lon, h) in &[
            (0.0, 0.0, 0.0),
            (45.0, 10.0, 500.0),
            (-89.9, 179.0, -30.0),
            (89.99, -120.0, 8000.0),
        ] {
            let g = Geodetic::from_degrees(lat, lon, h);
            let back = Geodetic::from_ecef(&g.to_ecef());
            assert!((back.lat_rad - g.lat_rad).abs() < 1e-11, "{lat}");
            assert!((back.lon_rad - g.lon_rad).abs() < 1e-11);
            assert!((back.height_m - h).abs() < 1e-6);
        }
    }
}
