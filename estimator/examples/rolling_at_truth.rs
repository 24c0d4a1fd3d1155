//! Rolling-shutter frames through the estimator twice: once given the motion over each
//! frame from the truth (central differences of truth.csv), once from its own track;
//! prints each refusal, the largest errors of both, and the light stage's centroid
//! errors with the truth's motion (against the projected truth).
//!
//! `cargo run -p estimator --release --example rolling_at_truth -- DIR READOUT_MS`
//! (`RATES=1`: per frame, how far the track's rate and the fit's are from the truth's.)
//!
//! Why: it separates what the row-by-row model leaves from what the rate it is given
//! costs.

use estimator::motion::{FrameMotion, MotionTrack, Rate, RowMotion, TrackKind};
use estimator::records::{list_frames, read_png, read_truth};
use estimator::{score, Camera, Estimator, EstimatorOptions, LightFinder, Method, Target};
use nalgebra::Vector3;
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dir = Path::new(args.first().ok_or("usage: DIR READOUT_MS")?);
    let readout_s: f64 = args.get(1).ok_or("READOUT_MS")?.parse::<f64>()? * 1e-3;
    let (camera, target) = (Camera::default_eyecam(), Target::default_thesis());
    let truth = read_truth(&dir.join("truth.csv"))?;
    let world = target.light_positions();
    let mut finder = LightFinder::default();
    let options = EstimatorOptions {
        readout_s,
        ..EstimatorOptions::default()
    };
    let mut by_truth = Estimator::new(camera.clone(), target.clone(), Method::Moire, options);
    let mut by_track = Estimator::new(camera.clone(), target.clone(), Method::Moire, options);
    let (mut valid, mut valid_track, mut emax, mut emax_track) = (0, 0, [0f64; 6], [0f64; 6]);
    let mut times: Vec<f64> = Vec::new();
    let (mut sq, mut n, mut found, mut max) = (0.0, 0f64, 0, 0f64);
    let frames = list_frames(dir)?;
    for (i, (_, path)) in frames.iter().enumerate() {
        if i == 0 || i + 1 >= truth.len() {
            continue;
        }
        let (a, t, b) = (&truth[i - 1], &truth[i], &truth[i + 1]);
        let dt = (b.t_ns - a.t_ns) as f64 * 1e-9;
        let rate = Rate {
            velocity: (b.pose.position - a.pose.position) / dt,
            omega: (a.pose.rotation.inverse() * b.pose.rotation).scaled_axis() / dt,
        };
        let motion = if readout_s > 0.0 {
            FrameMotion::Known(RowMotion {
                pose: t.pose,
                rate,
                readout_s,
                rows: camera.height() as usize,
                sigma_velocity: 0.03,
                sigma_omega: 0.05,
            })
        } else {
            FrameMotion::of_frame(0.0, 0, &MotionTrack::default(), 0, TrackKind::Fixes)
        };
        let img = read_png(path)?;
        let keep = |e: &mut [f64; 6], fix: &estimator::Fix| {
            for (m, v) in e.iter_mut().zip(score::errors(&fix.pose, &t.pose)) {
                *m = m.max(v.abs());
            }
        };
        let started = std::time::Instant::now();
        let got_truth = by_truth.estimate_moving(&img.view()?, t.t_ns, None, &motion);
        times.push(started.elapsed().as_secs_f64() * 1e3);
        match got_truth {
            Ok(fix) => {
                valid += 1;
                keep(&mut emax, &fix);
            }
            Err(r) => println!("frame {i}: truth motion: {r}"),
        }
        if std::env::var_os("RATES").is_some() {
            let tm = if std::env::var_os("RATES_TRUTH").is_some() {
                by_truth.motion_at(t.t_ns)
            } else {
                by_track.motion_at(t.t_ns)
            };
            if let Some(m) = tm.known() {
                println!(
                    "frame {i}: {} rate error v {:.3} m/s, omega {:.2} deg/s (truth |v| {:.3}, |w| {:.1}); pose error {:.1} mm",
                    if matches!(tm, FrameMotion::Known(_)) { "fixes" } else { "lights" },
                    (m.rate.velocity - rate.velocity).norm(),
                    (m.rate.omega - rate.omega).norm().to_degrees(),
                    rate.velocity.norm(),
                    rate.omega.norm().to_degrees(),
                    (m.pose.position - t.pose.position).norm() * 1e3
                );
            }
        }
        let got = by_track.estimate(&img.view()?, t.t_ns, None);
        if std::env::var_os("RATES").is_some() {
            let report = by_track.moire().map(|m| m.report());
            if let (Some(r), Some(m)) = (report, motion.known()) {
                if let Some(f) = r.fit.as_ref().filter(|_| r.consistent) {
                    let rows: Vec<f64> = r.windows.iter().map(|w| w.pixel.y).collect();
                    let tau = m.row_offset_s(rows.iter().sum::<f64>() / rows.len().max(1) as f64);
                    let fr = f.rate.unwrap_or(m.rate);
                    let obs = fr.advance(&f.pose, tau);
                    let tru = rate.advance(&t.pose, tau);
                    println!(
                        "frame {i}: fitted rate error v {:.3} m/s, omega {:.2} deg/s; mid pose off {:.2} mm {:.3} deg; at tau {:.1} ms off {:.2} mm {:.3} deg",
                        (fr.velocity - rate.velocity).norm(),
                        (fr.omega - rate.omega).norm().to_degrees(),
                        (f.pose.position - t.pose.position).norm() * 1e3,
                        f.pose.angle_to(&t.pose).to_degrees(),
                        tau * 1e3,
                        (obs.position - tru.position).norm() * 1e3,
                        obs.angle_to(&tru).to_degrees()
                    );
                }
            }
        }
        match got {
            Ok(fix) => {
                valid_track += 1;
                keep(&mut emax_track, &fix);
                let e = score::errors(&fix.pose, &t.pose);
                println!(
                    "frame {i}: track fix x {:.3} mm roll {:.4} pitch {:.4} deg, sigma roll {:?}",
                    e[0] * 1e3,
                    e[3].to_degrees(),
                    e[4].to_degrees(),
                    fix.uncertainty.map(|u| u.attitude[0].to_degrees())
                );
            }
            Err(r) => println!("frame {i}: track motion: {r}"),
        }
        let Ok(lights) = finder.find_moving(&img.view()?, &camera, &target, &motion) else {
            continue;
        };
        found += 1;
        for (k, w) in world.iter().enumerate() {
            let p = t.pose.target_to_camera(&Vector3::new(w.x, w.y, 0.0));
            let d = (lights.pixels[k] - camera.project(&p).ok_or("behind")?).norm();
            sq += d * d;
            n += 1.0;
            max = max.max(d);
        }
    }
    let line = |e: [f64; 6]| {
        format!(
            "max x {:.3} y {:.3} z {:.3} mm, roll {:.4} pitch {:.4} yaw {:.4} deg",
            e[0] * 1e3,
            e[1] * 1e3,
            e[2] * 1e3,
            e[3].to_degrees(),
            e[4].to_degrees(),
            e[5].to_degrees()
        )
    };
    times.sort_by(f64::total_cmp);
    let pct = |q: f64| {
        times
            .get(((times.len() as f64 - 1.0) * q).round() as usize)
            .copied()
    };
    println!(
        "moire, motion from the truth: {valid} valid, {}; estimate median {:.3} ms, p99 {:.3} ms",
        line(emax),
        pct(0.5).unwrap_or(f64::NAN),
        pct(0.99).unwrap_or(f64::NAN)
    );
    println!(
        "moire, motion from its track: {valid_track} valid, {}",
        line(emax_track)
    );
    println!(
        "{found} of {} frames matched, centroid RMS {:.4} px, max {max:.4} px",
        frames.len() - 2,
        (sq / n.max(1.0)).sqrt()
    );
    Ok(())
}
