//! Pose files against truth: the error table of the thesis (Table 4.2: maximum error per
//! axis in three altitude bands), with RMS beside the maximum, and the counts that
//! matter for landing: good frames given a pose, faulted frames given one anyway, and
//! integer slips (a fringe-integer error shows up as a position error of whole fringe
//! periods; more than half a fine period off can only be a slip or a gross failure).

use crate::camera::Camera;
use crate::pnp::wrap_angle;
use crate::pose::Pose;
use crate::records::{FrameKind, PoseRow, TruthRow};
use crate::target::{Axis, Pitch, Target};
use std::collections::HashMap;
use std::fmt::Write;

/// The altitude bands of Table 4.2, by true height above the target, metres.
pub const BANDS: [(f64, f64); 3] = [(0.28, 0.51), (0.51, 0.66), (0.66, 0.90)];
/// Tilt splitting "low" from "high" attitude, radians (the thesis's +-5 degrees).
pub const LOW_TILT: f64 = 5.0 * std::f64::consts::PI / 180.0;

/// Axis order of the table rows: X, Y, Z (metres), roll, pitch, yaw (radians).
pub const AXES: [&str; 6] = [
    "X (mm)",
    "Y (mm)",
    "Z (mm)",
    "roll (deg)",
    "pitch (deg)",
    "yaw (deg)",
];

/// Max and sum of squares of the absolute errors of one group of frames.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Stats {
    pub n: usize,
    pub max: [f64; 6],
    pub sum_sq: [f64; 6],
}

impl Stats {
    fn add(&mut self, e: &[f64; 6]) {
        self.n += 1;
        for ((m, sq), v) in self.max.iter_mut().zip(&mut self.sum_sq).zip(e) {
            *m = m.max(v.abs());
            *sq += v * v;
        }
    }
    pub fn rms(&self, k: usize) -> f64 {
        (self.sum_sq[k] / self.n.max(1) as f64).sqrt()
    }
}

/// The score of one pose file.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Score {
    /// Per band (BANDS order), then all frames; valid good frames only.
    pub bands: [Stats; 4],
    /// The same split by tilt: [low (<= 5 deg), high].
    pub by_tilt: [[Stats; 4]; 2],
    pub good: usize,
    pub good_valid: usize,
    /// Good frames with the whole target in view (every light `IN_VIEW_MARGIN_PX`
    /// inside the image, every strip corner 2 px), and how many of them got a pose:
    /// the frames a pose can be asked of (a camera past the target's edge sees no
    /// strip to measure).
    pub in_view: usize,
    pub in_view_valid: usize,
    pub faulted: usize,
    pub faulted_valid: usize,
    /// Poses on faulted frames off by more than [`WRONG_BEYOND`] on some axis.
    pub faulted_wrong: usize,
    /// Valid good frames off by more than half a fine fringe period in X or Y.
    pub slips: usize,
    /// Truth frames with no row in the pose file.
    pub missing: usize,
}

/// Errors of a pose against truth: X, Y, Z (m), roll, pitch, yaw (rad, wrapped).
pub fn errors(pose: &crate::pose::Pose, truth: &crate::pose::Pose) -> [f64; 6] {
    let d = pose.position - truth.position;
    let (r, p, y) = pose.rpy();
    let (tr, tp, ty) = truth.rpy();
    [
        d.x,
        d.y,
        d.z,
        wrap_angle(r - tr),
        wrap_angle(p - tp),
        wrap_angle(y - ty),
    ]
}

/// The fine moire period on the target at height h along an axis: h k L / d.
pub fn fine_period(target: &Target, axis: Axis, h: f64) -> Option<f64> {
    let g = target.grating(axis, Pitch::Fine)?;
    Some(h * g.k * g.wavelength / target.stack.separation)
}

/// Tilt of the optical axis from straight down, radians.
pub fn tilt(pose: &crate::pose::Pose) -> f64 {
    let axis = pose.rotation * nalgebra::Vector3::z();
    (-axis.z).clamp(-1.0, 1.0).acos()
}

