//! The light stage's centroids against the true light centres (the target's lights
//! projected with the true pose) over a recorded set: RMS, max and the mean offset.
//!
//! `cargo run -p estimator --release --example light_centroids -- DIR`
//!
//! Why: a pose's altitude and yaw come from the lights; after JPEG (chroma at half
//! resolution, quantised in 16 px blocks) their centroids are the first thing to check.

use estimator::records::{list_frames, read_png, read_truth, FrameKind};
use estimator::{Camera, LightFinder, Target};
use nalgebra::Vector3;
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args().nth(1).ok_or("usage: DIR")?;
    let dir = Path::new(&dir);
    let (camera, target) = (Camera::default_eyecam(), Target::default_thesis());
    let truth = read_truth(&dir.join("truth.csv"))?;
    let world = target.light_positions();
    let mut finder = LightFinder::default();
    let (mut sq, mut n, mut max, mut mean) = (0.0, 0usize, 0f64, [0.0; 2]);
    let (mut lsq, mut ln, mut lmax) = (0.0, 0usize, 0f64);
    for (frame, path) in list_frames(dir)? {
        let Some(t) = truth
            .iter()
            .find(|t| t.frame == frame && t.kind == FrameKind::Good)
        else {
            continue;
        };
        let img = read_png(&path)?;
        let Ok(lights) = finder.find(&img.view()?, &camera, &target) else {
            println!("frame {frame}: no lights");
            continue;
        };
        for (k, w) in world.iter().enumerate() {
            let p = t.pose.target_to_camera(&Vector3::new(w.x, w.y, 0.0));
            let Some(px) = camera.project(&p) else {
                continue;
            };
            let d = lights.pixels[k] - px;
            let view = img.view()?;
            let balance = estimator::light::balance::Balance::of_frame(&view);
            let gate = estimator::light::luma::RedGate {
                balance: &balance,
                min_redness: (0.03 * lights.contrast[k]) as i32,
            };
            if let Some(l) =
                estimator::light::luma::centroid(&view, lights.pixels[k], lights.areas[k], gate)
            {
                lsq += (l - px).norm_squared();
                lmax = lmax.max((l - px).norm());
                ln += 1;
            }
            sq += d.norm_squared();
            max = max.max(d.norm());
            mean[0] += d.x;
            mean[1] += d.y;
            n += 1;
        }
    }
    let n = n.max(1) as f64;
    let (mx, my) = (mean[0] / n, mean[1] / n);
    println!(
        "luma centroids: {ln}, rms {:.4} px, max {:.4} px",
        (lsq / ln.max(1) as f64).sqrt(),
        lmax
    );
    println!("chroma siting learnt: {:.4} px", finder.siting().offset());
    println!(
        "{}: {} centroids, rms {:.4} px, max {:.4} px, mean ({mx:+.4}, {my:+.4}) px, rms about the mean {:.4} px",
        dir.display(),
        n,
        (sq / n).sqrt(),
        max,
        (sq / n - mx * mx - my * my).max(0.0).sqrt()
    );
    Ok(())
}
