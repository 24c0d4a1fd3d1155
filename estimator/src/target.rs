//! The moire target: five red lights, four grating strips, the two-layer stack.
//!
//! The file format is the TOML of `thesis-target.toml` (see its comments for the
//! ruling and phase-offset convention). Every length is in metres in the target
//! frame T: origin at light B on the top printed layer, X towards E, Y towards C.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The target the product ships with (the thesis's 21.5 cm x 27.94 cm board).
pub const DEFAULT_TARGET_TOML: &str = include_str!("../data/thesis-target.toml");

/// The five lights, in the fixed order A, B, C, D, E.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum LightId {
    A = 0,
    B = 1,
    C = 2,
    D = 3,
    E = 4,
}

impl LightId {
    pub const ALL: [LightId; 5] = [LightId::A, LightId::B, LightId::C, LightId::D, LightId::E];
    pub fn name(self) -> char {
        ['A', 'B', 'C', 'D', 'E'][self as usize]
    }
}

/// The target axis a strip's phase runs along (its lines are perpendicular to it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    X,
    Y,
}

impl Axis {
    /// (along, across) coordinates of a target point for a strip along this axis.
    #[inline]
    pub fn split(self, p: Vector2<f64>) -> (f64, f64) {
        match self {
            Axis::X => (p.x, p.y),
            Axis::Y => (p.y, p.x),
        }
    }
    /// The target point of (along, across) strip coordinates.
    #[inline]
    pub fn join(self, along: f64, across: f64) -> Vector2<f64> {
        match self {
            Axis::X => Vector2::new(along, across),
            Axis::Y => Vector2::new(across, along),
        }
    }
}

/// Fine or coarse: which rung of the coarse-to-fine integer ladder a strip is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pitch {
    Fine,
    Coarse,
}

/// One grating strip: the same Ronchi ruling on both layers, `phase_offset` apart.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Grating {
    pub name: String,
    pub axis: Axis,
    /// Ruling wavelength L, metres.
    pub wavelength: f64,
    /// Bounds of the strip along its axis.
    pub start: f64,
    pub end: f64,
    /// Bounds across its axis.
    pub band: [f64; 2],
    /// Small-angle refraction factor k = d / (d - 2t + 2t/n) (calibrated per strip).
    pub k: f64,
    /// Misalignment psi of the bottom ruling, radians.
    pub phase_offset: f64,
}

impl Grating {
    /// Moire period on the target per metre of height, small-angle model: k L / d.
    pub fn period_per_height(&self, separation: f64) -> f64 {
        self.k * self.wavelength / separation
    }
    /// Apparent moire period in the image, pixels, for focal length `f` (eq. 2.14).
    pub fn apparent_period_px(&self, focal: f64, separation: f64) -> f64 {
        focal * self.period_per_height(separation)
    }
    /// Centre of the band across the axis.
    pub fn band_centre(&self) -> f64 {
        0.5 * (self.band[0] + self.band[1])
    }
    /// A target point from (along, across) strip coordinates.
    pub fn point(&self, along: f64, across: f64) -> Vector2<f64> {
        self.axis.join(along, across)
    }
    /// (along, across) strip coordinates of a target point.
    pub fn strip_coords(&self, p: Vector2<f64>) -> (f64, f64) {
        self.axis.split(p)
    }
}

/// The printed-layer stack: top print, acrylic, air gap, acrylic, bottom print.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stack {
    /// d: top printed layer down to the bottom one.
    pub separation: f64,
    /// t: each acrylic sheet (under the top print, over the bottom print).
    pub acrylic_thickness: f64,
    /// n: refractive index of the acrylic.
    pub acrylic_index: f64,
    pub backlight_rgb: [f64; 3],
}

impl Stack {
    /// Exact horizontal displacement between the top and bottom layers of a ray that
    /// meets the top layer at `tan_a` from the vertical: D = 2t tan(b) + (d - 2t) tan(a),
    /// sin(b) = sin(a) / n.
    pub fn displacement(&self, tan_a: f64) -> f64 {
        let (d, t, n) = (self.separation, self.acrylic_thickness, self.acrylic_index);
        let sin_a = tan_a / (1.0 + tan_a * tan_a).sqrt();
        let sin_b = sin_a / n;
        let tan_b = sin_b / (1.0 - sin_b * sin_b).sqrt();
        2.0 * t * tan_b + (d - 2.0 * t) * tan_a
    }

