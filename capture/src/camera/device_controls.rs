//! The device side of [`super::controls`] (feature `v4l`): what a V4L2 camera offers
//! (formats, sizes, rates, controls with their values) and setting controls.

use super::controls::{fixed_exposure, listing, resolve, ControlInfo, ControlSetting, FormatInfo};
use super::device::{open, OpenCamera};
use super::CameraSettings;
use std::io;
use std::path::Path;
use v4l::control::{Control, MenuItem, Value};
use v4l::frameinterval::FrameIntervalEnum;
use v4l::prelude::*;
use v4l::video::Capture;

/// Frames per second of a frame interval (seconds as a fraction).
fn fps(num: u32, den: u32) -> Option<f64> {
    (num > 0).then(|| f64::from(den) / f64::from(num))
}

/// Formats with sizes and rates, and controls with their current values. The v4l
/// crate panics on a control type it does not know: that is caught here and the
/// controls are then reported as not listable, rather than the process dying.
pub fn describe(dev: &Device) -> io::Result<(Vec<FormatInfo>, Vec<ControlInfo>)> {
    let mut formats = Vec::new();
    for f in dev.enum_formats()? {
        let mut sizes = Vec::new();
        for fs in dev.enum_framesizes(f.fourcc).unwrap_or_default() {
            for d in fs.size.to_discrete() {
                let rates = dev
                    .enum_frameintervals(f.fourcc, d.width, d.height)
                    .unwrap_or_default()
                    .into_iter()
                    .filter_map(|i| match i.interval {
                        FrameIntervalEnum::Discrete(fr) => fps(fr.numerator, fr.denominator),
                        FrameIntervalEnum::Stepwise(s) => fps(s.min.numerator, s.min.denominator),
                    })
                    .collect();
                sizes.push((d.width, d.height, rates));
            }
        }
        formats.push(FormatInfo {
            fourcc: f.fourcc.to_string(),
            description: f.description.clone(),
            sizes,
        });
    }
    let described = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| dev.query_controls()));
    let controls = match described {
        Ok(list) => list?,
        Err(_) => {
            return Err(io::Error::other(
                "the device lists a control of a type the v4l crate does not know",
            ))
        }
    };
    let controls = controls
        .into_iter()
        .map(|c| {
            let current = match dev.control(c.id).map(|v| v.value) {
                Ok(Value::Integer(v)) => Some(v),
                Ok(Value::Boolean(b)) => Some(i64::from(b)),
                _ => None,
            };
            ControlInfo {
                id: c.id,
                name: c.name.clone(),
                kind: c.typ.to_string().to_lowercase(),
                minimum: c.minimum,
                maximum: c.maximum,
                step: c.step,
                default: c.default,
                current,
                menu: c
                    .items
                    .unwrap_or_default()
                    .into_iter()
                    .map(|(i, item)| {
                        let name = match item {
                            MenuItem::Name(n) => n,
                            MenuItem::Value(v) => v.to_string(),
                        };
                        (i, name)
                    })
                    .collect(),
            }
        })
        .collect();
    Ok((formats, controls))
}

/// What `camera --list` prints for the device at `path`.
pub fn list_text(path: &Path) -> io::Result<String> {
    let (formats, controls) = describe(&Device::with_path(path)?)?;
    Ok(listing(&path.display().to_string(), &formats, &controls))
}

/// Opens the camera and sets a fixed exposure and gain and any other controls asked
/// for; returns it with each control as the device reads it back.
pub fn open_with_controls(
    s: &CameraSettings,
    exposure_us: Option<f64>,
    gain: Option<i64>,
    extra: &[ControlSetting],
) -> anyhow::Result<(OpenCamera, ControlsSet)> {
    let cam = open(s)?;
    let (_, offered) = describe(cam.device())?;
    let mut asked = fixed_exposure(exposure_us, gain, &offered).map_err(anyhow::Error::msg)?;
    asked.extend(extra.iter().cloned());
    let set = apply(cam.device(), &asked)?;
    Ok((cam, set))
}

/// Each control set, as the device reads it back (a driver may round or ignore).
pub type ControlsSet = Vec<(String, Option<i64>)>;

/// Sets the requested controls, checked against the device's ranges first; returns
/// each as the device reads it back afterwards.
pub fn apply(dev: &Device, requests: &[ControlSetting]) -> io::Result<ControlsSet> {
    if requests.is_empty() {
        return Ok(Vec::new());
    }
    let (_, controls) = describe(dev)?;
    let resolved = resolve(requests, &controls).map_err(io::Error::other)?;
    for (id, value) in &resolved {
        dev.set_control(Control {
            id: *id,
            value: Value::Integer(*value),
        })?;
    }
    Ok(requests
        .iter()
        .zip(&resolved)
        .map(|(r, (id, _))| {
            let now = match dev.control(*id).map(|v| v.value) {
                Ok(Value::Integer(v)) => Some(v),
                _ => None,
            };
            (r.name.clone(), now)
        })
        .collect())
}
