//! Compressed images of a recording (`foxglove.CompressedImage`): a JPEG (MJPG
//! camera frames, decoded by the camera path's own [`MjpgDecoder`], so a replay sees
//! exactly what the live camera would have handed the estimator) or a PNG.
//!
//! The size is read from the picture's own header (JPEG SOF, PNG IHDR) when the
//! message is read, so that a publisher can size its frame before decoding into it;
//! both readers are bounded scans that refuse a truncated or foreign header.

use crate::camera::convert::MjpgDecoder;

/// The compression of a compressed image, from its `format` string.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    Jpeg,
    Png,
}

impl Compression {
    /// Foxglove writes `jpeg` or `png`; ROS drivers write e.g. `rgb8; jpeg compressed
    /// bgr8`. Anything else (webp, avif, h264) is refused by name.
    pub fn of_format(format: &str) -> Result<Compression, String> {
        let f = format.to_ascii_lowercase();
        if f.contains("jpeg") || f.contains("jpg") {
            Ok(Compression::Jpeg)
        } else if f.contains("png") {
            Ok(Compression::Png)
        } else {
            Err(format!(
                "unsupported compressed image format `{format}` (jpeg, png)"
            ))
        }
    }

    /// The `encoding` an [`super::McapImage`] carries for it.
    pub fn encoding(self) -> &'static str {
        match self {
            Compression::Jpeg => "jpeg",
            Compression::Png => "png",
        }
    }

    pub fn of_encoding(encoding: &str) -> Option<Compression> {
        match encoding {
            "jpeg" => Some(Compression::Jpeg),
            "png" => Some(Compression::Png),
            _ => None,
        }
    }

    /// Width and height from the picture's header.
    pub fn dimensions(self, data: &[u8]) -> Result<(u32, u32), String> {
        match self {
            Compression::Jpeg => jpeg_dimensions(data),
            Compression::Png => png_dimensions(data),
        }
    }

    /// Decodes into packed RGB8 in `out` (exactly `width * height * 3` bytes).
    pub fn decode_into(
        self,
        data: &[u8],
        width: u32,
        height: u32,
        out: &mut [u8],
    ) -> Result<(), String> {
        let need = width as usize * height as usize * 3;
        if out.len() != need {
            return Err(format!(
                "destination holds {} bytes, a {width}x{height} RGB8 frame needs {need}",
                out.len()
            ));
        }
        match self {
            Compression::Jpeg => MjpgDecoder::default()
                .decode_into(data, width, height, out)
                .map_err(|e| e.to_string()),
            Compression::Png => {
                let frame = estimator::records::decode_png(data, "compressed image")
                    .map_err(|e| e.to_string())?;
                if (frame.width, frame.height) != (width as usize, height as usize) {
                    return Err(format!(
                        "PNG decodes to {}x{}, its header said {width}x{height}",
                        frame.width, frame.height
                    ));
                }
                out.copy_from_slice(&frame.data);
                Ok(())
            }
        }
    }
}

/// Width and height of a JPEG from its first start-of-frame marker.
pub fn jpeg_dimensions(data: &[u8]) -> Result<(u32, u32), String> {
    if data.len() < 4 || data[0] != 0xFF || data[1] != 0xD8 {
        return Err("not a JPEG (no start-of-image marker)".into());
    }
    let mut i = 2;
    while i + 4 <= data.len() {
        if data[i] != 0xFF {
            return Err(format!("JPEG header damaged at byte {i}"));
        }
        let marker = data[i + 1];
        if marker == 0xFF {
            i += 1; // fill byte
            continue;
        }
        let len = u16::from_be_bytes([data[i + 2], data[i + 3]]) as usize;
        // SOF0..SOF15 but DHT (C4), JPG (C8) and DAC (CC).
        let sof = (0xC0..=0xCF).contains(&marker) && ![0xC4, 0xC8, 0xCC].contains(&marker);
        if sof {
            let seg = data
                .get(i + 4..i + 9)
                .ok_or("JPEG frame header truncated")?;
            let height = u16::from_be_bytes([seg[1], seg[2]]) as u32;
            let width = u16::from_be_bytes([seg[3], seg[4]]) as u32;
            if width == 0 || height == 0 {
                return Err(format!("JPEG frame of {width}x{height}"));
            }
            return Ok((width, height));
        }
        if marker == 0xDA || marker == 0xD9 || len < 2 {
            break;
        }
        i += 2 + len;
    }
    Err("JPEG without a frame header".into())
}

/// Width and height of a PNG from its IHDR chunk.
pub fn png_dimensions(data: &[u8]) -> Result<(u32, u32), String> {
    const SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];
    if data.len() < 24 || data[..8] != SIGNATURE || &data[12..16] != b"IHDR" {
        return Err("not a PNG (no signature and IHDR)".into());
    }
    let width = u32::from_be_bytes([data[16], data[17], data[18], data[19]]);
    let height = u32::from_be_bytes([data[20], data[21], data[22], data[23]]);
    if width == 0 || height == 0 || width > 16384 || height > 16384 {
        return Err(format!("PNG of {width}x{height}"));
    }
    Ok((width, height))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formats_by_name() {
        assert_eq!(Compression::of_format("jpeg"), Ok(Compression::Jpeg));
        assert_eq!(
            Compression::of_format("rgb8; jpeg compressed bgr8"),
            Ok(Compression::Jpeg)
        );
        assert_eq!(Compression::of_format("PNG"), Ok(Compression::Png));
        assert!(Compression::of_format("webp").unwrap_err().contains("webp"));
    }

    #[test]
    fn headers_that_lie_or_stop_short_are_refused() {
        assert!(jpeg_dimensions(&[]).is_err());
        assert!(jpeg_dimensions(&[0xFF, 0xD8, 0xFF, 0xC0, 0x00]).is_err());
        assert!(jpeg_dimensions(&[0xFF, 0xD8, 0xFF, 0xC0, 0x00, 0x11, 8, 0, 0, 0, 0]).is_err());
        assert!(jpeg_dimensions(&[0xFF, 0xD8, 0x12, 0x34, 0x56, 0x78]).is_err());
        assert_eq!(
            jpeg_dimensions(&[0xFF, 0xD8, 0xFF, 0xC0, 0x00, 0x11, 8, 0x01, 0xE0, 0x02, 0x80]),
            Ok((640, 480))
        );
        assert!(png_dimensions(b"\x89PNG\r\n\x1a\n").is_err());
    }
}
