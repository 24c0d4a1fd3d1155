//! gpsd's JSON reports (the lines of TCP port 2947 after [`WATCH_COMMAND`]):
//! TPV for the position, SKY for HDOP, GST for error sigmas, assembled into
//! [`GpsFix`]es by [`GpsdFixBuilder`].
//!
//! Field names are those of gpsd 3.2x (`altHAE`, `altMSL`, `geoidSep`); an older
//! gpsd sends `alt` (above MSL) only, then the ellipsoidal height needs
//! `geoidSep` and is None without it. Sigmas: GST's `lat`/`lon`/`alt` are one
//! sigma and preferred; without GST, TPV's `epy`/`epx`/`epv` (gpsd documents
//! them as 95 % estimates) are divided by 1.96.

use serde::Deserialize;
use thiserror::Error;

use crate::gps::{ellipsoid_height, GpsFix, PositionSigma};
use crate::guard::DropReason;
use crate::reference::{FixQuality, UtcTime};

/// The command a client writes after connecting to start the JSON stream.
pub const WATCH_COMMAND: &str = "?WATCH={\"enable\":true,\"json\":true}\n";
/// The longest line accepted (a SKY with many satellites is a few KiB).
pub const MAX_LINE_LEN: usize = 16 * 1024;
/// Sigmas older than this (relative to the TPV time) are not attached.
const MAX_AGE_NS: u64 = 1_500_000_000;

/// Why a line was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum GpsdError {
    /// Longer than [`MAX_LINE_LEN`].
    #[error("line of {0} bytes is too long")]
    Oversized(usize),
    /// Not JSON, or a known class with wrongly typed fields, or a bad time.
    #[error("bad gpsd JSON")]
    BadJson,
    /// A TPV without a 2-D or 3-D fix, or without lat/lon.
    #[error("no fix")]
    NoFix,
}

impl GpsdError {
    /// The drop counter this error goes to.
    pub const fn reason(self) -> DropReason {
        match self {
            GpsdError::Oversized(_) => DropReason::Oversized,
            GpsdError::BadJson => DropReason::BadJson,
            GpsdError::NoFix => DropReason::NoFix,
        }
    }
}

#[derive(Deserialize)]
#[serde(tag = "class")]
enum Report {
    #[serde(rename = "TPV")]
    Tpv(Tpv),
    #[serde(rename = "SKY")]
    Sky(Sky),
    #[serde(rename = "GST")]
    Gst(Gst),
    #[serde(other)]
    Other,
}

#[derive(Deserialize)]
#[allow(non_snake_case)]
struct Tpv {
    #[serde(default)]
    mode: u8,
    status: Option<u8>,
    time: Option<String>,
    lat: Option<f64>,
    lon: Option<f64>,
    alt: Option<f64>,
    altHAE: Option<f64>,
    altMSL: Option<f64>,
    geoidSep: Option<f64>,
    epx: Option<f64>,
    epy: Option<f64>,
    epv: Option<f64>,
}

#[derive(Deserialize)]
#[allow(non_snake_case)]
struct Sky {
    time: Option<String>,
    hdop: Option<f64>,
    uSat: Option<u32>,
}

#[derive(Deserialize)]
struct Gst {
    time: Option<String>,
    lat: Option<f64>,
    lon: Option<f64>,
    alt: Option<f64>,
}

/// A gpsd report the bridge uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GpsdReport {
    /// TPV with a fix (sigmas from epx/epy/epv only).
    Tpv(GpsFix),
    /// SKY: dilution and satellites used.
    Sky {
        /// Time of the report.
        time: Option<UtcTime>,
        /// HDOP.
        hdop: Option<f64>,
        /// Satellites used.
        satellites: Option<u32>,
    },
    /// GST: one-sigma errors.
    Gst {
        /// Time of the estimate.
        time: Option<UtcTime>,
        /// The sigmas.
        sigma: PositionSigma,
    },
    /// VERSION, DEVICES, WATCH, ... : nothing to use.
    Other,
}

fn digits(s: &[u8]) -> Option<u64> {
    if s.is_empty() || !s.iter().all(u8::is_ascii_digit) {
        return None;
    }
    s.iter().try_fold(0u64, |a, &d| {
        a.checked_mul(10)?.checked_add(u64::from(d - b'0'))
    })
}

/// Parse gpsd's ISO 8601 UTC time, `YYYY-MM-DDTHH:MM:SS[.fff...]Z`.
pub fn parse_time(s: &str) -> Option<UtcTime> {
    let b = s.as_bytes();
    if b.len() < 20
        || b[4] != b'-'
        || b[7] != b'-'
        || b[10] != b'T'
        || b[13] != b':'
        || b[16] != b':'
    {
        return None;
    }
    let (rest, z) = b.split_at(b.len() - 1);
    if z != b"Z" {
        return None;
    }
    let year = i32::try_from(digits(&rest[0..4])?).ok()?;
    let month = u8::try_from(digits(&rest[5..7])?).ok()?;
    let day = u8::try_from(digits(&rest[8..10])?).ok()?;
    let (h, m, sec) = (
        digits(&rest[11..13])?,
        digits(&rest[14..16])?,
        digits(&rest[17..19])?,
    );
    if !(1..=12).contains(&month) || !(1..=31).contains(&day) || h > 23 || m > 59 || sec > 60 {
        return None;
    }
    let mut nanos = 0u64;
    if rest.len() > 19 {
        if rest[19] != b'.' {
            return None;
        }
        let frac = &rest[20..];
        if frac.is_empty() || frac.len() > 9 {
            return None;
        }
        nanos = digits(frac)? * 10u64.pow(9 - frac.len() as u32);
    }
    Some(UtcTime {
        date: Some((year, month, day)),
        nanos_of_day: ((h * 60 + m) * 60 + sec) * 1_000_000_000 + nanos,
    })
}

