//! The V4L2 camera as a frame source: settings, pixel conversions, frame publishing.
//!
//! Split so that everything but the device itself builds and is tested without a
//! camera and without libclang: [`convert`] (YUYV/MJPG -> RGB8), [`publish`] (a
//! camera buffer -> a frame sample, converted in place) and [`controls`] (exposure,
//! gain and the `--list` text) are always compiled; only `device` (opening, format
//! negotiation, the mmap stream) and `device_controls` need the `v4l` feature.

pub mod controls;
pub mod convert;
#[cfg(feature = "v4l")]
pub mod device;
#[cfg(feature = "v4l")]
pub mod device_controls;
pub mod publish;

use shm_config::config::SourceConfig;
use std::path::PathBuf;
use std::str::FromStr;

/// What the camera sends over USB/CSI (converted to RGB8 before publishing).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraFormat {
    /// YUYV 4:2:2, uncompressed: no decode cost, but USB 2 limits it to ~640x480@30.
    Yuyv,
    /// Motion JPEG: one JPEG per frame, high resolutions at full rate, decode cost.
    Mjpg,
}

impl CameraFormat {
    /// The V4L2 fourcc.
    pub fn fourcc(self) -> [u8; 4] {
        match self {
            CameraFormat::Yuyv => *b"YUYV",
            CameraFormat::Mjpg => *b"MJPG",
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            CameraFormat::Yuyv => "yuyv",
            CameraFormat::Mjpg => "mjpg",
        }
    }
}

impl FromStr for CameraFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "yuyv" | "yuy2" => Ok(CameraFormat::Yuyv),
            "mjpg" | "mjpeg" => Ok(CameraFormat::Mjpg),
            _ => Err(format!(
                "unknown camera pixel format `{s}` (expected yuyv or mjpg)"
            )),
        }
    }
}

/// Everything needed to open and run the camera.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraSettings {
    pub device: PathBuf,
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    pub format: CameraFormat,
    /// V4L2 mmap buffers: enough to ride out one slow conversion, few enough to stay
    /// fresh (a deep queue only adds latency).
    pub buffers: u32,
}

/// What `camera --list` prints for the device at `path` (formats, sizes, rates and
/// controls), or why it cannot.
pub fn list_device(path: &std::path::Path) -> Result<String, String> {
    #[cfg(feature = "v4l")]
    {
        device_controls::list_text(path).map_err(|e| format!("{}: {e}", path.display()))
    }
    #[cfg(not(feature = "v4l"))]
    {
        Err(format!(
            "this build has no V4L2 support, so {} cannot be listed: rebuild with \
             `cargo build -p capture --features v4l` (needs libclang-dev)",
            path.display()
        ))
    }
}

/// The camera's command-line flags: each one given overrides the config.
#[derive(Debug, Clone, Default, PartialEq, clap::Args)]
pub struct SettingsFlags {
    /// The V4L2 device (default /dev/video0).
    #[arg(long)]
    pub device: Option<PathBuf>,
    #[arg(long)]
    pub width: Option<u32>,
    #[arg(long)]
    pub height: Option<u32>,
    #[arg(long)]
    pub fps: Option<f64>,
    /// Pixel format asked of the camera: yuyv or mjpg.
    #[arg(long)]
    pub format: Option<CameraFormat>,
    /// Driver buffers (2..=32).
    #[arg(long, default_value_t = 4)]
    pub buffers: u32,
}

impl CameraSettings {
    /// The config's v4l source (or 640x480 YUYV at 30 fps on /dev/video0 for another
    /// kind), each field given in `flags` overriding it; validated.
    pub fn from_source_and_flags(
        source: &SourceConfig,
        flags: &SettingsFlags,
    ) -> Result<CameraSettings, String> {
        let base = match CameraSettings::from_source(source) {
            Some(s) => s?,
            None => CameraSettings {
                device: "/dev/video0".into(),
                width: 640,
                height: 480,
                fps: 30.0,
                format: CameraFormat::Yuyv,
                buffers: 4,
            },
        };
        let s = CameraSettings {
            device: flags.device.clone().unwrap_or(base.device),
            width: flags.width.unwrap_or(base.width),
            height: flags.height.unwrap_or(base.height),
            fps: flags.fps.unwrap_or(base.fps),
            format: flags.format.unwrap_or(base.format),
            buffers: flags.buffers,
        };
        s.validate()?;
        Ok(s)
    }

    /// The settings of a `kind = "v4l"` source config; `None` for another source kind.
    pub fn from_source(source: &SourceConfig) -> Option<Result<Self, String>> {
        match source {
            SourceConfig::V4l {
                device,
                width,
                height,
                fps,
                pixel_format,
            } => Some(pixel_format.parse().map(|format| CameraSettings {
                device: device.clone(),
                width: *width,
                height: *height,
                fps: *fps,
                format,
                buffers: 4,
            })),
            _ => None,
        }
    }

    /// Checks the values a device would refuse anyway, with a clear message.
    pub fn validate(&self) -> Result<(), String> {
        if self.width == 0 || self.height == 0 || self.width > 16384 || self.height > 16384 {
            return Err(format!(
                "frame size {}x{} is out of range",
                self.width, self.height
            ));
        }
        if self.format == CameraFormat::Yuyv && self.width & 1 != 0 {
            return Err(format!("YUYV needs an even width, got {}", self.width));
        }
        if !(self.fps.is_finite() && self.fps > 0.0 && self.fps <= 1000.0) {
            return Err(format!("fps must be in (0, 1000], got {}", self.fps));
        }
        if !(2..=32).contains(&self.buffers) {
            return Err(format!("buffers must be 2..=32, got {}", self.buffers));
        }
        Ok(())
    }

    /// Bytes of one published RGB8 frame.
    pub fn rgb_bytes(&self) -> usize {
        self.width as usize * self.height as usize * 3
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formats_parse_and_settings_come_from_the_config() {
        assert_eq!("YUYV".parse::<CameraFormat>(), Ok(CameraFormat::Yuyv));
        assert_eq!("mjpeg".parse::<CameraFormat>(), Ok(CameraFormat::Mjpg));
        assert!("rgb8".parse::<CameraFormat>().is_err());
        assert_eq!(CameraFormat::Mjpg.fourcc(), *b"MJPG");

        let src = SourceConfig::V4l {
            device: "/dev/video2".into(),
            width: 1280,
            height: 720,
            fps: 30.0,
            pixel_format: "mjpg".into(),
        };
        let s = CameraSettings::from_source(&src).unwrap().unwrap();
        assert_eq!(
            (s.width, s.height, s.format),
            (1280, 720, CameraFormat::Mjpg)
        );
        assert!(s.validate().is_ok());
        assert_eq!(s.rgb_bytes(), 1280 * 720 * 3);
        let bad = CameraSettings {
            width: 641,
            format: CameraFormat::Yuyv,
            ..s.clone()
        };
        assert!(bad.validate().unwrap_err().contains("even width"));
        let bad = CameraSettings { fps: 0.0, ..s };
        assert!(bad.validate().is_err());
    }
}
