//! Camera controls (V4L2): what a user of this target wants is a short, fixed exposure
//! and a fixed gain, not the camera's auto-exposure hunting between frames (a step of
//! +-40 % between two frames, a long exposure that smears the fringes as the vehicle
//! moves). This module is the device-free part: control names as V4L2 drivers spell
//! them, `NAME=VALUE` requests checked against what the device offers, and the text
//! `camera --list` prints. The device side is in [`super::device`] (feature `v4l`).

use std::fmt::Write as _;
use std::str::FromStr;

/// One control as a device describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct ControlInfo {
    pub id: u32,
    /// The driver's name ("Exposure Time, Absolute").
    pub name: String,
    /// integer, boolean, menu, button, ...
    pub kind: String,
    pub minimum: i64,
    pub maximum: i64,
    pub step: u64,
    pub default: i64,
    /// The value now, when it could be read.
    pub current: Option<i64>,
    /// Menu entries (index, name) of a menu control.
    pub menu: Vec<(u32, String)>,
}

/// One pixel format with its frame sizes and each size's frame rates.
#[derive(Debug, Clone, PartialEq)]
pub struct FormatInfo {
    pub fourcc: String,
    pub description: String,
    /// (width, height, frame rates in frames per second).
    pub sizes: Vec<(u32, u32, Vec<f64>)>,
}

/// A control to set: `NAME=VALUE`, the name as [`key`] spells it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ControlSetting {
    pub name: String,
    pub value: i64,
}

impl FromStr for ControlSetting {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (name, value) = s
            .split_once('=')
            .ok_or_else(|| format!("`{s}`: a control is NAME=VALUE, e.g. gain=16"))?;
        let value = value
            .trim()
            .parse::<i64>()
            .map_err(|_| format!("`{s}`: the value must be an integer"))?;
        let name = key(name);
        if name.is_empty() {
            return Err(format!("`{s}`: no control name"));
        }
        Ok(ControlSetting { name, value })
    }
}

/// A driver's control name as a key: lower case, runs of anything but letters and
/// digits as one `_` ("Exposure Time, Absolute" -> `exposure_time_absolute`), the
/// spelling `v4l2-ctl --list-ctrls` shows.
pub fn key(name: &str) -> String {
    let mut out = String::new();
    for c in name.trim().chars() {
        if c.is_ascii_alphanumeric() {
            out.push(c.to_ascii_lowercase());
        } else if !out.ends_with('_') && !out.is_empty() {
            out.push('_');
        }
    }
    out.trim_end_matches('_').to_string()
}

/// Kernels spell the exposure controls two ways: the mode, and the time in 100 us.
const EXPOSURE_MODE: [&str; 2] = ["auto_exposure", "exposure_auto"];
const EXPOSURE_TIME: [&str; 2] = ["exposure_time_absolute", "exposure_absolute"];
/// `auto_exposure` menu entry for a fixed exposure (V4L2_EXPOSURE_MANUAL).
const EXPOSURE_MANUAL: i64 = 1;

/// The requests for a fixed exposure of `exposure_us` (auto-exposure off, then the
/// time, in the 100 us unit of V4L2) and a fixed `gain`, in the device's own names.
pub fn fixed_exposure(
    exposure_us: Option<f64>,
    gain: Option<i64>,
    controls: &[ControlInfo],
) -> Result<Vec<ControlSetting>, String> {
    let find = |names: &[&str]| {
        controls
            .iter()
            .map(|c| key(&c.name))
            .find(|k| names.contains(&k.as_str()))
    };
    let mut out = Vec::new();
    if let Some(us) = exposure_us {
        if !(us.is_finite() && us > 0.0) {
            return Err(format!("exposure must be a positive time in us, got {us}"));
        }
        let time = find(&EXPOSURE_TIME)
            .ok_or_else(|| "the camera has no exposure-time control".to_string())?;
        if let Some(mode) = find(&EXPOSURE_MODE) {
            out.push(ControlSetting {
                name: mode,
                value: EXPOSURE_MANUAL,
            });
        }
        out.push(ControlSetting {
            name: time,
            value: (us / 100.0).round().max(1.0) as i64,
        });
    }
    if let Some(g) = gain {
        let name = find(&["gain"]).ok_or_else(|| "the camera has no gain control".to_string())?;
        out.push(ControlSetting { name, value: g });
    }
    Ok(out)
}

/// Each request matched to the device's control (by [`key`]) and checked against its
/// range and step: (control id, value), or an error naming the request and what the
/// device has.
pub fn resolve(
    requests: &[ControlSetting],
    controls: &[ControlInfo],
) -> Result<Vec<(u32, i64)>, String> {
    requests
        .iter()
        .map(|r| {
            let Some(c) = controls.iter().find(|c| key(&c.name) == r.name) else {
                let names: Vec<String> = controls.iter().map(|c| key(&c.name)).collect();
                return Err(format!(
                    "the camera has no control `{}` (it has: {})",
                    r.name,
                    names.join(", ")
                ));
            };
            if r.value < c.minimum || r.value > c.maximum {
                return Err(format!(
                    "{} = {}: outside the camera's {}..={}",
                    r.name, r.value, c.minimum, c.maximum
                ));
            }
            let step = c.step.max(1) as i64;
            if (r.value - c.minimum) % step != 0 {
                return Err(format!(
                    "{} = {}: not on the camera's step of {step} from {}",
                    r.name, r.value, c.minimum
                ));
            }
            Ok((c.id, r.value))
        })
        .collect()
}

