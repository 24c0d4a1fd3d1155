//! The files of CONVENTIONS.md: recorded frames (PNG), truth CSV, pose CSV.
//!
//! Readers never panic on bad input: a truncated PNG, a missing column or a number that
//! does not parse is an error naming the file, the row and the field. The pose CSV has
//! the 13 standard columns first and extra diagnostic columns after them; readers accept
//! files with only the standard ones (other tools write those).

use crate::estimate::{Estimate, IntegerSource, Reason};
use crate::image::RgbFrame;
use crate::pose::Pose;
use nalgebra::Vector3;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// Why a record file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: not a readable PNG: {detail}")]
    Png { path: String, detail: String },
    #[error("{path}: {detail}")]
    Csv { path: String, detail: String },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RecordError + '_ {
    move |source| RecordError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Largest frame accepted from a file, pixels (16384 x 16384 is the image type's limit;
/// this keeps a corrupt header from asking for gigabytes).
const MAX_PIXELS: u64 = 64 * 1024 * 1024;

/// Decodes a PNG (RGB, RGBA, grey, grey+alpha, palette; 8 or 16 bits) into packed RGB8.
/// `what` names the source in errors.
pub fn decode_png(bytes: &[u8], what: &str) -> Result<RgbFrame, RecordError> {
    let err = |detail: String| RecordError::Png {
        path: what.to_string(),
        detail,
    };
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::normalize_to_color8());
    let mut reader = decoder.read_info().map_err(|e| err(e.to_string()))?;
    let (w, h) = reader.info().size();
    if w == 0 || h == 0 || w > 16384 || h > 16384 || w as u64 * h as u64 > MAX_PIXELS {
        return Err(err(format!("image size {w}x{h} is not supported")));
    }
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| err("image too large".into()))?;
    let mut buf = vec![0u8; size];
    let out = reader
        .next_frame(&mut buf)
        .map_err(|e| err(e.to_string()))?;
    let (w, h) = (out.width as usize, out.height as usize);
    let channels = match out.color_type {
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        png::ColorType::Grayscale => 1,
        png::ColorType::GrayscaleAlpha => 2,
        png::ColorType::Indexed => return Err(err("palette was not expanded".into())),
    };
    if out.bit_depth != png::BitDepth::Eight {
        return Err(err(format!("unexpected bit depth {:?}", out.bit_depth)));
    }
    let line = out.line_size;
    if line < w * channels || buf.len() < line * h {
        return Err(err("decoded buffer shorter than the image".into()));
    }
    let mut data = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        let row = &buf[y * line..y * line + w * channels];
        match channels {
            3 => data.extend_from_slice(row),
            4 => row
                .chunks_exact(4)
                .for_each(|p| data.extend_from_slice(&p[..3])),
            1 => row.iter().for_each(|&g| data.extend_from_slice(&[g, g, g])),
            _ => row
                .chunks_exact(2)
                .for_each(|p| data.extend_from_slice(&[p[0], p[0], p[0]])),
        }
    }
    Ok(RgbFrame {
        width: w,
        height: h,
        data,
    })
}

/// Reads and decodes a PNG file.
pub fn read_png(path: &Path) -> Result<RgbFrame, RecordError> {
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(io_err(path))?;
    decode_png(&bytes, &path.display().to_string())
}

/// The frames of a recorded set: `DIR/frames/*.png` (or `DIR/*.png` when DIR has no
/// `frames/`), in file-name order, with the frame number parsed from the name when it is
/// numeric (`000123.png` -> 123) and the position in the list otherwise.
pub fn list_frames(dir: &Path) -> Result<Vec<(u64, PathBuf)>, RecordError> {
    let sub = dir.join("frames");
    let folder = if sub.is_dir() { sub } else { dir.to_path_buf() };
    let mut files: Vec<PathBuf> = std::fs::read_dir(&folder)
        .map_err(io_err(&folder))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")))
        .collect();
    files.sort();
    Ok(files
        .into_iter()
        .enumerate()
        .map(|(i, p)| {
            let n = p
                .file_stem()
                .and_then(|s| s.to_str())
                .and_then(|s| s.parse::<u64>().ok())
                .unwrap_or(i as u64);
            (n, p)
        })
        .collect())
}

/// What a sample frame carries (`kind` column of truth.csv).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FrameKind {
    Good,
    Snow,
    Tint,
    RedBlob,
    Black,
}

