//! Render speed: 640x480 at 4x4 supersampling, the synthetic camera's real-time
//! budget being one frame per 50 ms at 20 frames/s (target: >= 30 frames/s).
//!
//! Criterion prints the median per pose; a final pass over a moving scenario
//! prints the median and p99 frame time and the frame rate.

use capture::render::{Fault, RenderSettings, Renderer};
use capture::scenario::Scenario;
use criterion::{criterion_group, criterion_main, Criterion};
use estimator::{Camera, Pose, Target};
use nalgebra::Vector3;
use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

fn renderer() -> Renderer {
    Renderer::new(
        Camera::default_eyecam(),
        Target::default_thesis(),
        RenderSettings::default(),
    )
    .expect("default renderer")
}

fn bench_poses(c: &mut Criterion) {
    let mut r = renderer();
    let mut out = vec![0u8; r.frame_bytes()];
    let poses = [
        (
            "close 0.3 m",
            Pose::from_rpy(Vector3::new(0.11, 0.135, 0.3), 0.07, 0.02, 0.0),
        ),
        (
            "level 0.6 m",
            Pose::from_rpy(Vector3::new(0.1075, 0.1397, 0.6), 0.0, 0.0, 0.0),
        ),
        (
            "far 0.9 m tilted",
            Pose::from_rpy(Vector3::new(0.0, 0.05, 0.9), 0.2, -0.15, 0.4),
        ),
    ];
    let mut group = c.benchmark_group("render 640x480 4x4");
    group.sample_size(30);
    for (name, pose) in poses {
        group.bench_function(name, |b| {
            b.iter(|| {
                r.render_into(black_box(&pose), &Fault::None, 1, &mut out)
                    .unwrap()
            })
        });
    }
    group.finish();
}

/// Median and p99 over the frames of a descent (near and far, every footprint).
fn frame_time_percentiles(_: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/descent.toml");
    let scenario = match Scenario::load(&path) {
        Ok(s) => s,
        Err(e) => {
            println!("p99 pass skipped: {e}");
            return;
        }
    };
    let mut r = renderer();
    let mut out = vec![0u8; r.frame_bytes()];
    let cpu0 = process_cpu_s();
    let mut times: Vec<f64> = (0..scenario.frames.min(300))
        .map(|f| {
            let pose = scenario.pose(f);
            let t0 = Instant::now();
            r.render_into(&pose, &Fault::None, f, &mut out).unwrap();
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    let cpu = process_cpu_s()
        .zip(cpu0)
        .map(|(b, a)| (b - a) * 1e3 / times.len() as f64);
    times.sort_by(f64::total_cmp);
    let pick = |q: f64| times[((times.len() - 1) as f64 * q).round() as usize];
    println!(
        "render 640x480 4x4 over {} descent frames: median {:.2} ms ({:.1} frames/s), p99 {:.2} ms, max {:.2} ms",
        times.len(),
        pick(0.5),
        1e3 / pick(0.5),
        pick(0.99),
        pick(1.0)
    );
    if let Some(cpu) = cpu {
        // On a shared machine wall time includes waiting for the CPU; this does not.
        println!("  CPU time (all threads): {cpu:.2} ms per frame");
    }
}

/// User + system CPU time of this process, s (Linux /proc; USER_HZ = 100).
fn process_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let after = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

criterion_group!(benches, bench_poses, frame_time_percentiles);
criterion_main!(benches);