/// What `camera --list` prints: formats with their sizes and rates, then controls
/// with range, default, current value and menu entries.
pub fn listing(device: &str, formats: &[FormatInfo], controls: &[ControlInfo]) -> String {
    let mut out = format!("{device}\nformats:\n");
    if formats.is_empty() {
        out += "  (none listed)\n";
    }
    for f in formats {
        let _ = writeln!(out, "  {} ({})", f.fourcc, f.description);
        for (w, h, rates) in &f.sizes {
            let rates: Vec<String> = rates
                .iter()
                .map(|r| {
                    format!("{r:.3}")
                        .trim_end_matches('0')
                        .trim_end_matches('.')
                        .to_string()
                })
                .collect();
            let _ = writeln!(
                out,
                "    {w}x{h} @ {} fps",
                if rates.is_empty() {
                    "?".into()
                } else {
                    rates.join(", ")
                }
            );
        }
    }
    out += "controls (set with --control NAME=VALUE):\n";
    if controls.is_empty() {
        out += "  (none listed)\n";
    }
    for c in controls {
        let now = c.current.map_or("?".to_string(), |v| v.to_string());
        let _ = writeln!(
            out,
            "  {:<28} {:<8} {}..={} step {} default {} now {now}",
            key(&c.name),
            c.kind,
            c.minimum,
            c.maximum,
            c.step,
            c.default
        );
        for (i, name) in &c.menu {
            let _ = writeln!(out, "      {i}: {name}");
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn uvc() -> Vec<ControlInfo> {
        let c = |id, name: &str, kind: &str, min, max, step, default| ControlInfo {
            id,
            name: name.into(),
            kind: kind.into(),
            minimum: min,
            maximum: max,
            step,
            default,
            current: Some(default),
            menu: Vec::new(),
        };
        vec![
            c(1, "Auto Exposure", "menu", 0, 3, 1, 3),
            c(2, "Exposure Time, Absolute", "integer", 3, 2047, 1, 250),
            c(3, "Gain", "integer", 0, 255, 1, 0),
            c(
                4,
                "White Balance Temperature",
                "integer",
                2800,
                6500,
                10,
                4000,
            ),
        ]
    }

    #[test]
    fn names_and_requests_parse() {
        assert_eq!(key("Exposure Time, Absolute"), "exposure_time_absolute");
        assert_eq!(key("  Gain "), "gain");
        assert_eq!(
            "Gain=16".parse::<ControlSetting>(),
            Ok(ControlSetting {
                name: "gain".into(),
                value: 16
            })
        );
        assert!("gain"
            .parse::<ControlSetting>()
            .unwrap_err()
            .contains("NAME=VALUE"));
        assert!("gain=high"
            .parse::<ControlSetting>()
            .unwrap_err()
            .contains("integer"));
        assert!("=3".parse::<ControlSetting>().is_err());
    }

    #[test]
    fn a_fixed_exposure_turns_auto_off_in_the_devices_own_names() {
        let req = fixed_exposure(Some(4000.0), Some(8), &uvc()).unwrap();
        let ids = resolve(&req, &uvc()).unwrap();
        assert_eq!(ids, vec![(1, 1), (2, 40), (3, 8)]);
        assert!(fixed_exposure(Some(-1.0), None, &uvc()).is_err());
        assert!(fixed_exposure(None, Some(1), &uvc()[..2])
            .unwrap_err()
            .contains("gain"));
    }

    #[test]
    fn requests_outside_range_or_step_or_unknown_are_refused_by_name() {
        let r = |s: &str| resolve(&[s.parse().unwrap()], &uvc());
        assert!(r("gain=300").unwrap_err().contains("0..=255"));
        assert!(r("white_balance_temperature=4005")
            .unwrap_err()
            .contains("step"));
        let e = r("zoom=2").unwrap_err();
        assert!(
            e.contains("zoom") && e.contains("exposure_time_absolute"),
            "{e}"
        );
    }

    #[test]
    fn the_listing_shows_formats_rates_and_controls() {
        let formats = vec![FormatInfo {
            fourcc: "MJPG".into(),
            description: "Motion-JPEG".into(),
            sizes: vec![(640, 480, vec![30.0, 15.0]), (1280, 720, vec![])],
        }];
        let text = listing("/dev/video0", &formats, &uvc());
        assert!(text.contains("MJPG (Motion-JPEG)"));
        assert!(text.contains("640x480 @ 30, 15 fps"));
        assert!(text.contains("1280x720 @ ? fps"));
        assert!(text.contains("exposure_time_absolute"));
        assert!(listing("/dev/video9", &[], &[]).contains("(none listed)"));
    }
}