impl FrameKind {
    pub const ALL: [FrameKind; 5] = [
        FrameKind::Good,
        FrameKind::Snow,
        FrameKind::Tint,
        FrameKind::RedBlob,
        FrameKind::Black,
    ];
    pub fn parse(s: &str) -> Option<FrameKind> {
        let s = s.trim();
        FrameKind::ALL.into_iter().find(|k| k.name() == s)
    }
    pub fn name(self) -> &'static str {
        match self {
            FrameKind::Good => "good",
            FrameKind::Snow => "snow",
            FrameKind::Tint => "tint",
            FrameKind::RedBlob => "redblob",
            FrameKind::Black => "black",
        }
    }
}

impl std::fmt::Display for FrameKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for FrameKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        FrameKind::parse(s)
            .ok_or_else(|| format!("unknown frame kind `{s}` (good, snow, tint, redblob, black)"))
    }
}

/// One row of truth.csv.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthRow {
    pub frame: u64,
    pub t_ns: u64,
    pub kind: FrameKind,
    pub pose: Pose,
}

/// The header line of truth.csv (the conventions' column order).
pub const TRUTH_HEADER: &str = "frame,t_ns,kind,x,y,z,qw,qx,qy,qz,roll,pitch,yaw";

impl TruthRow {
    /// The row as a truth.csv line (no newline): micrometres and 1e-8 rad, the
    /// precision every writer of the project uses.
    pub fn csv_line(&self) -> String {
        let p = self.pose.position;
        let q = self.pose.wxyz();
        let (roll, pitch, yaw) = self.pose.rpy();
        format!(
            "{},{},{},{:.6},{:.6},{:.6},{:.8},{:.8},{:.8},{:.8},{:.8},{:.8},{:.8}",
            self.frame,
            self.t_ns,
            self.kind,
            p.x,
            p.y,
            p.z,
            q[0],
            q[1],
            q[2],
            q[3],
            roll,
            pitch,
            yaw
        )
    }
}

/// The 13 standard columns of a pose file.
pub const POSE_HEADER: [&str; 13] = [
    "frame", "t_ns", "valid", "x", "y", "z", "qw", "qx", "qy", "qz", "roll", "pitch", "yaw",
];
/// Diagnostic columns written after the standard ones.
pub const POSE_EXTRA: [&str; 10] = [
    "reason",
    "integers",
    "reacquired",
    "sigma_x",
    "sigma_y",
    "sigma_z",
    "sigma_roll",
    "sigma_pitch",
    "sigma_yaw",
    "lights_rms_px",
];

/// Column lookup by header name.
struct Columns {
    path: String,
    header: csv::StringRecord,
}

impl Columns {
    fn index(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h.trim() == name)
    }
    fn need(&self, name: &str) -> Result<usize, RecordError> {
        self.index(name).ok_or_else(|| RecordError::Csv {
            path: self.path.clone(),
            detail: format!("no `{name}` column"),
        })
    }
    fn bad(&self, line: u64, name: &str, value: &str) -> RecordError {
        RecordError::Csv {
            path: self.path.clone(),
            detail: format!("line {line}: `{name}` = `{value}` is not valid"),
        }
    }
    fn num<T: std::str::FromStr>(
        &self,
        rec: &csv::StringRecord,
        line: u64,
        col: usize,
    ) -> Result<T, RecordError> {
        let v = rec.get(col).unwrap_or("").trim();
        v.parse().map_err(|_| self.bad(line, &self.header[col], v))
    }
}

fn open_csv(path: &Path) -> Result<(csv::Reader<std::fs::File>, Columns), RecordError> {
    let file = std::fs::File::open(path).map_err(io_err(path))?;
    let mut reader = csv::ReaderBuilder::new().flexible(true).from_reader(file);
    let name = path.display().to_string();
    let header = reader
        .headers()
        .map_err(|e| RecordError::Csv {
            path: name.clone(),
            detail: e.to_string(),
        })?
        .clone();
    Ok((reader, Columns { path: name, header }))
}

fn pose_at(
    cols: &Columns,
    rec: &csv::StringRecord,
    line: u64,
    idx: &[usize; 7],
) -> Result<Pose, RecordError> {
    let v: Vec<f64> = idx
        .iter()
        .map(|&i| cols.num::<f64>(rec, line, i))
        .collect::<Result<_, _>>()?;
    if v.iter().any(|x| !x.is_finite())
        || (v[3] == 0.0 && v[4] == 0.0 && v[5] == 0.0 && v[6] == 0.0)
    {
        return Err(cols.bad(line, "pose", "non-finite or zero quaternion"));
    }
    Ok(Pose::from_wxyz(
        Vector3::new(v[0], v[1], v[2]),
        v[3],
        v[4],
        v[5],
        v[6],
    ))
}

