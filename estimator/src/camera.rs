//! The camera: pinhole intrinsics plus plumb_bob (OpenCV k1 k2 p1 p2 k3) distortion.
//!
//! Loads both calibration formats users hold: the ROS `camera_info` YAML written by
//! `camera_calibration`, and OpenCV FileStorage YAML (`%YAML:1.0`, `!!opencv-matrix`).
//! The per-frame path never undistorts an image: it projects target points into the
//! distorted image, or undistorts the few pixel coordinates it measured.

use nalgebra::{Matrix2, Point2, Vector2, Vector3};
use std::path::Path;
use yaml_rust2::{Yaml, YamlLoader};

/// The calibration shipped with the product (the thesis's 640x480 eye camera).
pub const DEFAULT_CAMERA_YAML: &str = include_str!("../data/eyecam-640x480.yaml");

/// Plumb-bob lens distortion, OpenCV's order and meaning.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Distortion {
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
    pub k3: f64,
}

impl Distortion {
    /// Applies the distortion to a normalised (z = 1) image coordinate.
    pub fn apply(&self, n: Vector2<f64>) -> Vector2<f64> {
        let (x, y) = (n.x, n.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        Vector2::new(
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// Jacobian of [`Distortion::apply`] with respect to the normalised coordinate.
    pub fn jacobian(&self, n: Vector2<f64>) -> Matrix2<f64> {
        let (x, y) = (n.x, n.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        // d(radial)/d(r2)
        let dr = self.k1 + r2 * (2.0 * self.k2 + 3.0 * r2 * self.k3);
        let dxx = radial + x * dr * 2.0 * x + 2.0 * self.p1 * y + self.p2 * 6.0 * x;
        let dxy = x * dr * 2.0 * y + 2.0 * self.p1 * x + self.p2 * 2.0 * y;
        let dyx = y * dr * 2.0 * x + self.p1 * 2.0 * x + 2.0 * self.p2 * y;
        let dyy = radial + y * dr * 2.0 * y + self.p1 * 6.0 * y + 2.0 * self.p2 * x;
        Matrix2::new(dxx, dxy, dyx, dyy)
    }

    /// True when every coefficient is zero (a pure pinhole).
    pub fn is_zero(&self) -> bool {
        *self == Distortion::default()
    }
}

/// A calibrated camera. Construct it with [`Camera::new`] or a loader: both validate,
/// so a `Camera` in hand always has a positive size and finite, positive focal lengths.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    width: u32,
    height: u32,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    distortion: Distortion,
}

/// Why a camera file or camera description was refused.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    #[error("cannot read camera file {path}: {error}")]
    Io { path: String, error: std::io::Error },
    #[error("camera file is not valid YAML: {0}")]
    Yaml(String),
    #[error("camera file lacks `{0}`")]
    Missing(&'static str),
    #[error("camera file: `{key}` {problem}")]
    Bad { key: &'static str, problem: String },
}

impl Camera {
    /// Builds a camera, refusing absurd values with a message naming the field.
    pub fn new(
        width: u32,
        height: u32,
        focal: (f64, f64),
        principal_point: (f64, f64),
        distortion: Distortion,
    ) -> Result<Camera, CameraError> {
        let bad = |key, problem: &str| CameraError::Bad {
            key,
            problem: problem.to_string(),
        };
        if width == 0 || height == 0 || width > 16384 || height > 16384 {
            return Err(bad("image_width/image_height", "must be 1 to 16384 pixels"));
        }
        let (fx, fy) = focal;
        let (cx, cy) = principal_point;
        if !(fx.is_finite() && fy.is_finite() && fx > 1.0 && fy > 1.0 && fx < 1e6 && fy < 1e6) {
            return Err(bad(
                "camera_matrix",
                "focal lengths must be finite and 1 to 1e6 px",
            ));
        }
        if !(cx.is_finite() && cy.is_finite())
            || cx < 0.0
            || cy < 0.0
            || cx > width as f64
            || cy > height as f64
        {
            return Err(bad(
                "camera_matrix",
                "principal point must lie inside the image",
            ));
        }
        let d = distortion;
        let coeffs = [d.k1, d.k2, d.p1, d.p2, d.k3];
        if coeffs.iter().any(|c| !c.is_finite() || c.abs() > 100.0) {
            return Err(bad(
                "distortion_coefficients",
                "must be finite and below 100 in magnitude",
            ));
        }
        Ok(Camera {
            width,
            height,
            fx,
            fy,
            cx,
            cy,
            distortion,
        })
    }

    /// The camera the product ships with.
    pub fn default_eyecam() -> Camera {
        Camera::from_yaml_str(DEFAULT_CAMERA_YAML).expect("the embedded camera file is valid")
    }

    /// Loads a camera file in either supported YAML format.
    pub fn load(path: impl AsRef<Path>) -> Result<Camera, CameraError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|error| CameraError::Io {
            path: path.display().to_string(),
            error,
        })?;
        Camera::from_yaml_str(&text)
    }

    /// Parses ROS camera_info YAML or OpenCV FileStorage YAML.
    pub fn from_yaml_str(text: &str) -> Result<Camera, CameraError> {
        // OpenCV writes a YAML 1.0 directive and custom tags that YAML 1.2 parsers refuse.
        let cleaned: String = text
            .lines()
            .filter(|l| !l.trim_start().starts_with("%YAML"))
            .map(|l| l.replace("!!opencv-matrix", ""))
            .collect::<Vec<_>>()
            .join("\n");
        let docs =
            YamlLoader::load_from_str(&cleaned).map_err(|e| CameraError::Yaml(e.to_string()))?;
        let doc = docs
            .into_iter()
            .next()
            .ok_or(CameraError::Missing("a YAML document"))?;
        let width = uint(&doc, "image_width")?;
        let height = uint(&doc, "image_height")?;
        let k = matrix(&doc, "camera_matrix", 9)?;
        let d = match &doc["distortion_coefficients"] {
            Yaml::BadValue => vec![0.0; 5],
            _ => matrix(&doc, "distortion_coefficients", 0)?,
        };
        if let Some(model) = doc["distortion_model"].as_str() {
            if model != "plumb_bob" && model != "rational_polynomial" {
                return Err(CameraError::Bad {
                    key: "distortion_model",
                    problem: format!("`{model}` is not supported (use plumb_bob)"),
                });
            }
        }
        if d.len() < 4 {
            return Err(CameraError::Bad {
                key: "distortion_coefficients",
                problem: format!("needs 4 or 5 values (k1 k2 p1 p2 [k3]), got {}", d.len()),
            });
        }
        let distortion = Distortion {
            k1: d[0],
            k2: d[1],
            p1: d[2],
            p2: d[3],
            k3: d.get(4).copied().unwrap_or(0.0),
        };
        if k[1].abs() > 1e-9
            || k[3].abs() > 1e-9
            || k[6].abs() > 1e-9
            || k[7].abs() > 1e-9
            || (k[8] - 1.0).abs() > 1e-9
        {
            return Err(CameraError::Bad {
                key: "camera_matrix",
                problem: "must be [fx 0 cx; 0 fy cy; 0 0 1] (no skew)".into(),
            });
        }
        Camera::new(width, height, (k[0], k[4]), (k[2], k[5]), distortion)
    }

    pub fn width(&self) -> u32 {
        self.width
    }
    pub fn height(&self) -> u32 {
        self.height
    }
    pub fn focal(&self) -> (f64, f64) {
        (self.fx, self.fy)
    }
    pub fn principal_point(&self) -> (f64, f64) {
        (self.cx, self.cy)
    }
    pub fn distortion(&self) -> Distortion {
        self.distortion
    }

    /// The same lens, scaled to another image size (a sensor mode with the same field of view).
    pub fn scaled_to(&self, width: u32, height: u32) -> Result<Camera, CameraError> {
        let sx = width as f64 / self.width as f64;
        let sy = height as f64 / self.height as f64;
        Camera::new(
            width,
            height,
            (self.fx * sx, self.fy * sy),
            (self.cx * sx, self.cy * sy),
            self.distortion,
        )
    }

    /// A copy with other intrinsics (for calibration studies and tests).
    pub fn with_intrinsics(
        &self,
        focal: (f64, f64),
        principal_point: (f64, f64),
        distortion: Distortion,
    ) -> Result<Camera, CameraError> {
        Camera::new(self.width, self.height, focal, principal_point, distortion)
    }

    /// Normalised (z = 1, undistorted) coordinate to distorted pixel.
    pub fn normalized_to_pixel(&self, n: Vector2<f64>) -> Point2<f64> {
        let d = self.distortion.apply(n);
        Point2::new(self.fx * d.x + self.cx, self.fy * d.y + self.cy)
    }

    /// Projects a point in the camera frame (OpenCV axes) to a distorted pixel.
    /// `None` when the point is not in front of the camera.
    pub fn project(&self, p: &Vector3<f64>) -> Option<Point2<f64>> {
        if p.z <= 1e-9 || !p.z.is_finite() {
            return None;
        }
        Some(self.normalized_to_pixel(Vector2::new(p.x / p.z, p.y / p.z)))
    }

    /// Jacobian of the distorted pixel with respect to the normalised coordinate.
    pub fn pixel_jacobian(&self, n: Vector2<f64>) -> Matrix2<f64> {
        let j = self.distortion.jacobian(n);
        Matrix2::new(self.fx, 0.0, 0.0, self.fy) * j
    }

    /// Distorted pixel to normalised undistorted coordinate, by Gauss-Newton on the
    /// distortion model (converges in a few steps inside the field of view).
    pub fn pixel_to_normalized(&self, px: Point2<f64>) -> Vector2<f64> {
        let target = Vector2::new((px.x - self.cx) / self.fx, (px.y - self.cy) / self.fy);
        if self.distortion.is_zero() {
            return target;
        }
        let mut n = target;
        for _ in 0..20 {
            let err = self.distortion.apply(n) - target;
            if err.norm_squared() < 1e-24 {
                break;
            }
            let Some(inv) = self.distortion.jacobian(n).try_inverse() else {
                break;
            };
            let step = inv * err;
            n -= step;
            if !n.x.is_finite() || !n.y.is_finite() {
                return target;
            }
        }
        n
    }

    /// The viewing ray of a pixel in the camera frame, as (x, y, 1).
    pub fn pixel_ray(&self, px: Point2<f64>) -> Vector3<f64> {
        let n = self.pixel_to_normalized(px);
        Vector3::new(n.x, n.y, 1.0)
    }

    /// True when the pixel lies inside the image, with a margin in pixels.
    pub fn contains(&self, px: &Point2<f64>, margin: f64) -> bool {
        px.x >= margin
            && px.y >= margin
            && px.x <= self.width as f64 - 1.0 - margin
            && px.y <= self.height as f64 - 1.0 - margin
    }
}

fn uint(doc: &Yaml, key: &'static str) -> Result<u32, CameraError> {
    match &doc[key] {
        Yaml::Integer(v) if *v > 0 && *v <= u32::MAX as i64 => Ok(*v as u32),
        Yaml::BadValue => Err(CameraError::Missing(key)),
        other => Err(CameraError::Bad {
            key,
            problem: format!("must be a positive integer, got {other:?}"),
        }),
    }
}

/// Reads `key: { rows, cols, data: [...] }`; `expect` = 0 accepts any length.
fn matrix(doc: &Yaml, key: &'static str, expect: usize) -> Result<Vec<f64>, CameraError> {
    let node = &doc[key];
    if node.is_badvalue() {
        return Err(CameraError::Missing(key));
    }
    let data = node["data"].as_vec().ok_or(CameraError::Bad {
        key,
        problem: "has no `data` list".into(),
    })?;
    let values: Option<Vec<f64>> = data
        .iter()
        .map(|v| match v {
            Yaml::Real(_) => v.as_f64(),
            Yaml::Integer(i) => Some(*i as f64),
            _ => None,
        })
        .collect();
    let values = values.ok_or(CameraError::Bad {
        key,
        problem: "`data` must hold numbers only".into(),
    })?;
    if let (Some(r), Some(c)) = (node["rows"].as_i64(), node["cols"].as_i64()) {
        if r < 0 || c < 0 || (r * c) as usize != values.len() {
            return Err(CameraError::Bad {
                key,
                problem: format!(
                    "rows x cols = {r} x {c} does not match {} values",
                    values.len()
                ),
            });
        }
    }
    if expect != 0 && values.len() != expect {
        return Err(CameraError::Bad {
            key,
            problem: format!("needs {expect} values, got {}", values.len()),
        });
    }
    Ok(values)
}

#[cfg(test)]
mod tests {
    use super::*;

    const OPENCV: &str = "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 525., 0., 350., 0., 525., 240., 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.28, 0.09, 5.0e-4, -4.0e-4, 0. ]\n";

    #[test]
    fn both_formats_give_the_same_camera() {
        let ros = Camera::default_eyecam();
        let cv = Camera::from_yaml_str(OPENCV).unwrap();
        assert_eq!(ros, cv);
        assert_eq!(ros.focal(), (525.0, 525.0));
        assert_eq!(ros.principal_point(), (350.0, 240.0));
    }

    #[test]
    fn undistort_inverts_distort() {
        let cam = Camera::default_eyecam();
        for &(u, v) in &[(0.0, 0.0), (639.0, 479.0), (350.0, 240.0), (100.0, 400.0)] {
            let px = Point2::new(u, v);
            let n = cam.pixel_to_normalized(px);
            let back = cam.normalized_to_pixel(n);
            assert!((back - px).norm() < 1e-6, "{px} -> {back}");
        }
    }

    #[test]
    fn jacobian_matches_finite_difference() {
        let cam = Camera::default_eyecam();
        let n = Vector2::new(0.3, -0.2);
        let j = cam.pixel_jacobian(n);
        let h = 1e-6;
        for k in 0..2 {
            let mut dn = Vector2::zeros();
            dn[k] = h;
            let fd =
                (cam.normalized_to_pixel(n + dn) - cam.normalized_to_pixel(n - dn)) / (2.0 * h);
            assert!((fd - j.column(k)).norm() < 1e-5);
        }
    }

    #[test]
    fn bad_files_are_named_errors() {
        assert!(matches!(
            Camera::from_yaml_str("image_width: 640\n"),
            Err(CameraError::Missing("image_height"))
        ));
        let absurd = OPENCV.replace("525., 0., 350.", "-5., 0., 350.");
        assert!(matches!(
            Camera::from_yaml_str(&absurd),
            Err(CameraError::Bad {
                key: "camera_matrix",
                ..
            })
        ));
        assert!(Camera::from_yaml_str(": : :\n\t- [").is_err());
        assert!(Camera::load("/nonexistent/camera.yaml").is_err());
    }
}
