//! NMEA 0183 GGA, RMC and GST sentences (through the `nmea` crate) assembled
//! into [`GpsFix`]es.
//!
//! GGA carries the position, fix quality, HDOP and altitudes; RMC the date; GST
//! the error sigmas. A receiver sends them as separate sentences of one epoch,
//! so [`NmeaFixBuilder`] keeps the latest RMC date and GST sigmas and emits a fix
//! on each GGA. GGA's fix quality 1 does not tell 2-D from 3-D; it is taken as
//! 3-D (receivers flag a 2-D fix only in GSA).
//!
//! The `nmea` crate gives altitudes as `f32`: below 8 km that is a resolution
//! under 0.5 mm, kept.

use chrono::{Datelike, NaiveTime, Timelike};
use nmea::sentences::FixType;
use nmea::ParseResult;
use thiserror::Error;

use crate::gps::{ellipsoid_height, GpsFix, PositionSigma};
use crate::guard::DropReason;
use crate::reference::{FixQuality, UtcTime};

/// The longest line accepted (the crate's limit, 102 characters, which covers
/// the oversized sentences some receivers emit).
pub const MAX_SENTENCE_LEN: usize = nmea::SENTENCE_MAX_LEN;

/// GST sigmas older than this (relative to the GGA's time of day) are not
/// attached to a fix.
const GST_MAX_AGE_NS: u64 = 1_500_000_000;

/// Why a sentence was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum NmeaError {
    /// Longer than [`MAX_SENTENCE_LEN`].
    #[error("sentence of {0} bytes is too long")]
    Oversized(usize),
    /// The checksum after `*` does not match the XOR of the body.
    #[error("checksum mismatch: computed {computed:02X}, found {found:02X}")]
    BadChecksum {
        /// XOR of the bytes between `$` and `*`.
        computed: u8,
        /// The checksum written in the sentence.
        found: u8,
    },
    /// Not a well-formed GGA / RMC / GST sentence.
    #[error("malformed sentence")]
    Malformed,
    /// A number that is NaN or infinite.
    #[error("non-finite number")]
    NonFinite,
    /// A GGA without a position fix.
    #[error("no fix")]
    NoFix,
}

impl NmeaError {
    /// The drop counter this error goes to.
    pub const fn reason(self) -> DropReason {
        match self {
            NmeaError::Oversized(_) => DropReason::Oversized,
            NmeaError::BadChecksum { .. } => DropReason::BadChecksum,
            NmeaError::Malformed => DropReason::Malformed,
            NmeaError::NonFinite => DropReason::NonFinite,
            NmeaError::NoFix => DropReason::NoFix,
        }
    }
}

/// The part of a sentence the bridge uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GpsSentence {
    /// GGA: a position fix (time of day only).
    Gga(GpsFix),
    /// RMC: the date of a time of day, and whether the receiver calls it valid.
    Rmc {
        /// UTC time with date.
        time: Option<UtcTime>,
        /// Status A or D.
        valid: bool,
    },
    /// GST: error sigmas at a time of day.
    Gst {
        /// Time of day of the estimate.
        time: Option<UtcTime>,
        /// The sigmas.
        sigma: PositionSigma,
    },
    /// A valid sentence of another type (GSA, VTG, ...): nothing to use.
    Other,
}

fn nanos_of_day(t: &NaiveTime) -> u64 {
    u64::from(t.num_seconds_from_midnight()) * 1_000_000_000 + u64::from(t.nanosecond())
}

fn finite(v: Option<f32>) -> Result<Option<f64>, NmeaError> {
    match v {
        Some(x) if !x.is_finite() => Err(NmeaError::NonFinite),
        other => Ok(other.map(f64::from)),
    }
}

fn fix_quality(t: FixType) -> FixQuality {
    match t {
        FixType::Invalid => FixQuality::NoFix,
        FixType::Gps => FixQuality::Fix3d,
        FixType::DGps | FixType::Pps => FixQuality::Differential,
        FixType::Rtk => FixQuality::RtkFixed,
        FixType::FloatRtk => FixQuality::RtkFloat,
        FixType::Estimated | FixType::Manual | FixType::Simulation => FixQuality::Estimated,
    }
}