fn time(t: &Option<String>) -> Result<Option<UtcTime>, GpsdError> {
    t.as_deref()
        .map(|s| parse_time(s).ok_or(GpsdError::BadJson))
        .transpose()
}

fn fix_quality(mode: u8, status: Option<u8>) -> FixQuality {
    match (mode, status) {
        (0 | 1, _) | (_, Some(7)) => FixQuality::NoFix,
        (_, Some(5 | 8)) => FixQuality::Estimated,
        (2, _) => FixQuality::Fix2d,
        (_, Some(2)) => FixQuality::Differential,
        (_, Some(3)) => FixQuality::RtkFixed,
        (_, Some(4)) => FixQuality::RtkFloat,
        _ => FixQuality::Fix3d,
    }
}

/// Parse one line of gpsd JSON.
pub fn parse_line(line: &[u8]) -> Result<GpsdReport, GpsdError> {
    if line.len() > MAX_LINE_LEN {
        return Err(GpsdError::Oversized(line.len()));
    }
    let report: Report = serde_json::from_slice(line).map_err(|_| GpsdError::BadJson)?;
    Ok(match report {
        Report::Tpv(t) => {
            let fix = fix_quality(t.mode, t.status);
            let (Some(lat), Some(lon)) = (t.lat, t.lon) else {
                return Err(GpsdError::NoFix);
            };
            if fix == FixQuality::NoFix {
                return Err(GpsdError::NoFix);
            }
            let msl = t.altMSL.or(t.alt);
            // A 2-D fix has no measured height, whatever numbers come with it.
            let height = if fix == FixQuality::Fix2d {
                None
            } else {
                t.altHAE.or(ellipsoid_height(msl, t.geoidSep))
            };
            let sigma = match (t.epy, t.epx) {
                (Some(y), Some(x)) => Some(PositionSigma {
                    lat_m: y / 1.96,
                    lon_m: x / 1.96,
                    alt_m: t.epv.map(|v| v / 1.96),
                }),
                _ => None,
            };
            GpsdReport::Tpv(GpsFix {
                time: time(&t.time)?,
                lat_deg: lat,
                lon_deg: lon,
                height_ellipsoid_m: height,
                altitude_msl_m: msl,
                geoid_separation_m: t.geoidSep,
                fix,
                hdop: None,
                satellites: None,
                sigma,
            })
        }
        Report::Sky(s) => GpsdReport::Sky {
            time: time(&s.time)?,
            hdop: s.hdop,
            satellites: s.uSat,
        },
        Report::Gst(g) => match (g.lat, g.lon) {
            (Some(lat_m), Some(lon_m)) => GpsdReport::Gst {
                time: time(&g.time)?,
                sigma: PositionSigma {
                    lat_m,
                    lon_m,
                    alt_m: g.alt,
                },
            },
            _ => GpsdReport::Other,
        },
        Report::Other => GpsdReport::Other,
    })
}

/// Assembles TPV + SKY + GST of one gpsd into fixes.
#[derive(Debug, Clone, Default)]
pub struct GpsdFixBuilder {
    sky: Option<(Option<f64>, Option<u32>, Option<UtcTime>)>,
    gst: Option<(PositionSigma, Option<UtcTime>)>,
}

/// Whether a side report at `side` may be attached to a fix at `fix`: same
/// day and within [`MAX_AGE_NS`], or either without a time (then the latest).
fn near(fix: Option<UtcTime>, side: Option<UtcTime>) -> bool {
    match (fix, side) {
        (Some(a), Some(b)) => {
            a.date == b.date && a.nanos_of_day.abs_diff(b.nanos_of_day) <= MAX_AGE_NS
        }
        _ => true,
    }
}

impl GpsdFixBuilder {
    /// A builder with no history.
    pub fn new() -> Self {
        Self::default()
    }

    /// Feed one line: a fix for each TPV with a fix (with the latest SKY HDOP
    /// and GST sigmas when near in time), `Ok(None)` for the other reports.
    pub fn push(&mut self, line: &[u8]) -> Result<Option<GpsFix>, GpsdError> {
        match parse_line(line)? {
            GpsdReport::Tpv(mut fix) => {
                if let Some((hdop, sats, t)) = self.sky {
                    if near(fix.time, t) {
                        fix.hdop = hdop;
                        fix.satellites = sats;
                    }
                }
                if let Some((sigma, t)) = self.gst {
                    if near(fix.time, t) {
                        fix.sigma = Some(sigma);
                    }
                }
                Ok(Some(fix))
            }
            GpsdReport::Sky {
                time,
                hdop,
                satellites,
            } => {
                self.sky = Some((hdop, satellites, time));
                Ok(None)
            }
            GpsdReport::Gst { time, sigma } => {
                self.gst = Some((sigma, time));
                Ok(None)
            }
            GpsdReport::Other => Ok(None),
        }
    }
}
