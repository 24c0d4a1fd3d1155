//! What the estimator returns for a frame: a [`Fix`] (a pose with its quality), or
//! the [`Reason`] the frame gave none. A pose is never returned without being valid.

use crate::pose::Pose;
use std::fmt;
use std::str::FromStr;

/// The estimation method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Method {
    /// The thesis path (chapters 2-3): altitude and yaw from the lights, X/Y and
    /// roll/pitch from the single-bin DFT phase of each strip.
    Thesis,
    /// Perspective-n-point on the five lights (homography, then Levenberg-Marquardt).
    Lights,
    /// One least-squares fit over the lights and the moire phases, exact refraction.
    Moire,
}

impl Method {
    pub const ALL: [Method; 3] = [Method::Thesis, Method::Lights, Method::Moire];
    pub fn name(self) -> &'static str {
        match self {
            Method::Thesis => "thesis",
            Method::Lights => "lights",
            Method::Moire => "moire",
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Method, String> {
        Method::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| format!("unknown method `{s}` (thesis, lights or moire)"))
    }
}

/// Why a frame gave no pose. The numeric codes travel in shared-memory messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u16)]
pub enum Reason {
    /// The frame could not be read as an image of the camera's size.
    BadFrame = 1,
    /// Almost no light in the frame (a black frame, a blackout).
    NoPicture = 2,
    /// Fewer than five light candidates.
    TooFewLights = 3,
    /// No set of candidates fits the known light layout.
    NoLayoutMatch = 4,
    /// More than one candidate set fits: refusing to guess.
    AmbiguousLights = 5,
    /// A light or a strip needed for the fit lies outside the image.
    OutOfView = 6,
    /// The fringes are too weak or noisy for a phase (snow, colour cast, blur).
    WeakFringes = 7,
    /// The integer checks disagree (fine against coarse, X against Y, residuals).
    IntegerConflict = 8,
    /// The pose fit did not converge or its residuals are too large.
    FitFailed = 9,
    /// The integers have not been seeded yet and no seed was available.
    NotSeeded = 10,
}

impl Reason {
    pub const ALL: [Reason; 10] = [
        Reason::BadFrame,
        Reason::NoPicture,
        Reason::TooFewLights,
        Reason::NoLayoutMatch,
        Reason::AmbiguousLights,
        Reason::OutOfView,
        Reason::WeakFringes,
        Reason::IntegerConflict,
        Reason::FitFailed,
        Reason::NotSeeded,
    ];
    pub fn code(self) -> u16 {
        self as u16
    }
    pub fn from_code(code: u16) -> Option<Reason> {
        Reason::ALL.into_iter().find(|r| r.code() == code)
    }
    /// A short kebab-case name, for CSV columns and logs.
    pub fn name(self) -> &'static str {
        match self {
            Reason::BadFrame => "bad-frame",
            Reason::NoPicture => "no-picture",
            Reason::TooFewLights => "too-few-lights",
            Reason::NoLayoutMatch => "no-layout-match",
            Reason::AmbiguousLights => "ambiguous-lights",
            Reason::OutOfView => "out-of-view",
            Reason::WeakFringes => "weak-fringes",
            Reason::IntegerConflict => "integer-conflict",
            Reason::FitFailed => "fit-failed",
            Reason::NotSeeded => "not-seeded",
        }
    }
}

impl fmt::Display for Reason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Where the fringe integers of a fix came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IntegerSource {
    /// The method uses no fringe integers (`lights`).
    NotUsed,
    /// Seeded from an external reference on (re-)acquisition.
    Reference,
    /// Seeded from the target itself (lights pose, coarse-to-fine), no reference.
    SelfSeeded,
    /// Carried from the previous frame by phase unwrapping.
    Tracked,
}

/// One-sigma uncertainty of a fix, per axis (metres, radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Uncertainty {
    pub position: [f64; 3],
    /// roll, pitch, yaw.
    pub attitude: [f64; 3],
}

/// A valid pose and what is known of its quality.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fix {
    pub pose: Pose,
    pub uncertainty: Option<Uncertainty>,
    pub integers: IntegerSource,
    /// True on the first fix after frames without one (the integers were derived again).
    pub reacquired: bool,
}

/// The estimator's answer for one frame.
pub type Estimate = Result<Fix, Reason>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip() {
        for r in Reason::ALL {
            assert_eq!(Reason::from_code(r.code()), Some(r));
        }
        assert_eq!(Reason::from_code(0), None);
        for m in Method::ALL {
            assert_eq!(m.name().parse::<Method>(), Ok(m));
        }
        assert!("fast".parse::<Method>().is_err());
    }
}