    /// D / tan(a): displacement per unit tangent, tends to d / k at normal incidence.
    /// Smooth and even in tan(a), so the moire phase is smooth in the camera position.
    pub fn displacement_ratio(&self, tan_a: f64) -> f64 {
        let (d, t, n) = (self.separation, self.acrylic_thickness, self.acrylic_index);
        let q = tan_a * tan_a;
        // tan(b)/tan(a) = cos(a) / sqrt(n^2 - sin^2 a) = 1 / sqrt(n^2 (1 + q) - q)
        let ratio_b = 1.0 / (n * n * (1.0 + q) - q).sqrt();
        2.0 * t * ratio_b + (d - 2.0 * t)
    }

    /// Small-angle k of the thesis for this stack: d / (d - 2t + 2t/n).
    pub fn nominal_k(&self) -> f64 {
        let (d, t, n) = (self.separation, self.acrylic_thickness, self.acrylic_index);
        d / (d - 2.0 * t + 2.0 * t / n)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Lights {
    pub radius: f64,
    #[serde(rename = "A")]
    pub a: [f64; 2],
    #[serde(rename = "B")]
    pub b: [f64; 2],
    #[serde(rename = "C")]
    pub c: [f64; 2],
    #[serde(rename = "D")]
    pub d: [f64; 2],
    #[serde(rename = "E")]
    pub e: [f64; 2],
}

/// The opaque enclosure top around the lights, and its height above the floor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Body {
    pub min: [f64; 2],
    pub max: [f64; 2],
    pub height: f64,
}

/// A validated target. Deserialise with [`Target::from_toml_str`] or [`Target::load`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Target {
    pub name: String,
    pub lights: Lights,
    pub stack: Stack,
    #[serde(rename = "grating")]
    pub gratings: Vec<Grating>,
    pub body: Body,
}

#[derive(Debug, thiserror::Error)]
pub enum TargetError {
    #[error("cannot read target file {path}: {error}")]
    Io { path: String, error: std::io::Error },
    #[error("target file: {0}")]
    Parse(String),
    #[error("target file: `{key}` {problem}")]
    Bad { key: String, problem: String },
}

impl Target {
    /// The target the product ships with.
    pub fn default_thesis() -> Target {
        Target::from_toml_str(DEFAULT_TARGET_TOML).expect("the embedded target file is valid")
    }

