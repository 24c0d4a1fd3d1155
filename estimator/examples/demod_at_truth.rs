//! Demodulates every strip of recorded frames at their true poses and prints, per
//! strip, the windows' residuals (true minus predicted phase: zero but for noise and
//! what the model misses), their sigmas and leaks, and the ruling terms followed.
//!
//! `cargo run -p estimator --release --example demod_at_truth -- DIR [FRAME...]`
//! (`NO_TERMS=1`: a plain moire fit, to see what the ruling terms do unremoved).
//!
//! Why: a refusal (`weak-fringes`) or a biased pose comes from the windows; at the true
//! pose the prediction is exact, so whatever residual is left is the model's gap (a
//! ruling term folded onto the moire at headings near 0 or 90 degrees, for one).

use estimator::moire::alias::{local_frequencies, window_terms_sampled};
use estimator::moire::demod::{demodulate, DemodSettings};
use estimator::moire::model::StripModel;
use estimator::moire::rays::RayTable;
use estimator::records::{list_frames, read_png, read_truth};
use estimator::{Camera, Target};
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dir = Path::new(args.first().ok_or("usage: DIR [FRAME...]")?);
    let wanted: Vec<u64> = args[1..].iter().filter_map(|a| a.parse().ok()).collect();
    let camera = Camera::default_eyecam();
    let target = Target::default_thesis();
    let strips = StripModel::of_target(&target);
    let table = RayTable::for_strips(&camera, &strips);
    let truth = read_truth(&dir.join("truth.csv"))?;
    for (frame, path) in list_frames(dir)? {
        if !wanted.is_empty() && !wanted.contains(&frame) {
            continue;
        }
        let Some(t) = truth.iter().find(|t| t.frame == frame) else {
            continue;
        };
        let img = read_png(&path)?;
        let image = img.view()?;
        let (r, p, y) = t.pose.rpy();
        println!(
            "frame {frame} z {:.3} rpy {:.2} {:.2} {:.2} deg",
            t.pose.position.z,
            r.to_degrees(),
            p.to_degrees(),
            y.to_degrees()
        );
        let block = table.block();
        let f = camera.focal().0;
        let margin = 0.001 + 0.75 * t.pose.position.z * block as f64 / f;
        let settings = DemodSettings {
            margin,
            third_harmonic: true,
            nuisance: true,
            terms: std::env::var_os("NO_TERMS").is_none(),
            motion: None,
        };
        for (i, s) in strips.iter().enumerate() {
            let ws = demodulate(&image, &table, &camera, &t.pose, i, s, &settings);
            let mean = ws.iter().map(|w| w.residual).sum::<f64>() / ws.len().max(1) as f64;
            println!(
                "  strip {i} {:?} windows {} mean residual {mean:+.4}",
                s.pitch,
                ws.len()
            );
            for w in &ws {
                println!(
                    "    along {:.4} res {:+.4} sigma {:.4} leak {:.4} amp {:.0} n {}",
                    w.along, w.residual, w.sigma, w.leak, w.amplitude, w.count
                );
            }
            let mid = 0.5 * (s.start + s.end);
            let across = 0.5 * (s.band[0] + s.band[1]);
            if let Some((top, moire)) = local_frequencies(&camera, &t.pose, s, mid, across) {
                let terms = window_terms_sampled(top, moire, block, 1);
                let list: Vec<String> = terms
                    .iter()
                    .take(6)
                    .map(|t| {
                        format!(
                            "({},{}) a {:.3} p {:.3}",
                            t.top, t.bottom, t.amplitude, t.potential
                        )
                    })
                    .collect();
                println!("    top {top:.4?} moire {moire:.4?} terms {list:?}");
            }
        }
    }
    Ok(())
}
