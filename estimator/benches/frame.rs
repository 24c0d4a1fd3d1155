//! One 640x480 RGB frame to a pose, on one core, for each method: the per-frame cost
//! of the estimator process. Uses a shared sample frame when present (a real target
//! with fringes), else a frame drawn here (lights only: the fringe methods then measure
//! their refusal path, and say so).
//!
//! Larger sensor modes (1280x960, 1920x1440) are measured for the default `moire`
//! method on the same frame replicated 2x and 3x, with the camera scaled to match, and
//! 1920x1080 (16:9) as the 1920x1440 frame cropped to the 1080 rows around the target,
//! its camera's principal point moved up by the rows cut away.
//!
//! With the samples present, `moire/terms-static-14` is a frame whose rulings' terms
//! reach the moire, so the solver demodulates its fine strips twice: the slowest path
//! of a good frame.
//!
//! Criterion prints the median; p99 comes from our own sample of per-call times.

use criterion::{criterion_group, criterion_main, Criterion};
use estimator::records::{read_png, read_truth};
use estimator::{Camera, Estimator, EstimatorOptions, Method, Pose, RgbFrame, Target};
use nalgebra::Vector3;
use std::hint::black_box;
use std::path::Path;
use std::time::{Duration, Instant};

/// A shared sample frame and its true pose, when the samples are present.
fn sample(set: &str, frame: u64) -> Option<(RgbFrame, Pose)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/samples")
        .join(set);
    let img = read_png(&dir.join(format!("frames/{frame:06}.png"))).ok()?;
    let truth = read_truth(&dir.join("truth.csv")).ok()?;
    Some((img, truth.iter().find(|t| t.frame == frame)?.pose))
}

/// A sample frame and its true pose, or a frame drawn from a known pose.
fn frame(camera: &Camera, target: &Target) -> (RgbFrame, Pose, &'static str) {
    if let Some((img, pose)) = sample("flight", 40) {
        return (img, pose, "sample flight/000040");
    }
    let pose = Pose::from_rpy(Vector3::new(0.1075, 0.1397, 0.55), 0.05, -0.03, 0.2);
    let (w, h) = (camera.width() as usize, camera.height() as usize);
    let mut img = RgbFrame::new(w, h);
    img.data
        .chunks_exact_mut(3)
        .for_each(|p| p.copy_from_slice(&[90, 92, 100]));
    let f = camera.focal().0;
    for c in target.light_positions() {
        let pc = pose.target_to_camera(&Vector3::new(c.x, c.y, 0.0));
        let Some(px) = camera.project(&pc) else {
            continue;
        };
        let r = f * target.lights.radius / pc.z;
        for y in (px.y - r - 1.0).max(0.0) as usize..((px.y + r + 2.0) as usize).min(h) {
            for x in (px.x - r - 1.0).max(0.0) as usize..((px.x + r + 2.0) as usize).min(w) {
                if (x as f64 - px.x).hypot(y as f64 - px.y) <= r {
                    img.data[3 * (y * w + x)..3 * (y * w + x) + 3].copy_from_slice(&[250, 70, 60]);
                }
            }
        }
    }
    (img, pose, "synthetic (lights only)")
}

/// The frame replicated `s` times in each direction, and the camera that sees it:
/// replication puts the original pixel centre u at s u + (s - 1) / 2.
fn upsampled(img: &RgbFrame, camera: &Camera, s: usize) -> (RgbFrame, Camera) {
    let mut out = RgbFrame::new(img.width * s, img.height * s);
    for y in 0..out.height {
        for x in 0..out.width {
            let i = 3 * ((y / s) * img.width + x / s);
            let o = 3 * (y * out.width + x);
            out.data[o..o + 3].copy_from_slice(&img.data[i..i + 3]);
        }
    }
    let scaled = camera
        .scaled_to(camera.width() * s as u32, camera.height() * s as u32)
        .expect("scaled camera");
    let shift = (s as f64 - 1.0) / 2.0;
    let (cu, cv) = scaled.principal_point();
    let scaled = scaled
        .with_intrinsics(
            scaled.focal(),
            (cu + shift, cv + shift),
            scaled.distortion(),
        )
        .expect("shifted camera");
    (out, scaled)
}

