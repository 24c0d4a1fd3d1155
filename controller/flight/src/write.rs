//! The log as CSV: `frames.csv` (one row per camera frame), `steps.csv` (one row per
//! controller step) and `touchdown.csv` (zero or one row). SI units, times in ns, as
//! CONVENTIONS.md asks of files; empty cells where a value does not exist (no pose).

use crate::log::FlightLog;
use estimator::Pose;
use nalgebra::Vector3;
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum WriteError {
    #[error("cannot write {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write {path}: {source}")]
    Csv { path: PathBuf, source: csv::Error },
}

const POSE_COLUMNS: [&str; 10] = [
    "x", "y", "z", "qw", "qx", "qy", "qz", "roll", "pitch", "yaw",
];

fn pose_cells(p: Option<&Pose>) -> Vec<String> {
    match p {
        Some(p) => {
            let q = p.wxyz();
            let (r, pi, y) = p.rpy();
            [
                p.position.x,
                p.position.y,
                p.position.z,
                q[0],
                q[1],
                q[2],
                q[3],
                r,
                pi,
                y,
            ]
            .iter()
            .map(|v| format!("{v:.9}"))
            .collect()
        }
        None => vec![String::new(); 10],
    }
}

fn vec_cells(v: Option<&Vector3<f64>>) -> Vec<String> {
    match v {
        Some(v) => v.iter().map(|x| format!("{x:.9}")).collect(),
        None => vec![String::new(); 3],
    }
}

fn prefixed(prefix: &str, names: &[&str]) -> Vec<String> {
    names.iter().map(|n| format!("{prefix}{n}")).collect()
}

fn create(path: &Path) -> Result<csv::Writer<std::fs::File>, WriteError> {
    let file = std::fs::File::create(path).map_err(|source| WriteError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(csv::Writer::from_writer(file))
}

fn rows(
    path: &Path,
    header: Vec<String>,
    body: impl Iterator<Item = Vec<String>>,
) -> Result<(), WriteError> {
    let err = |source| WriteError::Csv {
        path: path.to_path_buf(),
        source,
    };
    let mut w = create(path)?;
    w.write_record(&header).map_err(err)?;
    for r in body {
        w.write_record(&r).map_err(err)?;
    }
    w.flush().map_err(|source| WriteError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes the three files into `dir` (created if missing); returns their paths.
pub fn write_csv(log: &FlightLog, dir: &Path) -> Result<Vec<PathBuf>, WriteError> {
    std::fs::create_dir_all(dir).map_err(|source| WriteError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let frames = dir.join("frames.csv");
    let mut header: Vec<String> = ["t_ns", "kind", "valid", "reason", "in_view", "delivered_ns"]
        .map(String::from)
        .to_vec();
    header.extend(prefixed("true_", &POSE_COLUMNS));
    header.extend(prefixed("est_", &POSE_COLUMNS));
    rows(
        &frames,
        header,
        log.frames.iter().map(|f| {
            let mut r = vec![
                f.t_ns.to_string(),
                f.source.name().to_string(),
                u8::from(f.valid()).to_string(),
                f.reason.map_or(String::new(), |r| r.name().to_string()),
                u8::from(f.in_view).to_string(),
                f.delivered_ns.to_string(),
            ];
            r.extend(pose_cells(Some(&f.truth)));
            r.extend(pose_cells(f.estimate.as_ref()));
            r
        }),
    )?;

    let steps = dir.join("steps.csv");
    let mut header: Vec<String> = [
        "t_ns", "mode", "sp_x", "sp_y", "sp_z", "sp_yaw", "cmd_qw", "cmd_qx", "cmd_qy", "cmd_qz",
    ]
    .map(String::from)
    .to_vec();
    header.extend(["thrust_n", "command_valid"].map(String::from));
    header.extend(prefixed("est_", &["x", "y", "z", "vx", "vy", "vz"]));
    header.extend(prefixed("true_", &POSE_COLUMNS));
    header.extend(prefixed("true_", &["vx", "vy", "vz"]));
    rows(
        &steps,
        header,
        log.steps.iter().map(|s| {
            let q = s.attitude.quaternion();
            let mut r = vec![s.t_ns.to_string(), format!("{:?}", s.mode).to_lowercase()];
            r.extend(
                [
                    s.setpoint.x,
                    s.setpoint.y,
                    s.setpoint.z,
                    s.yaw_setpoint,
                    q.w,
                    q.i,
                    q.j,
                    q.k,
                    s.thrust_n,
                ]
                .iter()
                .map(|v| format!("{v:.9}")),
            );
            r.push(u8::from(s.command_valid).to_string());
            r.extend(vec_cells(s.estimated_position.as_ref()));
            r.extend(vec_cells(s.estimated_velocity.as_ref()));
            r.extend(pose_cells(Some(&s.truth)));
            r.extend(vec_cells(Some(&s.truth_velocity)));
            r
        }),
    )?;

    let touchdown = dir.join("touchdown.csv");
    let mut header: Vec<String> = [
        "t_ns",
        "on_surface",
        "vertical_speed",
        "horizontal_speed",
        "in_view_throughout",
        "err_x",
        "err_y",
    ]
    .map(String::from)
    .to_vec();
    header.extend(prefixed("true_", &POSE_COLUMNS));
    rows(
        &touchdown,
        header,
        log.touchdown.iter().map(|td| {
            let e = td.camera.position.xy() - log.commanded_xy();
            let mut r = vec![
                td.t_ns.to_string(),
                u8::from(td.on_surface).to_string(),
                format!("{:.6}", td.vertical_speed),
                format!("{:.6}", td.horizontal_speed),
                u8::from(td.target_in_view_throughout).to_string(),
                format!("{:.9}", e.x),
                format!("{:.9}", e.y),
            ];
            r.extend(pose_cells(Some(&td.camera)));
            r
        }),
    )?;
    Ok(vec![frames, steps, touchdown])
}