    pub fn load(path: impl AsRef<Path>) -> Result<Target, TargetError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|error| TargetError::Io {
            path: path.display().to_string(),
            error,
        })?;
        Target::from_toml_str(&text)
    }

    pub fn from_toml_str(text: &str) -> Result<Target, TargetError> {
        let t: Target = toml::from_str(text).map_err(|e| TargetError::Parse(e.to_string()))?;
        t.validate()?;
        Ok(t)
    }

    /// Writes the target back as TOML (used by calibration).
    pub fn to_toml_string(&self) -> String {
        toml::to_string_pretty(self).expect("a target always serialises")
    }

    /// Light centre on the top layer (Z = 0).
    pub fn light(&self, id: LightId) -> Vector2<f64> {
        let l = &self.lights;
        let p = [l.a, l.b, l.c, l.d, l.e][id as usize];
        Vector2::new(p[0], p[1])
    }

    /// All five light centres in A..E order.
    pub fn light_positions(&self) -> [Vector2<f64>; 5] {
        LightId::ALL.map(|id| self.light(id))
    }

    /// The strip of the given axis and pitch, if the target has one.
    pub fn grating(&self, axis: Axis, pitch: Pitch) -> Option<&Grating> {
        let mut of_axis: Vec<&Grating> = self.gratings.iter().filter(|g| g.axis == axis).collect();
        of_axis.sort_by(|a, b| a.wavelength.total_cmp(&b.wavelength));
        match pitch {
            Pitch::Fine => of_axis.first().copied(),
            Pitch::Coarse => of_axis.last().copied().filter(|_| of_axis.len() > 1),
        }
    }

    fn validate(&self) -> Result<(), TargetError> {
        let bad = |key: &str, problem: &str| TargetError::Bad {
            key: key.to_string(),
            problem: problem.to_string(),
        };
        let pos = |v: f64| v.is_finite() && v > 0.0;
        let l = &self.lights;
        if !pos(l.radius) || l.radius > 0.1 {
            return Err(bad("lights.radius", "must be between 0 and 0.1 m"));
        }
        for (name, p) in [("A", l.a), ("B", l.b), ("C", l.c), ("D", l.d), ("E", l.e)] {
            if p.iter().any(|v| !v.is_finite() || v.abs() > 10.0) {
                return Err(bad(
                    &format!("lights.{name}"),
                    "must be finite and within 10 m",
                ));
            }
        }
        let pts = self.light_positions();
        for i in 0..5 {
            for j in i + 1..5 {
                if (pts[i] - pts[j]).norm() < 4.0 * l.radius {
                    return Err(bad("lights", "two lights overlap"));
                }
            }
        }
        let s = &self.stack;
        if !pos(s.separation) || s.separation > 1.0 {
            return Err(bad("stack.separation", "must be between 0 and 1 m"));
        }
        if !(s.acrylic_thickness.is_finite()
            && s.acrylic_thickness >= 0.0
            && 2.0 * s.acrylic_thickness <= s.separation)
        {
            return Err(bad(
                "stack.acrylic_thickness",
                "must be >= 0 and at most half the separation",
            ));
        }
        if !(s.acrylic_index.is_finite() && (1.0..=3.0).contains(&s.acrylic_index)) {
            return Err(bad("stack.acrylic_index", "must be between 1 and 3"));
        }
        if self.gratings.is_empty() {
            return Err(bad(
                "grating",
                "the target needs at least one grating strip",
            ));
        }
        for g in &self.gratings {
            let key = |k: &str| format!("grating `{}`.{k}", g.name);
            if !pos(g.wavelength) || g.wavelength > 1.0 {
                return Err(bad(&key("wavelength"), "must be between 0 and 1 m"));
            }
            if !(g.start.is_finite() && g.end.is_finite() && g.end > g.start) {
                return Err(bad(&key("end"), "must be finite and greater than start"));
            }
            if !(g.band[0].is_finite() && g.band[1].is_finite() && g.band[1] > g.band[0]) {
                return Err(bad(&key("band"), "must be [low, high] with high > low"));
            }
            if !(g.k.is_finite() && (0.5..=3.0).contains(&g.k)) {
                return Err(bad(&key("k"), "must be between 0.5 and 3"));
            }
            if !g.phase_offset.is_finite() {
                return Err(bad(&key("phase_offset"), "must be finite"));
            }
        }
        for axis in [Axis::X, Axis::Y] {
            if self.grating(axis, Pitch::Fine).is_none() {
                return Err(bad(
                    "grating",
                    "needs at least one strip along each of x and y",
                ));
            }
        }
        let b = &self.body;
        if b.min.iter().chain(&b.max).any(|v| !v.is_finite())
            || b.max[0] <= b.min[0]
            || b.max[1] <= b.min[1]
        {
            return Err(bad("body", "min and max must be finite with max > min"));
        }
        if !(b.height.is_finite() && b.height >= 0.0) {
            return Err(bad("body.height", "must be finite and >= 0"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_target_loads() {
        let t = Target::default_thesis();
        assert_eq!(t.gratings.len(), 4);
        assert_eq!(t.grating(Axis::X, Pitch::Fine).unwrap().name, "x-fine");
        assert_eq!(t.grating(Axis::Y, Pitch::Coarse).unwrap().name, "y-coarse");
        assert!((t.light(LightId::D) - Vector2::new(0.215, 0.2794)).norm() < 1e-12);
        // The file's nominal k is the stack's small-angle k.
        assert!((t.stack.nominal_k() - 1.0712).abs() < 1e-3);
    }

    #[test]
    fn displacement_forms_agree() {
        let s = Target::default_thesis().stack;
        for &ta in &[1e-4, 0.1, 0.5, 1.0] {
            assert!((s.displacement(ta) - ta * s.displacement_ratio(ta)).abs() < 1e-12);
        }
        // normal incidence: D / tan a = d / k
        assert!((s.displacement_ratio(0.0) - s.separation / s.nominal_k()).abs() < 1e-12);
    }

    #[test]
    fn bad_targets_name_the_key() {
        let text = DEFAULT_TARGET_TOML.replace("wavelength = 0.001111", "wavelength = -1.0");
        let err = Target::from_toml_str(&text).unwrap_err().to_string();
        assert!(err.contains("wavelength"), "{err}");
        let text = DEFAULT_TARGET_TOML.replace("radius = 0.004", "radius = 0.004\ncolour = 3");
        let err = Target::from_toml_str(&text).unwrap_err().to_string();
        assert!(err.contains("colour"), "{err}");
        assert!(Target::from_toml_str("name = 3").is_err());
    }
}
