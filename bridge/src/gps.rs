//! A GNSS fix as both GPS inputs (NMEA sentences, gpsd JSON) produce it.

use crate::geodesy::Geodetic;
use crate::reference::{FixQuality, UtcTime};

/// One-sigma position errors a receiver estimates (NMEA GST, gpsd GST or TPV
/// epx/epy/epv), metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionSigma {
    /// Along latitude (north), metres.
    pub lat_m: f64,
    /// Along longitude (east), metres.
    pub lon_m: f64,
    /// Vertical, metres; None when not reported.
    pub alt_m: Option<f64>,
}

/// A position fix of a GNSS receiver's antenna.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsFix {
    /// UTC time of the fix (the sensor's time).
    pub time: Option<UtcTime>,
    /// Latitude, degrees, north positive.
    pub lat_deg: f64,
    /// Longitude, degrees, east positive.
    pub lon_deg: f64,
    /// Height above the WGS84 ellipsoid, metres: reported directly (gpsd
    /// `altHAE`) or MSL altitude + geoid separation. None when the receiver
    /// gave no way to get it: then only the horizontal position is known.
    pub height_ellipsoid_m: Option<f64>,
    /// Altitude above mean sea level (the geoid), metres.
    pub altitude_msl_m: Option<f64>,
    /// Geoid separation (geoid above ellipsoid), metres.
    pub geoid_separation_m: Option<f64>,
    /// Fix kind.
    pub fix: FixQuality,
    /// Horizontal dilution of precision.
    pub hdop: Option<f64>,
    /// Satellites used.
    pub satellites: Option<u32>,
    /// Estimated one-sigma errors.
    pub sigma: Option<PositionSigma>,
}

impl GpsFix {
    /// The antenna's geodetic position, if the ellipsoidal height is known.
    pub fn geodetic(&self) -> Option<Geodetic> {
        let h = self.height_ellipsoid_m?;
        let g = Geodetic::from_degrees(self.lat_deg, self.lon_deg, h);
        g.is_valid().then_some(g)
    }
}

/// `MSL + separation` when both are known: the definition of the geoid
/// separation (N = h - H).
pub(crate) fn ellipsoid_height(msl: Option<f64>, separation: Option<f64>) -> Option<f64> {
    Some(msl? + separation?)
}