/// A pose is wrong beyond these absolute errors: X, Y, Z (m), roll, pitch, yaw (rad),
/// the sub-millimetre bars of the `moire` method (0.5 mm, 0.03 / 0.03 / 0.05 deg).
pub const WRONG_BEYOND: [f64; 6] = [
    0.5e-3,
    0.5e-3,
    0.5e-3,
    0.03 * std::f64::consts::PI / 180.0,
    0.03 * std::f64::consts::PI / 180.0,
    0.05 * std::f64::consts::PI / 180.0,
];

/// Margin of the in-view count, px: a light this far inside the image is whole.
pub const IN_VIEW_MARGIN_PX: f64 = 2.0;

/// True when every light projects at least `margin` px inside the image and every
/// corner of every strip at least 2 px inside.
pub fn target_in_view(camera: &Camera, target: &Target, pose: &Pose, margin: f64) -> bool {
    let inside = |x: f64, y: f64, m: f64| {
        let c = pose.target_to_camera(&nalgebra::Vector3::new(x, y, 0.0));
        c.z > 0.0 && camera.project(&c).is_some_and(|p| camera.contains(&p, m))
    };
    target
        .light_positions()
        .iter()
        .all(|l| inside(l.x, l.y, margin))
        && target.gratings.iter().all(|g| {
            [g.start, g.end].iter().all(|&a| {
                g.band.iter().all(|&b| {
                    let p = g.point(a, b);
                    inside(p.x, p.y, 2.0)
                })
            })
        })
}

/// Scores a pose file against truth; `camera` (the one the frames were taken with)
/// adds the count of good frames with the whole target in view.
pub fn score(
    truth: &[TruthRow],
    poses: &[PoseRow],
    target: &Target,
    camera: Option<&Camera>,
) -> Score {
    let by_frame: HashMap<u64, &PoseRow> = poses.iter().map(|p| (p.frame, p)).collect();
    let mut s = Score::default();
    for t in truth {
        let row = by_frame.get(&t.frame);
        if row.is_none() {
            s.missing += 1;
        }
        let pose = row.and_then(|r| r.pose);
        if t.kind != FrameKind::Good {
            s.faulted += 1;
            s.faulted_valid += pose.is_some() as usize;
            if let Some(p) = pose {
                let e = errors(&p, &t.pose);
                s.faulted_wrong += e.iter().zip(WRONG_BEYOND).any(|(v, b)| v.abs() > b) as usize;
            }
            continue;
        }
        s.good += 1;
        if camera.is_some_and(|c| target_in_view(c, target, &t.pose, IN_VIEW_MARGIN_PX)) {
            s.in_view += 1;
            s.in_view_valid += pose.is_some() as usize;
        }
        let Some(pose) = pose else { continue };
        s.good_valid += 1;
        let e = errors(&pose, &t.pose);
        let h = t.pose.position.z;
        let slipped = [(Axis::X, e[0]), (Axis::Y, e[1])]
            .iter()
            .any(|&(axis, err)| fine_period(target, axis, h).is_some_and(|p| err.abs() > 0.5 * p));
        s.slips += slipped as usize;
        let tilt_group = (tilt(&t.pose) > LOW_TILT) as usize;
        for (b, &(lo, hi)) in BANDS.iter().enumerate() {
            if h >= lo && h < hi || (b == 2 && h == hi) {
                s.bands[b].add(&e);
                s.by_tilt[tilt_group][b].add(&e);
            }
        }
        s.bands[3].add(&e);
        s.by_tilt[tilt_group][3].add(&e);
    }
    s
}

fn shown(k: usize, v: f64) -> f64 {
    if k < 3 {
        v * 1e3
    } else {
        v.to_degrees()
    }
}