/// Reads a truth.csv (`frame,t_ns,kind,x,y,z,qw,qx,qy,qz,roll,pitch,yaw`).
pub fn read_truth(path: &Path) -> Result<Vec<TruthRow>, RecordError> {
    let (mut reader, cols) = open_csv(path)?;
    let [f, t, k] = [cols.need("frame")?, cols.need("t_ns")?, cols.need("kind")?];
    let idx = ["x", "y", "z", "qw", "qx", "qy", "qz"].map(|n| cols.need(n));
    let idx = idx_all(idx)?;
    let mut rows = Vec::new();
    for row in records(&mut reader, &cols) {
        let (line, rec) = row?;
        let kind_s = rec.get(k).unwrap_or("");
        let kind = FrameKind::parse(kind_s).ok_or_else(|| cols.bad(line, "kind", kind_s))?;
        rows.push(TruthRow {
            frame: cols.num(&rec, line, f)?,
            t_ns: cols.num(&rec, line, t)?,
            kind,
            pose: pose_at(&cols, &rec, line, &idx)?,
        });
    }
    Ok(rows)
}

/// The data rows of a CSV with their 1-based line numbers (the header is line 1).
fn records<'r>(
    reader: &'r mut csv::Reader<std::fs::File>,
    cols: &'r Columns,
) -> impl Iterator<Item = Result<(u64, csv::StringRecord), RecordError>> + 'r {
    reader.records().enumerate().map(move |(i, rec)| {
        rec.map(|r| (i as u64 + 2, r))
            .map_err(|e| RecordError::Csv {
                path: cols.path.clone(),
                detail: e.to_string(),
            })
    })
}

fn idx_all(idx: [Result<usize, RecordError>; 7]) -> Result<[usize; 7], RecordError> {
    let mut out = [0; 7];
    for (o, i) in out.iter_mut().zip(idx) {
        *o = i?;
    }
    Ok(out)
}

/// One row of a pose file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseRow {
    pub frame: u64,
    pub t_ns: u64,
    /// The pose when `valid` = 1.
    pub pose: Option<Pose>,
    /// Extra columns, when present.
    pub reason: Option<Reason>,
    pub integers: Option<IntegerSource>,
    pub reacquired: Option<bool>,
}

/// Reads a pose file; only the 13 standard columns are required.
pub fn read_poses(path: &Path) -> Result<Vec<PoseRow>, RecordError> {
    let (mut reader, cols) = open_csv(path)?;
    let [f, t, v] = [cols.need("frame")?, cols.need("t_ns")?, cols.need("valid")?];
    let idx = idx_all(["x", "y", "z", "qw", "qx", "qy", "qz"].map(|n| cols.need(n)))?;
    let (rc, ic, ac) = (
        cols.index("reason"),
        cols.index("integers"),
        cols.index("reacquired"),
    );
    let mut rows = Vec::new();
    for row in records(&mut reader, &cols) {
        let (line, rec) = row?;
        let valid: u8 = cols.num(&rec, line, v)?;
        let pose = match valid {
            0 => None,
            1 => Some(pose_at(&cols, &rec, line, &idx)?),
            _ => return Err(cols.bad(line, "valid", &valid.to_string())),
        };
        let text = |c: Option<usize>| {
            c.and_then(|c| rec.get(c))
                .map(str::trim)
                .filter(|s| !s.is_empty())
        };
        rows.push(PoseRow {
            frame: cols.num(&rec, line, f)?,
            t_ns: cols.num(&rec, line, t)?,
            pose,
            reason: text(rc).and_then(|s| Reason::ALL.into_iter().find(|r| r.name() == s)),
            integers: text(ic).and_then(integer_source_parse),
            reacquired: text(ac).map(|s| s == "1"),
        });
    }
    Ok(rows)
}

/// Kebab-case name of an integer source, as the pose file writes it.
pub fn integer_source_name(s: IntegerSource) -> &'static str {
    match s {
        IntegerSource::NotUsed => "not-used",
        IntegerSource::Reference => "reference",
        IntegerSource::SelfSeeded => "self-seeded",
        IntegerSource::Tracked => "tracked",
    }
}

fn integer_source_parse(s: &str) -> Option<IntegerSource> {
    [
        IntegerSource::NotUsed,
        IntegerSource::Reference,
        IntegerSource::SelfSeeded,
        IntegerSource::Tracked,
    ]
    .into_iter()
    .find(|i| integer_source_name(*i) == s)
}

/// Writes a pose file row by row (standard columns, then the diagnostic ones).
pub struct PoseWriter<W: Write> {
    out: csv::Writer<W>,
}

impl PoseWriter<std::fs::File> {
    pub fn create(path: &Path) -> Result<Self, RecordError> {
        let file = std::fs::File::create(path).map_err(io_err(path))?;
        PoseWriter::new(file)
    }
}

