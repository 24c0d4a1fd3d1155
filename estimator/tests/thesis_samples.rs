//! The thesis method on the rendered sample sets, judged against their truth.csv with
//! the bars of the thesis's Table 4.2 (maximum errors), zero integer slips and every
//! good frame valid. Frames go through the real light stage (lights, then the lights'
//! pose), then `ThesisSolver`, seeded from the truth pose passed as the reference.
//!
//! Run with `cargo test --release -p estimator --test thesis_samples -- --nocapture`
//! to see the error table.

use estimator::pnp::solve_planar;
use estimator::thesis::ThesisSolver;
use estimator::{
    find_lights, Camera, Estimate, IntegerSource, Observation, Pose, RgbFrame, Target,
};
use nalgebra::Vector3;
use std::f64::consts::PI;
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};
use std::time::Instant;

struct Truth {
    frame: usize,
    t_ns: u64,
    kind: String,
    pose: Pose,
}

fn samples() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/samples");
    if dir.is_dir() {
        Some(dir)
    } else {
        println!("skipping: ../shared/samples not found");
        None
    }
}

fn read_truth(path: &Path) -> Vec<Truth> {
    let text = std::fs::read_to_string(path).expect("truth.csv readable");
    text.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let n = |i: usize| f[i].parse::<f64>().expect("number in truth.csv");
            Truth {
                frame: f[0].parse().expect("frame number"),
                t_ns: f[1].parse().expect("t_ns"),
                kind: f[2].to_string(),
                pose: Pose::from_wxyz(Vector3::new(n(3), n(4), n(5)), n(6), n(7), n(8), n(9)),
            }
        })
        .collect()
}

fn decode(path: &Path) -> RgbFrame {
    let file = BufReader::new(File::open(path).expect("frame readable"));
    let mut decoder = png::Decoder::new(file);
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder.read_info().expect("PNG header");
    let mut buf = vec![0; reader.output_buffer_size().expect("PNG size")];
    let info = reader.next_frame(&mut buf).expect("PNG data");
    assert_eq!(
        info.color_type,
        png::ColorType::Rgb,
        "sample frames are RGB"
    );
    buf.truncate(info.buffer_size());
    RgbFrame {
        width: info.width as usize,
        height: info.height as usize,
        data: buf,
    }
}

fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

/// Maximum errors of a run, with the altitude split in the thesis's three bands.
#[derive(Default, Debug)]
struct Maxima {
    x: f64,
    y: f64,
    z: [f64; 3],
    yaw: f64,
    roll: f64,
    pitch: f64,
    slips: usize,
    invalid: Vec<(usize, String)>,
    frames: usize,
}

struct Bars {
    x: f64,
    y: f64,
    z: [f64; 3],
    yaw: f64,
    roll: f64,
    pitch: f64,
}

fn band(z: f64) -> usize {
    if z < 0.51 {
        0
    } else if z < 0.66 {
        1
    } else {
        2
    }
}

/// Runs the solver over a set; `seeded` passes the truth as the reference.
fn run(set: &str, seeded: bool) -> Option<(Maxima, Vec<Estimate>)> {
    let dir = samples()?.join(set);
    let camera = Camera::default_eyecam();
    let target = Target::default_thesis();
    let mut solver = ThesisSolver::new(camera.clone(), target.clone());
    let mut m = Maxima::default();
    let mut all = Vec::new();
    let mut times = Vec::new();
    for t in read_truth(&dir.join("truth.csv")) {
        let frame = decode(&dir.join(format!("frames/{:06}.png", t.frame)));
        let image = frame.view().expect("frame view");
        let lights = match find_lights(&image, &camera, &target) {
            Ok(l) => l,
            Err(r) => {
                solver.lose();
                all.push(Err(r));
                if t.kind == "good" {
                    m.invalid.push((t.frame, format!("lights: {r}")));
                }
                continue;
            }
        };
        let fit =
            solve_planar(&camera, &target.light_positions(), &lights.pixels).expect("lights pose");
        let obs = Observation {
            cut: None,
            image,
            lights: lights.pixels,
            lights_pose: fit.pose,
            lights_rms_px: fit.rms_px,
            t_ns: t.t_ns,
            motion: None,
        };
        let started = Instant::now();
        let est = solver.solve(&obs, seeded.then_some(&t.pose));
        times.push(started.elapsed().as_secs_f64());
        all.push(est);
        if t.kind != "good" {
            continue;
        }
        m.frames += 1;
        let fix = match est {
            Ok(fix) => fix,
            Err(r) => {
                m.invalid.push((t.frame, r.to_string()));
                continue;
            }
        };
        let e = fix.pose.position - t.pose.position;
        let h = t.pose.position.z;
        let fine_period = 1.0712 * 0.001111 * h / 0.0297;
        if e.x.abs() > 0.5 * fine_period || e.y.abs() > 0.5 * fine_period {
            m.slips += 1;
        }
        let (r, p, y) = fix.pose.rpy();
        let (tr, tp, ty) = t.pose.rpy();
        m.x = m.x.max(e.x.abs());
        m.y = m.y.max(e.y.abs());
        let b = band(h);
        m.z[b] = m.z[b].max(e.z.abs());
        m.roll = m.roll.max(wrap(r - tr).abs());
        m.pitch = m.pitch.max(wrap(p - tp).abs());
        m.yaw = m.yaw.max(wrap(y - ty).abs());
    }
    println!(
        "{set} (seeded {seeded}): {} good frames, max |err| X {:.2} mm, Y {:.2} mm, Z {:.1}/{:.1}/{:.1} mm \
         (28-51/51-66/66-90 cm), yaw {:.3} deg, roll {:.3} deg, pitch {:.3} deg, slips {}, invalid {:?}",
        m.frames,
        m.x * 1e3,
        m.y * 1e3,
        m.z[0] * 1e3,
        m.z[1] * 1e3,
        m.z[2] * 1e3,
        m.yaw.to_degrees(),
        m.roll.to_degrees(),
        m.pitch.to_degrees(),
        m.slips,
        m.invalid
    );
    // Solve time only (the light stage excluded), printed, never asserted.
    times.sort_by(f64::total_cmp);
    if !times.is_empty() {
        let p99 = times[((times.len() as f64 * 0.99).ceil() as usize).min(times.len()) - 1];
        println!(
            "{set}: ThesisSolver::solve median {:.0} us, p99 {:.0} us over {} frames",
            times[times.len() / 2] * 1e6,
            p99 * 1e6,
            times.len()
        );
    }
    Some((m, all))
}