/// Parse one sentence (with or without the trailing CR LF).
pub fn parse_sentence(line: &[u8]) -> Result<GpsSentence, NmeaError> {
    let line = line.strip_suffix(b"\n").unwrap_or(line);
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    if line.len() > MAX_SENTENCE_LEN {
        return Err(NmeaError::Oversized(line.len()));
    }
    let parsed = nmea::parse_bytes(line).map_err(|e| match e {
        nmea::Error::ChecksumMismatch { calculated, found } => NmeaError::BadChecksum {
            computed: calculated,
            found,
        },
        nmea::Error::SentenceLength(n) => NmeaError::Oversized(n),
        _ => NmeaError::Malformed,
    })?;
    match parsed {
        ParseResult::GGA(g) => {
            let fix = g.fix_type.map_or(FixQuality::NoFix, fix_quality);
            let (Some(lat), Some(lon)) = (g.latitude, g.longitude) else {
                return Err(NmeaError::NoFix);
            };
            if !lat.is_finite() || !lon.is_finite() {
                return Err(NmeaError::NonFinite);
            }
            if fix == FixQuality::NoFix {
                return Err(NmeaError::NoFix);
            }
            let msl = finite(g.altitude)?;
            let sep = finite(g.geoid_separation)?;
            Ok(GpsSentence::Gga(GpsFix {
                time: g.fix_time.map(|t| UtcTime {
                    date: None,
                    nanos_of_day: nanos_of_day(&t),
                }),
                lat_deg: lat,
                lon_deg: lon,
                height_ellipsoid_m: ellipsoid_height(msl, sep),
                altitude_msl_m: msl,
                geoid_separation_m: sep,
                fix,
                hdop: finite(g.hdop)?,
                satellites: g.fix_satellites,
                sigma: None,
            }))
        }
        ParseResult::RMC(r) => {
            let date = r.fix_date.and_then(|d| {
                Some((
                    d.year(),
                    u8::try_from(d.month()).ok()?,
                    u8::try_from(d.day()).ok()?,
                ))
            });
            Ok(GpsSentence::Rmc {
                time: r.fix_time.map(|t| UtcTime {
                    date,
                    nanos_of_day: nanos_of_day(&t),
                }),
                valid: !matches!(
                    r.status_of_fix,
                    nmea::sentences::rmc::RmcStatusOfFix::Invalid
                ),
            })
        }
        ParseResult::GST(s) => {
            let (Some(lat), Some(lon)) = (finite(s.lat_sd)?, finite(s.long_sd)?) else {
                return Err(NmeaError::Malformed);
            };
            Ok(GpsSentence::Gst {
                time: s.time.map(|t| UtcTime {
                    date: None,
                    nanos_of_day: nanos_of_day(&t),
                }),
                sigma: PositionSigma {
                    lat_m: lat,
                    lon_m: lon,
                    alt_m: finite(s.alt_sd)?,
                },
            })
        }
        _ => Ok(GpsSentence::Other),
    }
}

/// Assembles GGA + RMC + GST of one receiver into fixes.
#[derive(Debug, Clone, Default)]
pub struct NmeaFixBuilder {
    last_date: Option<((i32, u8, u8), u64)>,
    last_gst: Option<(PositionSigma, Option<u64>)>,
}

impl NmeaFixBuilder {
    /// A builder with no history.
    pub fn new() -> Self {
        Self::default()
    }

    /// Feed one line. Returns a fix on each good GGA (dated by the last RMC of
    /// the same day, with the last GST sigmas if recent), `Ok(None)` for the
    /// other useful sentences, or the reason the line is dropped.
    pub fn push(&mut self, line: &[u8]) -> Result<Option<GpsFix>, NmeaError> {
        match parse_sentence(line)? {
            GpsSentence::Gga(mut fix) => {
                let tod = fix.time.map(|t| t.nanos_of_day);
                if let (Some(t), Some((date, rmc_tod))) = (tod, self.last_date) {
                    // Same UTC day only: the GGA may not be after midnight.
                    if t >= rmc_tod && t - rmc_tod <= GST_MAX_AGE_NS {
                        fix.time = Some(UtcTime {
                            date: Some(date),
                            nanos_of_day: t,
                        });
                    }
                }
                if let Some((sigma, gst_tod)) = self.last_gst {
                    let recent = match (tod, gst_tod) {
                        (Some(a), Some(b)) => a.abs_diff(b) <= GST_MAX_AGE_NS,
                        _ => false,
                    };
                    if recent {
                        fix.sigma = Some(sigma);
                    }
                }
                Ok(Some(fix))
            }
            GpsSentence::Rmc { time, .. } => {
                if let Some(UtcTime {
                    date: Some(d),
                    nanos_of_day,
                }) = time
                {
                    self.last_date = Some((d, nanos_of_day));
                }
                Ok(None)
            }
            GpsSentence::Gst { time, sigma } => {
                self.last_gst = Some((sigma, time.map(|t| t.nanos_of_day)));
                Ok(None)
            }
            GpsSentence::Other => Ok(None),
        }
    }
}