/// One block of the table: rows are axes (one line per file), columns the bands.
fn block(out: &mut String, title: &str, files: &[(String, &[Stats; 4])]) {
    let label_w = files.iter().map(|(l, _)| l.len()).max().unwrap_or(4).max(4);
    let _ = writeln!(out, "{title}");
    let mut head = format!("  {:<12} {:<label_w$}", "axis", "file");
    for (lo, hi) in BANDS {
        head += &format!(
            " | {:>17}",
            format!("{:.0}-{:.0} cm", lo * 100.0, hi * 100.0)
        );
    }
    head += &format!(" | {:>17}", "all");
    let _ = writeln!(out, "{head}");
    let mut counts = format!("  {:<12} {:<label_w$}", "frames", "");
    if let Some((_, st)) = files.first() {
        for s in st.iter() {
            counts += &format!(" | {:>17}", s.n);
        }
    }
    if files.len() == 1 {
        let _ = writeln!(out, "{counts}");
    }
    for k in [2, 0, 1, 5, 3, 4] {
        for (i, (label, st)) in files.iter().enumerate() {
            let name = if i == 0 { AXES[k] } else { "" };
            let mut line = format!("  {name:<12} {label:<label_w$}");
            for s in st.iter() {
                let cell = if s.n == 0 {
                    "-".to_string()
                } else {
                    let d = if k < 3 { 2 } else { 3 };
                    format!("{:.d$} / {:.d$}", shown(k, s.max[k]), shown(k, s.rms(k)))
                };
                line += &format!(" | {cell:>17}");
            }
            let _ = writeln!(out, "{line}");
        }
    }
}

/// One line of the counts table: a score to its cell text.
type CountFn = fn(&Score) -> String;