/// The rows `y0 .. y0 + rows` of a frame, and the camera that sees them (the same lens,
/// the principal point moved up by `y0`).
fn cropped(img: &RgbFrame, camera: &Camera, y0: usize, rows: usize) -> (RgbFrame, Camera) {
    let row = 3 * img.width;
    let out = RgbFrame {
        width: img.width,
        height: rows,
        data: img.data[y0 * row..(y0 + rows) * row].to_vec(),
    };
    let (cu, cv) = camera.principal_point();
    let cam = Camera::new(
        camera.width(),
        rows as u32,
        camera.focal(),
        (cu, cv - y0 as f64),
        camera.distortion(),
    )
    .expect("cropped camera");
    (out, cam)
}

/// The first row of a `rows`-high crop centred on where the lights appear.
fn crop_start(camera: &Camera, target: &Target, pose: &Pose, rows: usize) -> usize {
    let v: Vec<f64> = target
        .light_positions()
        .iter()
        .filter_map(|c| camera.project(&pose.target_to_camera(&Vector3::new(c.x, c.y, 0.0))))
        .map(|p| p.y)
        .collect();
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mid = if lo <= hi {
        0.5 * (lo + hi)
    } else {
        camera.height() as f64 / 2.0
    };
    let top = (mid - rows as f64 / 2.0).round().max(0.0) as usize;
    top.min(camera.height() as usize - rows)
}

/// Benchmarks one method on one frame: criterion's median, then our own p99.
fn bench_one(c: &mut Criterion, name: &str, mut est: Estimator, img: &RgbFrame, truth: &Pose) {
    let image = img.view().expect("frame");
    // Acquire once with the reference, then track the same frame, 50 ms apart.
    let mut t_ns = 0u64;
    let first = est.estimate(&image, t_ns, Some(truth));
    println!("{name}: first frame {:?}", first.map(|f| f.integers));
    c.bench_function(name, |b| {
        b.iter(|| {
            t_ns += 50_000_000;
            black_box(est.estimate(black_box(&image), t_ns, None))
        })
    });
    let mut times: Vec<Duration> = (0..2000)
        .map(|_| {
            t_ns += 50_000_000;
            let t0 = Instant::now();
            black_box(est.estimate(&image, t_ns, None)).ok();
            t0.elapsed()
        })
        .collect();
    times.sort_unstable();
    println!(
        "{name}: median {:.3} ms, p99 {:.3} ms over {} calls",
        times[times.len() / 2].as_secs_f64() * 1e3,
        times[times.len() * 99 / 100].as_secs_f64() * 1e3,
        times.len()
    );
}

fn bench(c: &mut Criterion) {
    let camera = Camera::default_eyecam();
    let target = Target::default_thesis();
    let (img, truth, source) = frame(&camera, &target);
    println!("frame: {source}");
    // A frame whose rulings' terms reach the moire (0.05 rad of leak): the solver
    // demodulates its fine strips a second time, the slowest path of a good frame.
    if let Some((folded, pose)) = sample("static", 14) {
        let est = Estimator::new(
            camera.clone(),
            target.clone(),
            Method::Moire,
            EstimatorOptions::default(),
        );
        bench_one(
            c,
            "frame_to_pose/moire/terms-static-14",
            est,
            &folded,
            &pose,
        );
    }
    for method in Method::ALL {
        let est = Estimator::new(
            camera.clone(),
            target.clone(),
            method,
            EstimatorOptions::default(),
        );
        bench_one(c, &format!("frame_to_pose/{method}"), est, &img, &truth);
    }
    for s in [2usize, 3] {
        let (big, cam) = upsampled(&img, &camera, s);
        let name = format!("frame_to_pose/moire/{}x{}", big.width, big.height);
        let est = Estimator::new(
            cam,
            target.clone(),
            Method::Moire,
            EstimatorOptions::default(),
        );
        bench_one(c, &name, est, &big, &truth);
    }
    let (big, cam) = upsampled(&img, &camera, 3);
    let y0 = crop_start(&cam, &target, &truth, 1080);
    let (wide, cam) = cropped(&big, &cam, y0, 1080);
    let name = format!("frame_to_pose/moire/{}x{}", wide.width, wide.height);
    let est = Estimator::new(
        cam,
        target.clone(),
        Method::Moire,
        EstimatorOptions::default(),
    );
    bench_one(c, &name, est, &wide, &truth);
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(50).measurement_time(Duration::from_secs(3));
    targets = bench
}
criterion_main!(benches);