fn assert_bars(m: &Maxima, b: &Bars) {
    assert!(m.frames > 0);
    assert!(
        m.invalid.is_empty(),
        "good frames without a fix: {:?}",
        m.invalid
    );
    assert_eq!(m.slips, 0, "integer slips");
    assert!(m.x <= b.x, "X {} mm > {} mm", m.x * 1e3, b.x * 1e3);
    assert!(m.y <= b.y, "Y {} mm > {} mm", m.y * 1e3, b.y * 1e3);
    for i in 0..3 {
        assert!(
            m.z[i] <= b.z[i],
            "Z band {i}: {} mm > {} mm",
            m.z[i] * 1e3,
            b.z[i] * 1e3
        );
    }
    assert!(
        m.yaw <= b.yaw.to_radians(),
        "yaw {} deg",
        m.yaw.to_degrees()
    );
    assert!(
        m.roll <= b.roll.to_radians(),
        "roll {} deg",
        m.roll.to_degrees()
    );
    assert!(
        m.pitch <= b.pitch.to_radians(),
        "pitch {} deg",
        m.pitch.to_degrees()
    );
}

const STATIC_BARS: Bars = Bars {
    x: 0.0064,
    y: 0.0046,
    z: [0.022, 0.034, 0.053],
    yaw: 1.24,
    roll: 0.56,
    pitch: 0.76,
};

const FLIGHT_BARS: Bars = Bars {
    x: 0.0131,
    y: 0.0078,
    z: [0.024, 0.042, 0.071],
    yaw: 3.59,
    roll: 1.34,
    pitch: 0.76,
};

#[test]
fn static_set_meets_table_4_2_and_reseeds_every_frame() {
    let Some((m, all)) = run("static", true) else {
        return;
    };
    assert_bars(&m, &STATIC_BARS);
    // Each static frame is its own acquisition: the jump between poses re-seeds from the
    // reference instead of unwrapping across it.
    for (i, e) in all.iter().enumerate() {
        let fix = e.as_ref().expect("checked above");
        assert_eq!(fix.integers, IntegerSource::Reference, "frame {i}");
        assert!(fix.reacquired, "frame {i}");
    }
}

#[test]
fn flight_set_meets_table_4_2_tracking_from_one_seed() {
    let Some((m, all)) = run("flight", true) else {
        return;
    };
    assert_bars(&m, &FLIGHT_BARS);
    // Seeded once, then tracked: the reference is used only on acquisition.
    let sources: Vec<IntegerSource> = all.iter().map(|e| e.as_ref().unwrap().integers).collect();
    assert_eq!(sources[0], IntegerSource::Reference);
    assert!(all[0].as_ref().unwrap().reacquired);
    assert!(
        sources[1..].iter().all(|s| *s == IntegerSource::Tracked),
        "{sources:?}"
    );
}

#[test]
fn flight_set_without_reference_self_seeds_from_the_lights() {
    let Some((m, all)) = run("flight", false) else {
        return;
    };
    assert_bars(&m, &FLIGHT_BARS);
    assert_eq!(all[0].as_ref().unwrap().integers, IntegerSource::SelfSeeded);
}