/// The full report for one or more labelled pose files against the same truth.
pub fn report(scores: &[(String, Score)]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "Pose error against truth, max / RMS, by true altitude (layout of the thesis's Table 4.2);\n\
         X, Y, Z in mm, roll, pitch, yaw in degrees; valid good frames only.\n"
    );
    let all: Vec<(String, &[Stats; 4])> =
        scores.iter().map(|(l, s)| (l.clone(), &s.bands)).collect();
    block(&mut out, "All attitudes", &all);
    for (g, name) in ["Attitude within +-5 deg", "Attitude beyond 5 deg"]
        .iter()
        .enumerate()
    {
        if scores.iter().any(|(_, s)| s.by_tilt[g][3].n > 0)
            && scores.iter().any(|(_, s)| s.by_tilt[1 - g][3].n > 0)
        {
            let rows: Vec<(String, &[Stats; 4])> = scores
                .iter()
                .map(|(l, s)| (l.clone(), &s.by_tilt[g]))
                .collect();
            let _ = writeln!(out);
            block(&mut out, name, &rows);
        }
    }
    let _ = writeln!(out);
    let label_w = scores
        .iter()
        .map(|(l, _)| l.len())
        .max()
        .unwrap_or(8)
        .max(8);
    let mut head = format!("  {:<34}", "counts");
    for (l, _) in scores {
        head += &format!(" | {l:>label_w$}");
    }
    let _ = writeln!(out, "{head}");
    let rows: [(&str, CountFn); 6] = [
        ("good frames valid / good frames", |s| {
            format!("{} / {}", s.good_valid, s.good)
        }),
        ("  of them whole target in view", |s| {
            format!("{} / {}", s.in_view_valid, s.in_view)
        }),
        ("faulted frames given a pose", |s| {
            format!("{} / {}", s.faulted_valid, s.faulted)
        }),
        ("  of them off > 0.5 mm / 0.03 deg", |s| {
            s.faulted_wrong.to_string()
        }),
        ("integer slips (> half fine period)", |s| {
            s.slips.to_string()
        }),
        ("truth frames missing from the file", |s| {
            s.missing.to_string()
        }),
    ];
    for (name, f) in rows {
        let mut line = format!("  {name:<34}");
        for (_, s) in scores {
            line += &format!(" | {:>label_w$}", f(s));
        }
        let _ = writeln!(out, "{line}");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::Pose;
    use nalgebra::Vector3;

    fn truth(frame: u64, z: f64, kind: FrameKind) -> TruthRow {
        TruthRow {
            frame,
            t_ns: frame * 50_000_000,
            kind,
            pose: Pose::from_rpy(Vector3::new(0.1, 0.1, z), 0.0, 0.0, 3.1),
        }
    }

    fn row(frame: u64, pose: Option<Pose>) -> PoseRow {
        PoseRow {
            frame,
            t_ns: 0,
            pose,
            reason: None,
            integers: None,
            reacquired: None,
        }
    }

    #[test]
    fn bands_counts_slips_and_wrapped_yaw() {
        let target = Target::default_thesis();
        let t = vec![
            truth(0, 0.4, FrameKind::Good),
            truth(1, 0.6, FrameKind::Good),
            truth(2, 0.8, FrameKind::Good),
            truth(3, 0.8, FrameKind::Black),
            truth(4, 0.4, FrameKind::Good),
        ];
        // Frame 0: 2 mm off in X, yaw across the +-pi seam (3.1 -> -3.1: 0.083 rad).
        let p0 = Pose::from_rpy(Vector3::new(0.102, 0.1, 0.4), 0.0, 0.0, -3.1);
        // Frame 1: off by one fine period in Y (a slip).
        let period = fine_period(&target, Axis::Y, 0.6).unwrap();
        let p1 = Pose::from_rpy(Vector3::new(0.1, 0.1 + period, 0.6), 0.0, 0.0, 3.1);
        let poses = vec![
            row(0, Some(p0)),
            row(1, Some(p1)),
            row(2, None),
            row(3, Some(t[3].pose)),
        ];
        let s = score(&t, &poses, &target, None);
        assert_eq!(
            (s.good, s.good_valid, s.faulted, s.faulted_valid),
            (4, 2, 1, 1)
        );
        assert_eq!((s.slips, s.missing), (1, 1));
        assert_eq!(s.bands[0].n, 1);
        assert!((s.bands[0].max[0] - 0.002).abs() < 1e-9);
        let yaw = 2.0 * std::f64::consts::PI - 6.2;
        assert!(
            (s.bands[0].max[5] - yaw).abs() < 1e-9,
            "{}",
            s.bands[0].max[5]
        );
        assert!((s.bands[1].max[1] - period).abs() < 1e-9);
        assert_eq!(s.bands[3].n, 2);
        let text = report(&[("a".into(), s.clone()), ("b".into(), s)]);
        assert!(
            text.contains("28-51 cm") && text.contains("2 / 4"),
            "{text}"
        );
    }

    #[test]
    fn in_view_and_wrong_on_faulted_frames_are_counted() {
        let target = Target::default_thesis();
        let camera = Camera::default_eyecam();
        let at = |frame: u64, x: f64, kind: FrameKind| TruthRow {
            pose: Pose::from_rpy(Vector3::new(x, 0.14, 0.7), 0.0, 0.0, 0.0),
            ..truth(frame, 0.7, kind)
        };
        // Over the target centre; then 80 cm aside (the target out of the image).
        let t = vec![
            at(0, 0.1075, FrameKind::Good),
            at(1, 0.9, FrameKind::Good),
            at(2, 0.1075, FrameKind::Snow),
            at(3, 0.1075, FrameKind::Tint),
        ];
        assert!(target_in_view(
            &camera,
            &target,
            &t[0].pose,
            IN_VIEW_MARGIN_PX
        ));
        assert!(!target_in_view(
            &camera,
            &target,
            &t[1].pose,
            IN_VIEW_MARGIN_PX
        ));
        // A pose on each faulted frame: one exact, one 0.6 mm off in Z.
        let mut off = t[3].pose;
        off.position.z += 0.6e-3;
        let poses = vec![
            row(0, Some(t[0].pose)),
            row(1, None),
            row(2, Some(t[2].pose)),
            row(3, Some(off)),
        ];
        let s = score(&t, &poses, &target, Some(&camera));
        assert_eq!(
            (s.good, s.good_valid, s.in_view, s.in_view_valid),
            (2, 1, 1, 1)
        );
        assert_eq!((s.faulted, s.faulted_valid, s.faulted_wrong), (2, 2, 1));
        // Without a camera there is no in-view count.
        assert_eq!(score(&t, &poses, &target, None).in_view, 0);
    }
}
