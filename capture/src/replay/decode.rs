//! PNG decoding straight into a destination buffer (a loaned shared-memory slice).
//!
//! Same transformations as `estimator::records::decode_png` (normalise to 8-bit
//! colour, drop alpha, grey to RGB), so a frame decoded here and one read by the
//! offline path are the same bytes. The header is read first, so the caller can loan
//! exactly `len()` bytes before the pixels are decoded into them.

use std::io::Cursor;

/// Largest frame accepted, pixels (keeps a corrupt header from asking for gigabytes).
const MAX_PIXELS: u64 = 64 * 1024 * 1024;

/// Why a PNG could not be decoded.
#[derive(Debug, thiserror::Error)]
#[error("{what}: not a readable PNG: {detail}")]
pub struct DecodeError {
    pub what: String,
    pub detail: String,
}

/// A PNG whose header was read: its size is known, its pixels are not decoded yet.
pub struct PendingPng<'a> {
    reader: png::Reader<Cursor<&'a [u8]>>,
    width: u32,
    height: u32,
    what: String,
}

impl<'a> PendingPng<'a> {
    /// Reads the header of `bytes`; `what` names the frame in errors.
    pub fn open(bytes: &'a [u8], what: &str) -> Result<Self, DecodeError> {
        let err = |detail: String| DecodeError {
            what: what.to_string(),
            detail,
        };
        let mut decoder = png::Decoder::new(Cursor::new(bytes));
        decoder.set_transformations(png::Transformations::normalize_to_color8());
        let reader = decoder.read_info().map_err(|e| err(e.to_string()))?;
        let (width, height) = reader.info().size();
        if width == 0 || height == 0 || width as u64 * height as u64 > MAX_PIXELS {
            return Err(err(format!("image size {width}x{height} is not supported")));
        }
        Ok(Self {
            reader,
            width,
            height,
            what: what.to_string(),
        })
    }

    pub fn width(&self) -> u32 {
        self.width
    }
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Bytes of the packed RGB8 result.
    pub fn len(&self) -> usize {
        self.width as usize * self.height as usize * 3
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Decodes into `out` (exactly [`Self::len`] bytes of packed RGB8). RGB PNGs are
    /// decoded in place; other colour types go through a scratch row buffer.
    pub fn decode_into(mut self, out: &mut [u8]) -> Result<(), DecodeError> {
        let err = |detail: String| DecodeError {
            what: self.what.clone(),
            detail,
        };
        if out.len() != self.len() {
            return Err(err(format!(
                "destination holds {} bytes, frame needs {}",
                out.len(),
                self.len()
            )));
        }
        let (color, depth) = self.reader.output_color_type();
        if depth != png::BitDepth::Eight {
            return Err(err(format!("unexpected bit depth {depth:?}")));
        }
        let channels = match color {
            png::ColorType::Rgb => 3,
            png::ColorType::Rgba => 4,
            png::ColorType::Grayscale => 1,
            png::ColorType::GrayscaleAlpha => 2,
            png::ColorType::Indexed => return Err(err("palette was not expanded".into())),
        };
        let size = self
            .reader
            .output_buffer_size()
            .ok_or_else(|| err("image too large".into()))?;
        if channels == 3 && size == out.len() {
            self.reader
                .next_frame(out)
                .map_err(|e| err(e.to_string()))?;
            return Ok(());
        }
        let mut buf = vec![0u8; size];
        let info = self
            .reader
            .next_frame(&mut buf)
            .map_err(|e| err(e.to_string()))?;
        let w = info.width as usize;
        let line = info.line_size;
        for (y, dst) in out.chunks_exact_mut(w * 3).enumerate() {
            let row = buf
                .get(y * line..y * line + w * channels)
                .ok_or_else(|| err("decoded buffer shorter than the image".into()))?;
            for (d, s) in dst.chunks_exact_mut(3).zip(row.chunks_exact(channels)) {
                if channels >= 3 {
                    d.copy_from_slice(&s[..3]);
                } else {
                    d.fill(s[0]);
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn encode(w: u32, h: u32, color: png::ColorType, data: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(color);
        enc.set_depth(png::BitDepth::Eight);
        enc.write_header().unwrap().write_image_data(data).unwrap();
        out
    }

    #[test]
    fn rgb_rgba_and_grey_decode_to_the_same_rgb() {
        let rgb: Vec<u8> = (0..4 * 3 * 3).map(|i| (i * 7) as u8).collect();
        let png = encode(4, 3, png::ColorType::Rgb, &rgb);
        let p = PendingPng::open(&png, "rgb").unwrap();
        let mut out = vec![0; p.len()];
        p.decode_into(&mut out).unwrap();
        assert_eq!(out, rgb);

        let rgba: Vec<u8> = rgb.chunks(3).flat_map(|c| [c[0], c[1], c[2], 9]).collect();
        let png = encode(4, 3, png::ColorType::Rgba, &rgba);
        let p = PendingPng::open(&png, "rgba").unwrap();
        let mut out = vec![0; p.len()];
        p.decode_into(&mut out).unwrap();
        assert_eq!(out, rgb);

        let grey = [5u8, 6, 7, 8];
        let png = encode(2, 2, png::ColorType::Grayscale, &grey);
        let p = PendingPng::open(&png, "grey").unwrap();
        let mut out = vec![0; p.len()];
        p.decode_into(&mut out).unwrap();
        assert_eq!(out, [5, 5, 5, 6, 6, 6, 7, 7, 7, 8, 8, 8]);
    }

    #[test]
    fn corrupt_input_is_an_error_not_a_panic() {
        assert!(PendingPng::open(b"not a png at all", "junk").is_err());
        let rgb = vec![1u8; 16 * 16 * 3];
        let png = encode(16, 16, png::ColorType::Rgb, &rgb);
        // Truncated body: header reads, pixels fail.
        let cut = &png[..png.len() - 30];
        if let Ok(p) = PendingPng::open(cut, "cut") {
            let mut out = vec![0; p.len()];
            assert!(p.decode_into(&mut out).is_err());
        }
        // Wrong destination size.
        let p = PendingPng::open(&png, "ok").unwrap();
        assert!(p.decode_into(&mut [0u8; 5]).is_err());
    }
}