impl<W: Write> PoseWriter<W> {
    pub fn new(w: W) -> Result<Self, RecordError> {
        let mut out = csv::Writer::from_writer(w);
        let header: Vec<&str> = POSE_HEADER.iter().chain(&POSE_EXTRA).copied().collect();
        out.write_record(&header).map_err(csv_write)?;
        Ok(PoseWriter { out })
    }

    /// One frame's result; `lights_rms_px` when the light stage gave one.
    pub fn write(
        &mut self,
        frame: u64,
        t_ns: u64,
        estimate: &Estimate,
        lights_rms_px: Option<f64>,
    ) -> Result<(), RecordError> {
        let mut rec: Vec<String> = vec![frame.to_string(), t_ns.to_string()];
        let g = |v: f64| format!("{v:.9}");
        match estimate {
            Ok(fix) => {
                let p = fix.pose.position;
                let q = fix.pose.wxyz();
                let (r, pi, y) = fix.pose.rpy();
                rec.push("1".into());
                rec.extend([p.x, p.y, p.z].map(g));
                rec.extend(q.map(g));
                rec.extend([r, pi, y].map(g));
                rec.push(String::new());
                rec.push(integer_source_name(fix.integers).into());
                rec.push(if fix.reacquired { "1" } else { "0" }.into());
                match fix.uncertainty {
                    Some(u) => rec.extend(
                        u.position
                            .iter()
                            .chain(&u.attitude)
                            .map(|v| format!("{v:.3e}")),
                    ),
                    None => rec.extend(std::iter::repeat_n(String::new(), 6)),
                }
            }
            Err(reason) => {
                rec.push("0".into());
                rec.extend(std::iter::repeat_n(String::new(), 10));
                rec.push(reason.name().into());
                rec.extend(std::iter::repeat_n(String::new(), 8));
            }
        }
        rec.push(lights_rms_px.map(|v| format!("{v:.4}")).unwrap_or_default());
        self.out.write_record(&rec).map_err(csv_write)
    }

    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.out.flush().map_err(|source| RecordError::Io {
            path: "pose output".into(),
            source,
        })
    }
}

fn csv_write(e: csv::Error) -> RecordError {
    RecordError::Csv {
        path: "pose output".into(),
        detail: e.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimate::Fix;

    #[test]
    fn pose_file_round_trips_and_standard_columns_suffice() {
        let dir = std::env::temp_dir().join(format!("records-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("poses.csv");
        let pose = Pose::from_rpy(Vector3::new(0.1, 0.2, 0.5), 0.05, -0.02, 2.0);
        {
            let mut w = PoseWriter::create(&path).unwrap();
            let fix = Fix {
                pose,
                uncertainty: None,
                integers: IntegerSource::Tracked,
                reacquired: true,
            };
            w.write(0, 0, &Ok(fix), Some(0.1)).unwrap();
            w.write(1, 50_000_000, &Err(Reason::TooFewLights), None)
                .unwrap();
            w.flush().unwrap();
        }
        let rows = read_poses(&path).unwrap();
        assert_eq!(rows.len(), 2);
        let p = rows[0].pose.unwrap();
        assert!((p.position - pose.position).norm() < 1e-8 && p.angle_to(&pose) < 1e-8);
        assert_eq!(rows[0].integers, Some(IntegerSource::Tracked));
        assert_eq!(rows[0].reacquired, Some(true));
        assert_eq!(rows[1].pose, None);
        assert_eq!(rows[1].reason, Some(Reason::TooFewLights));
        // A file with only the standard columns.
        let short = dir.join("short.csv");
        std::fs::write(
            &short,
            "frame,t_ns,valid,x,y,z,qw,qx,qy,qz,roll,pitch,yaw\n3,150,1,0.1,0.2,0.5,0,1,0,0,0,0,0\n4,200,0,,,,,,,,,,\n",
        )
        .unwrap();
        let rows = read_poses(&short).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].frame, 3);
        assert!(rows[0].pose.is_some() && rows[1].pose.is_none() && rows[1].reason.is_none());
        // A broken number names the line and column.
        std::fs::write(
            &short,
            "frame,t_ns,valid,x,y,z,qw,qx,qy,qz\n3,150,1,abc,0,0,1,0,0,0\n",
        )
        .unwrap();
        let e = read_poses(&short).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("`x`"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn bad_png_is_an_error() {
        assert!(decode_png(b"not a png", "x").is_err());
        assert!(decode_png(&[0x89, b'P', b'N', b'G', 13, 10, 26, 10, 0, 0], "x").is_err());
        assert!(read_png(Path::new("/nonexistent.png")).is_err());
    }
}
