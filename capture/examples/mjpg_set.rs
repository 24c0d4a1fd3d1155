//! A recorded set as a USB camera would have sent it: every frame through JPEG 4:2:0
//! at a quality (`jpeg-encoder`) and back through the camera path's MJPG decoder, with
//! the truth copied beside, so `estimator offline` and `estimator score` can be run on
//! what MJPG leaves of it.
//!
//! `cargo run -p capture --release --example mjpg_set -- IN_DIR OUT_DIR QUALITY`
//! (IN_DIR holds frames/*.png and truth.csv, as `synth record` writes them).

use anyhow::Context;
use capture::camera::convert::MjpgDecoder;
use estimator::records::{list_frames, read_png};
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [src, dst, quality] = &args[..] else {
        anyhow::bail!("usage: mjpg_set IN_DIR OUT_DIR QUALITY (1-100)");
    };
    let (src, dst) = (PathBuf::from(src), PathBuf::from(dst));
    let quality: u8 = quality.parse().context("QUALITY: a number from 1 to 100")?;
    std::fs::create_dir_all(dst.join("frames"))?;
    std::fs::copy(src.join("truth.csv"), dst.join("truth.csv")).context("truth.csv")?;
    let mut decoder = MjpgDecoder::default();
    let (mut bytes, mut frames) = (0usize, 0usize);
    for (_, path) in list_frames(&src.join("frames"))? {
        let frame = read_png(&path)?;
        let (w, h) = (frame.width as u16, frame.height as u16);
        let mut jpeg = Vec::new();
        let mut encoder = jpeg_encoder::Encoder::new(&mut jpeg, quality);
        encoder.set_sampling_factor(jpeg_encoder::SamplingFactor::F_2_2);
        encoder.encode(&frame.data, w, h, jpeg_encoder::ColorType::Rgb)?;
        let mut out = vec![0u8; frame.data.len()];
        decoder.decode_into(&jpeg, w.into(), h.into(), &mut out)?;
        let name = path.file_name().context("frame file name")?;
        capture::synth::write_png(&dst.join("frames").join(name), w.into(), h.into(), &out)?;
        (bytes, frames) = (bytes + jpeg.len(), frames + 1);
    }
    println!(
        "{frames} frames, {} bytes a JPEG on average",
        bytes / frames.max(1)
    );
    Ok(())
}
