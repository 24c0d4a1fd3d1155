//! Camera pixel formats to packed RGB8, written straight into the frame sample.
//!
//! A V4L2 camera hands out YUYV (4:2:2, two pixels in four bytes: Y0 U Y1 V) or MJPG
//! (one JPEG per frame). The estimator consumes RGB8, so the camera process converts
//! once, directly into the loaned shared-memory slice: no intermediate frame buffer,
//! no copy after the conversion. This module has no V4L2 dependency, so it builds and
//! is tested everywhere (no camera needed).
//!
//! YUYV uses the BT.601 matrix that V4L2 specifies for SDTV webcams
//! (V4L2_COLORSPACE_SMPTE170M), with limited (16..235) or full quantization as the
//! driver reports. MJPG is decoded by zune-jpeg; webcams often strip the Huffman
//! tables from each frame (AVI "MJPEG"), in which case the standard tables of JPEG
//! Annex K apply, as every MJPEG player does.

use std::mem::MaybeUninit;

/// Why a camera buffer could not be converted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConvertError {
    #[error("frame geometry {width}x{height} is not usable: {why}")]
    Geometry {
        width: u32,
        height: u32,
        why: &'static str,
    },
    #[error(
        "camera buffer holds {got} bytes, {width}x{height} YUYV with stride {stride} needs {need}"
    )]
    ShortInput {
        got: usize,
        need: usize,
        width: u32,
        height: u32,
        stride: usize,
    },
    #[error("output slice holds {got} bytes, {need} needed for the RGB frame")]
    ShortOutput { got: usize, need: usize },
    #[error("corrupt JPEG frame: {0}")]
    Jpeg(String),
    #[error("JPEG frame is {got_w}x{got_h}, the camera was configured for {want_w}x{want_h}")]
    JpegSize {
        got_w: usize,
        got_h: usize,
        want_w: u32,
        want_h: u32,
    },
}

/// The luma/chroma quantization of a YUV source.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum YuvRange {
    /// Y in 16..=235, Cb/Cr in 16..=240 (V4L2's default for YUYV).
    #[default]
    Limited,
    /// Y, Cb, Cr in 0..=255 (JPEG/JFIF style).
    Full,
}

/// BT.601 YCbCr -> RGB in 16.16 fixed point: (luma gain, Cr->R, Cb->G, Cr->G, Cb->B, Y offset).
fn coefficients(range: YuvRange) -> (i32, i32, i32, i32, i32, i32) {
    // Limited: 255/219 luma gain, chroma scaled by 255/224; full: unit gain.
    // Derived from Kr = 0.299, Kb = 0.114:  R = Y + 2(1-Kr) Cr,  B = Y + 2(1-Kb) Cb,
    // G = Y - 2Kb(1-Kb)/Kg Cb - 2Kr(1-Kr)/Kg Cr.
    let (gy, gc, off) = match range {
        YuvRange::Limited => (255.0 / 219.0, 255.0 / 224.0, 16),
        YuvRange::Full => (1.0, 1.0, 0),
    };
    let (kr, kb) = (0.299f64, 0.114f64);
    let kg = 1.0 - kr - kb;
    let fix = |v: f64| (v * 65536.0).round() as i32;
    (
        fix(gy),
        fix(gc * 2.0 * (1.0 - kr)),
        fix(gc * 2.0 * kb * (1.0 - kb) / kg),
        fix(gc * 2.0 * kr * (1.0 - kr) / kg),
        fix(gc * 2.0 * (1.0 - kb)),
        off,
    )
}

#[inline(always)]
fn clamp_u8(v: i32) -> u8 {
    ((v + 32768) >> 16).clamp(0, 255) as u8
}

/// Bytes of a packed RGB8 frame, or why the geometry is unusable.
pub fn rgb_len(width: u32, height: u32) -> Result<usize, ConvertError> {
    let bad = |why| ConvertError::Geometry { width, height, why };
    if width == 0 || height == 0 {
        return Err(bad("zero size"));
    }
    (width as usize)
        .checked_mul(height as usize)
        .and_then(|n| n.checked_mul(3))
        .ok_or(bad("too large"))
}

