// scratch probe (to delete)
use estimator::pnp::solve_planar;
use estimator::thesis::ThesisSolver;
use estimator::{find_lights, Camera, Observation, Pose, RgbFrame, Target};
use nalgebra::Vector3;
use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::fs::File;
use std::io::BufReader;
use std::path::Path;

fn decode(path: &Path) -> RgbFrame {
    let file = BufReader::new(File::open(path).unwrap());
    let mut decoder = png::Decoder::new(file);
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    RgbFrame { width: info.width as usize, height: info.height as usize, data: buf }
}
fn wrap(a: f64) -> f64 { (a + PI).rem_euclid(2.0 * PI) - PI }

#[test]
fn probe() {
    let dir = std::path::PathBuf::from(std::env::var("DIR").unwrap_or("../../shared/samples/static".into()));
    let dir = if dir.is_absolute() { dir } else { Path::new(env!("CARGO_MANIFEST_DIR")).join(dir) };
    let seeded = std::env::var("NOREF").is_err();
    let verbose = std::env::var("V").is_ok();
    let camera = Camera::default_eyecam();
    let target = Target::default_thesis();
    let mut opt = estimator::thesis::ThesisOptions::default();
    if std::env::var("RELAX").is_ok() { opt.coarse_tolerance = 0.49; opt.lights_tolerance = 0.49; opt.quality = estimator::fringe::Quality { min_contrast: 0.0, min_snr: 0.0, max_phase_sigma: 10.0 }; }
    let mut solver = ThesisSolver::with_options(camera.clone(), target.clone(), opt);
    let text = std::fs::read_to_string(dir.join("truth.csv")).unwrap();
    let mut outcomes: BTreeMap<String, BTreeMap<String, usize>> = BTreeMap::new();
    let mut mx = [0.0f64; 8]; // x y z0 z1 z2 yaw roll pitch
    let mut worst = [(0usize, 0.0f64); 8];
    let mut slips = 0; let mut badfault = 0;
    for l in text.lines().skip(1) {
        let f: Vec<&str> = l.split(',').collect();
        let n = |i: usize| f[i].parse::<f64>().unwrap();
        let idx: usize = f[0].parse().unwrap();
        let kind = f[2].to_string();
        let truth = Pose::from_wxyz(Vector3::new(n(3), n(4), n(5)), n(6), n(7), n(8), n(9));
        let frame = decode(&dir.join(format!("frames/{:06}.png", idx)));
        let image = frame.view().unwrap();
        let lres = find_lights(&image, &camera, &target); if let Err(r) = &lres { if verbose { println!("{idx} lights-stage {r}"); } } let res = lres.and_then(|lights| {
            let fit = solve_planar(&camera, &target.light_positions(), &lights.pixels).ok_or(estimator::Reason::FitFailed)?;
            let obs = Observation { image, lights: lights.pixels, lights_pose: fit.pose, lights_rms_px: fit.rms_px, t_ns: f[1].parse().unwrap() };
            solver.solve(&obs, seeded.then_some(&truth))
        });
        if res.is_err() && !matches!(res, Err(estimator::Reason::WeakFringes | estimator::Reason::IntegerConflict | estimator::Reason::FitFailed | estimator::Reason::OutOfView | estimator::Reason::NotSeeded)) { solver.lose(); }
        let key = match &res { Ok(fx) => format!("ok-{:?}", fx.integers), Err(r) => r.to_string() };
        *outcomes.entry(kind.clone()).or_default().entry(key).or_default() += 1;
        if let Ok(fix) = res {
            let e = fix.pose.position - truth.position;
            let h = truth.position.z;
            let (r, p, y) = fix.pose.rpy(); let (tr, tp, ty) = truth.rpy();
            let fp = 1.0712 * 0.001111 * h / 0.0297;
            if e.x.abs() > 0.5*fp || e.y.abs() > 0.5*fp { slips += 1; }
            let b = if h < 0.51 {2} else if h < 0.66 {3} else {4};
            let errs = [(0, e.x.abs()), (1, e.y.abs()), (b, e.z.abs()), (5, wrap(y-ty).abs()), (6, wrap(r-tr).abs()), (7, wrap(p-tp).abs())];
            for (k, v) in errs { if v > mx[k] { mx[k] = v; worst[k] = (idx, v); } }
            if kind != "good" && (e.norm() > 0.005) { badfault += 1; }
            if let Some(d) = solver.diagnostics() { if verbose { let fr = d.fringes.map(|f| f.map(|f| (f.fit.contrast(), f.fit.snr(), f.fit.phase_sigma))); println!("   corr {:?} coarse-err {:.2} {:.2} mm q {:.2?}", d.corrected, (d.coarse_position.x - truth.position.x)*1e3, (d.coarse_position.y - truth.position.y)*1e3, fr); } }
            if verbose || e.norm() > 0.003 { println!("{idx} {kind} z={h:.3} tilt={:.1} err {:.2} {:.2} {:.2} mm rpy {:.3} {:.3} {:.3}", (tr.hypot(tp)).to_degrees(), e.x*1e3, e.y*1e3, e.z*1e3, wrap(r-tr).to_degrees(), wrap(p-tp).to_degrees(), wrap(y-ty).to_degrees()); }
        } else if verbose || kind == "good" { println!("{idx} {kind} z={:.3} -> {:?}", truth.position.z, res.err()); }
    }
    println!("outcomes {outcomes:?}");
    println!("max X {:.2} Y {:.2} Z {:.1}/{:.1}/{:.1} mm yaw {:.3} roll {:.3} pitch {:.3} deg; slips {slips}; bad fault fixes {badfault}", mx[0]*1e3, mx[1]*1e3, mx[2]*1e3, mx[3]*1e3, mx[4]*1e3, mx[5].to_degrees(), mx[6].to_degrees(), mx[7].to_degrees());
    println!("worst frames {worst:?}");
}