/// Converts a YUYV frame (`stride` bytes per row, >= 2 * width) into packed RGB8 in
/// `out` (`width * height * 3` bytes; any excess is left untouched).
pub fn yuyv_to_rgb(
    src: &[u8],
    width: u32,
    height: u32,
    stride: usize,
    range: YuvRange,
    out: &mut [MaybeUninit<u8>],
) -> Result<(), ConvertError> {
    let need_out = rgb_len(width, height)?;
    if width & 1 != 0 {
        return Err(ConvertError::Geometry {
            width,
            height,
            why: "YUYV needs an even width (two pixels share their chroma)",
        });
    }
    let (w, h) = (width as usize, height as usize);
    let row_in = w * 2;
    let stride = if stride == 0 { row_in } else { stride };
    let need_in = stride
        .checked_mul(h - 1)
        .and_then(|n| n.checked_add(row_in))
        .filter(|_| stride >= row_in);
    match need_in {
        Some(need) if src.len() >= need => {}
        _ => {
            return Err(ConvertError::ShortInput {
                got: src.len(),
                need: need_in.unwrap_or(usize::MAX),
                width,
                height,
                stride,
            })
        }
    }
    if out.len() < need_out {
        return Err(ConvertError::ShortOutput {
            got: out.len(),
            need: need_out,
        });
    }
    let (gy, rv, gu, gv, bu, off) = coefficients(range);
    for (y, dst_row) in out[..need_out].chunks_exact_mut(w * 3).enumerate() {
        let src_row = &src[y * stride..y * stride + row_in];
        for (quad, px) in src_row.chunks_exact(4).zip(dst_row.chunks_exact_mut(6)) {
            let u = i32::from(quad[1]) - 128;
            let v = i32::from(quad[3]) - 128;
            let (r_c, g_c, b_c) = (rv * v, -gu * u - gv * v, bu * u);
            for (k, luma) in [quad[0], quad[2]].into_iter().enumerate() {
                let l = gy * (i32::from(luma) - off);
                px[3 * k].write(clamp_u8(l + r_c));
                px[3 * k + 1].write(clamp_u8(l + g_c));
                px[3 * k + 2].write(clamp_u8(l + b_c));
            }
        }
    }
    Ok(())
}

/// Decodes MJPG frames; keeps one scratch buffer for frames that need the standard
/// Huffman tables, so steady-state decoding allocates nothing.
#[derive(Debug, Default)]
pub struct MjpgDecoder {
    scratch: Vec<u8>,
}

impl MjpgDecoder {
    /// Decodes one MJPG frame into packed RGB8 in `out`, checking it is
    /// `width`x`height`. `out` is initialised memory: the decoder writes `&mut [u8]`.
    pub fn decode_into(
        &mut self,
        jpeg: &[u8],
        width: u32,
        height: u32,
        out: &mut [u8],
    ) -> Result<(), ConvertError> {
        use zune_jpeg::zune_core::bytestream::ZCursor;
        use zune_jpeg::zune_core::colorspace::ColorSpace;
        use zune_jpeg::zune_core::options::DecoderOptions;

        let need = rgb_len(width, height)?;
        if out.len() < need {
            return Err(ConvertError::ShortOutput {
                got: out.len(),
                need,
            });
        }
        let data = if needs_default_huffman_tables(jpeg) {
            mark_as_mjpeg(jpeg, &mut self.scratch);
            &self.scratch[..]
        } else {
            jpeg
        };
        let options = DecoderOptions::default().jpeg_set_out_colorspace(ColorSpace::RGB);
        let mut decoder = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(data), options);
        decoder
            .decode_headers()
            .map_err(|e| ConvertError::Jpeg(format!("{e:?}")))?;
        let (got_w, got_h) = decoder
            .dimensions()
            .ok_or_else(|| ConvertError::Jpeg("no frame header".into()))?;
        if got_w != width as usize || got_h != height as usize {
            return Err(ConvertError::JpegSize {
                got_w,
                got_h,
                want_w: width,
                want_h: height,
            });
        }
        decoder
            .decode_into(&mut out[..need])
            .map_err(|e| ConvertError::Jpeg(format!("{e:?}")))
    }
}

/// True when the JPEG's headers (before the first scan) hold no Huffman table (DHT):
/// the webcam MJPEG convention that relies on the standard tables.
pub fn needs_default_huffman_tables(jpeg: &[u8]) -> bool {
    if jpeg.len() < 4 || jpeg[0] != 0xFF || jpeg[1] != 0xD8 {
        return false; // not a JPEG: let the decoder name the problem
    }
    let mut i = 2;
    while i + 4 <= jpeg.len() {
        if jpeg[i] != 0xFF {
            return false;
        }
        let marker = jpeg[i + 1];
        match marker {
            0xC4 => return false,         // DHT
            0xDA => return true,          // SOS reached without a DHT
            0xFF => i += 1,               // fill byte
            0x01 | 0xD0..=0xD7 => i += 2, // markers without a length
            _ => {
                let len = usize::from(u16::from_be_bytes([jpeg[i + 2], jpeg[i + 3]]));
                i += 2 + len;
            }
        }
    }
    false
}

/// `jpeg` with an APP0 "AVI1" segment after SOI, into `out`: the marker of an AVI
/// MJPEG frame, which tells the decoder to supply the standard Huffman tables.
fn mark_as_mjpeg(jpeg: &[u8], out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&jpeg[..2]);
    out.extend_from_slice(&[0xFF, 0xE0, 0x00, 0x07, b'A', b'V', b'I', b'1', 0x00]);
    out.extend_from_slice(&jpeg[2..]);
}

#[cfg(test)]
#[path = "convert_tests.rs"]
mod tests;
