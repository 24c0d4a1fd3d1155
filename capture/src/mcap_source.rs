//! Reading camera frames and poses back out of an MCAP file (for replay).
//!
//! The file is streamed with mcap's sans-io `LinearReader` ([`records`]): memory
//! stays at one chunk however long the recording, every length is bounded by the
//! file and a limit before it is allocated, and each chunk is decompressed (lz4,
//! zstd) and its CRC checked before its messages are read; a damaged chunk is
//! skipped, reported, and the reading goes on.
//! Every channel whose schema is `foxglove.RawImage` is an image channel, protobuf (as
//! `record` writes) or JSON with base64 data (as other tools write), and so is every
//! `foxglove.CompressedImage` channel (JPEG or PNG, [`compressed`]); every channel
//! whose schema is `foxglove.PoseInFrame` in JSON is a pose channel (`record` writes
//! the estimator's poses on `/pose` and the references on `/reference`).
//!
//! [`read_mcap`] yields images still in their recorded encoding ([`McapImage`]), so a
//! publisher learns the size first and then converts straight into a loaned
//! shared-memory slice ([`McapImage::write_rgb`]); [`read_mcap_frames`] yields them
//! converted to packed RGB8. Times are the messages' own timestamps (capture times)
//! beside the MCAP log times.

use crate::foxglove::{
    timestamp_ns, CompressedImage, JsonCompressedImage, JsonRawImage, PoseInFrame, RawImage,
    COMPRESSED_IMAGE, POSE_IN_FRAME, RAW_IMAGE,
};
use base64::Engine as _;
use mcap::records::Record;
use prost::Message as _;
use std::collections::HashMap;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub mod compressed;
mod records;
use compressed::Compression;
pub use records::{RecordError, Records, MAX_RECORD_BYTES};

/// One frame of a recording, converted.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct McapFrame {
    /// The image's timestamp (its capture time), ns.
    pub t_ns: u64,
    pub width: u32,
    pub height: u32,
    /// Packed RGB8, `width * height * 3` bytes.
    pub rgb: Vec<u8>,
}

/// One image message as recorded (not converted yet); its encoding and geometry
/// were checked when it was read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct McapImage {
    /// The channel it came on, and its sequence number there (for error messages).
    pub topic: Arc<str>,
    pub sequence: u32,
    /// The image's own timestamp (its capture time), ns; 0 when it has none.
    pub t_ns: u64,
    /// When the recorder logged it (MCAP `log_time`), ns.
    pub log_ns: u64,
    pub width: u32,
    pub height: u32,
    /// `rgb8`, `bgr8`, `mono8` (or the OpenCV spellings `8UC3`, `8UC1`), or `jpeg`,
    /// `png` for a compressed image (its size read from its header); others are
    /// refused by [`McapImage::check`].
    pub encoding: String,
    /// Bytes from one row to the next in `pixels` (0 for a compressed image).
    pub step: u32,
    pub pixels: Vec<u8>,
}

impl McapImage {
    /// Bytes of the packed RGB8 frame.
    pub fn rgb_len(&self) -> usize {
        self.width as usize * self.height as usize * 3
    }

    /// Checks the encoding and that the pixels cover the geometry.
    pub fn check(&self) -> Result<(), String> {
        if let Some(c) = Compression::of_encoding(&self.encoding) {
            return match c.dimensions(&self.pixels)? {
                (w, h) if (w, h) == (self.width, self.height) => Ok(()),
                (w, h) => Err(format!(
                    "{w}x{h} picture in a {}x{} image",
                    self.width, self.height
                )),
            };
        }
        geometry(
            &self.pixels,
            self.width,
            self.height,
            self.step,
            &self.encoding,
        )
        .map(|_| ())
    }

    /// Writes the frame as packed RGB8 into `out` ([`Self::rgb_len`] bytes).
    pub fn write_rgb(&self, out: &mut [u8]) -> Result<(), String> {
        let enc = self.encoding.as_str();
        if let Some(c) = Compression::of_encoding(enc) {
            return c.decode_into(&self.pixels, self.width, self.height, out);
        }
        write_packed_rgb(&self.pixels, self.width, self.height, self.step, enc, out)
    }

    /// The frame as packed RGB8.
    pub fn to_rgb(&self) -> Result<Vec<u8>, String> {
        let mut out = vec![0u8; self.rgb_len()];
        self.write_rgb(&mut out)?;
        Ok(out)
    }
}

/// One pose message (`foxglove.PoseInFrame`).
#[derive(Debug, Clone, PartialEq)]
pub struct McapPose {
    pub topic: Arc<str>,
    /// The pose's timestamp, ns.
    pub t_ns: u64,
    pub log_ns: u64,
    /// The camera in the target frame, m.
    pub position: [f64; 3],
    /// R_TC as (w, x, y, z), normalised.
    pub wxyz: [f64; 4],
}

/// A message of a recording that replay understands.
#[derive(Debug, Clone, PartialEq)]
pub enum McapItem {
    Image(McapImage),
    Pose(McapPose),
}

/// Why a recording (or one message of it) could not be read.
#[derive(Debug, thiserror::Error)]
pub enum McapSourceError {
    #[error("opening {path}: {source}")]
    Open {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("reading {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is not a readable MCAP file: {source}")]
    Mcap {
        path: PathBuf,
        source: mcap::McapError,
    },
    /// A length beyond the end of the file or over the limit: the rest is lost.
    #[error("{path} is damaged: {source}")]
    Damaged { path: PathBuf, source: RecordError },
    /// One damaged chunk (bad CRC, undecodable), skipped; the reading goes on.
    #[error("{path}: {source}")]
    BadChunk { path: PathBuf, source: RecordError },
    #[error("{path}: image message {sequence} on {topic}: {why}")]
    BadImage {
        path: PathBuf,
        topic: String,
        sequence: u32,
        why: String,
    },
    #[error("{path}: pose message {sequence} on {topic}: {why}")]
    BadPose {
        path: PathBuf,
        topic: String,
        sequence: u32,
        why: String,
    },
}

impl McapSourceError {
    /// A bad message: the reading goes on after it (the other kinds end it).
    pub fn is_message(&self) -> bool {
        matches!(self, Self::BadImage { .. } | Self::BadPose { .. })
    }

    /// A bad message or a skipped chunk: the reading goes on after it.
    pub fn goes_on(&self) -> bool {
        self.is_message() || matches!(self, Self::BadChunk { .. })
    }

    fn of_records(path: &Path, e: RecordError) -> Self {
        let path = path.to_path_buf();
        match e {
            RecordError::Io(source) => Self::Io { path, source },
            RecordError::Mcap(source) => Self::Mcap { path, source },
            source @ RecordError::BadChunk { .. } => Self::BadChunk { path, source },
            source @ RecordError::BeyondEnd { .. } => Self::Damaged { path, source },
        }
    }
}

/// What a channel carries and how it is encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ChannelKind {
    ProtobufImage,
    JsonImage,
    ProtobufCompressed,
    JsonCompressed,
    JsonPose,
}

/// The image and pose messages of the MCAP file at `path`, in file order. Opening
/// fails on a missing or unreadable file; a malformed message is an `Err` item and
/// the iteration goes on; a damaged file structure ends the iteration after its
/// `Err` item. Messages of other channels are passed over.
pub fn read_mcap(path: &Path) -> Result<McapMessages, McapSourceError> {
    read_mcap_limited(path, MAX_RECORD_BYTES)
}

/// [`read_mcap`], no record (or chunk, or chunk decompressed) over `limit` bytes:
/// a length over it, or over what is left of the file, ends the reading as damaged
/// before anything is allocated for it.
pub fn read_mcap_limited(path: &Path, limit: usize) -> Result<McapMessages, McapSourceError> {
    let open = || {
        File::open(path).map_err(|source| McapSourceError::Open {
            path: path.to_path_buf(),
            source,
        })
    };
    let mut magic = [0u8; 8];
    let looks_like_mcap = open()?.read_exact(&mut magic).is_ok() && &magic == b"\x89MCAP0\r\n";
    if !looks_like_mcap {
        return Err(McapSourceError::Mcap {
            path: path.to_path_buf(),
            source: mcap::McapError::BadMagic,
        });
    }
    // Start again from the beginning: the reader checks the magic itself.
    let file = open()?;
    let len = file
        .metadata()
        .map_err(|source| McapSourceError::Io {
            path: path.to_path_buf(),
            source,
        })?
        .len();
    Ok(McapMessages {
        path: path.to_path_buf(),
        records: Records::new(file, len, limit),
        schemas: HashMap::new(),
        channels: HashMap::new(),
    })
}

/// The frames of the MCAP file at `path` converted to packed RGB8, in file order
/// (poses are passed over); errors as in [`read_mcap`].
pub fn read_mcap_frames(path: &Path) -> Result<McapFrames, McapSourceError> {
    Ok(McapFrames {
        inner: read_mcap(path)?,
    })
}

/// Iterator over the image and pose messages of one recording.
pub struct McapMessages {
    path: PathBuf,
    records: Records,
    /// schema id -> (name, encoding)
    schemas: HashMap<u16, (String, String)>,
    /// channel id -> (topic, kind) for image and pose channels only
    channels: HashMap<u16, (Arc<str>, ChannelKind)>,
}

impl Iterator for McapMessages {
    type Item = Result<McapItem, McapSourceError>;

    fn next(&mut self) -> Option<Self::Item> {
        let (path, schemas, channels) = (&self.path, &mut self.schemas, &mut self.channels);
        let item = self.records.next_with(|opcode, data| {
            let record = match mcap::parse_record(opcode, data) {
                Ok(r) => r,
                Err(source) => {
                    let path = path.clone();
                    return Some(Err(McapSourceError::Mcap { path, source }));
                }
            };
            match record {
                Record::Schema { header, .. } => {
                    schemas.insert(header.id, (header.name, header.encoding));
                    None
                }
                Record::Channel(c) => {
                    if let Some(kind) = channel_kind(schemas.get(&c.schema_id), &c.message_encoding)
                    {
                        channels.insert(c.id, (c.topic.into(), kind));
                    }
                    None
                }
                Record::Message { header, data } => {
                    let (topic, kind) = channels.get(&header.channel_id)?;
                    Some(message(path, topic, *kind, &header, &data))
                }
                _ => None,
            }
        })?;
        Some(match item {
            Ok(Ok(item)) => Ok(item),
            Ok(Err(e)) if e.goes_on() => Err(e),
            Ok(Err(e)) => {
                // A record that does not parse: the structure is broken from here.
                self.records.stop();
                Err(e)
            }
            Err(e) => Err(McapSourceError::of_records(&self.path, e)),
        })
    }
}

/// What a channel of schema `schema` (name, encoding) in `encoding` carries, if
/// replay reads it.
fn channel_kind(schema: Option<&(String, String)>, encoding: &str) -> Option<ChannelKind> {
    match (schema, encoding) {
        (Some((name, enc)), "protobuf") if name == RAW_IMAGE && enc == "protobuf" => {
            Some(ChannelKind::ProtobufImage)
        }
        (Some((name, _)), "json") if name == RAW_IMAGE => Some(ChannelKind::JsonImage),
        (Some((name, _)), "protobuf") if name == COMPRESSED_IMAGE => {
            Some(ChannelKind::ProtobufCompressed)
        }
        (Some((name, _)), "json") if name == COMPRESSED_IMAGE => Some(ChannelKind::JsonCompressed),
        (Some((name, _)), "json") if name == POSE_IN_FRAME => Some(ChannelKind::JsonPose),
        _ => None,
    }
}

/// One message of an image or pose channel, decoded.
fn message(
    path: &Path,
    topic: &Arc<str>,
    kind: ChannelKind,
    header: &mcap::records::MessageHeader,
    data: &[u8],
) -> Result<McapItem, McapSourceError> {
    let (path, topic_s, sequence) = (path.to_path_buf(), topic.to_string(), header.sequence);
    match kind {
        ChannelKind::JsonPose => decode_pose(data, topic.clone(), header.log_time)
            .map(McapItem::Pose)
            .map_err(|why| McapSourceError::BadPose {
                path,
                topic: topic_s,
                sequence,
                why,
            }),
        image => decode_image(data, image, header.log_time)
            .map(|mut img| {
                (img.topic, img.sequence) = (topic.clone(), sequence);
                McapItem::Image(img)
            })
            .map_err(|why| McapSourceError::BadImage {
                path,
                topic: topic_s,
                sequence,
                why,
            }),
    }
}

/// Iterator over the frames of one recording, converted to packed RGB8.
pub struct McapFrames {
    inner: McapMessages,
}

impl Iterator for McapFrames {
    type Item = Result<McapFrame, McapSourceError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            match self.inner.next()? {
                Ok(McapItem::Image(img)) => {
                    return Some(match img.to_rgb() {
                        Ok(rgb) => Ok(McapFrame {
                            t_ns: img.t_ns,
                            width: img.width,
                            height: img.height,
                            rgb,
                        }),
                        Err(why) => Err(McapSourceError::BadImage {
                            path: self.inner.path.clone(),
                            topic: img.topic.to_string(),
                            sequence: img.sequence,
                            why,
                        }),
                    });
                }
                Ok(McapItem::Pose(_)) | Err(McapSourceError::BadPose { .. }) => continue,
                Err(e) => return Some(Err(e)),
            }
        }
    }
}

/// An image message's time, width, height, encoding, step and pixels.
type ImageParts = (u64, u32, u32, String, u32, Vec<u8>);

/// One compressed image message: its picture kept as it is, its size from its header.
fn decode_compressed(data: &[u8], kind: ChannelKind) -> Result<ImageParts, String> {
    let (t_ns, format, pixels) = if kind == ChannelKind::JsonCompressed {
        let m: JsonCompressedImage =
            serde_json::from_slice(data).map_err(|e| format!("bad JSON: {e}"))?;
        (m.timestamp.ns(), m.format, base64_data(&m.data)?)
    } else {
        let m = CompressedImage::decode(data).map_err(|e| format!("bad protobuf: {e}"))?;
        let t = m.timestamp.as_ref().map(timestamp_ns).unwrap_or(0);
        (t, m.format, m.data)
    };
    let compression = Compression::of_format(&format)?;
    let (width, height) = compression.dimensions(&pixels)?;
    let encoding = compression.encoding().to_string();
    Ok((t_ns, width, height, encoding, 0, pixels))
}

/// The pixels of a JSON image message (base64).
fn base64_data(data: &str) -> Result<Vec<u8>, String> {
    base64::engine::general_purpose::STANDARD
        .decode(data.as_bytes())
        .map_err(|e| format!("bad base64 data: {e}"))
}

/// One image message, still in its recorded encoding, checked.
fn decode_image(data: &[u8], kind: ChannelKind, log_ns: u64) -> Result<McapImage, String> {
    let (t_ns, width, height, encoding, step, pixels) = match kind {
        ChannelKind::ProtobufCompressed | ChannelKind::JsonCompressed => {
            decode_compressed(data, kind)?
        }
        ChannelKind::JsonImage => {
            let m: JsonRawImage =
                serde_json::from_slice(data).map_err(|e| format!("bad JSON: {e}"))?;
            let px = base64_data(&m.data)?;
            (m.timestamp.ns(), m.width, m.height, m.encoding, m.step, px)
        }
        _ => {
            let m = RawImage::decode(data).map_err(|e| format!("bad protobuf: {e}"))?;
            let t = m.timestamp.as_ref().map(timestamp_ns).unwrap_or(0);
            (t, m.width, m.height, m.encoding, m.step, m.data)
        }
    };
    let image = McapImage {
        topic: Arc::from(""),
        sequence: 0,
        t_ns,
        log_ns,
        width,
        height,
        encoding,
        step,
        pixels,
    };
    image.check()?;
    Ok(image)
}

/// One pose message; the quaternion must be finite and near unit length (it is
/// normalised), the position finite.
fn decode_pose(data: &[u8], topic: Arc<str>, log_ns: u64) -> Result<McapPose, String> {
    let m: PoseInFrame = serde_json::from_slice(data).map_err(|e| format!("bad JSON: {e}"))?;
    let p = m.pose.position;
    let q = m.pose.orientation;
    let position = [p.x, p.y, p.z];
    let wxyz = [q.w, q.x, q.y, q.z];
    let norm = wxyz.iter().map(|v| v * v).sum::<f64>().sqrt();
    let finite = position.iter().all(|v| v.is_finite()) && norm.is_finite();
    if !(finite && (0.5..2.0).contains(&norm)) {
        return Err(format!(
            "not a pose: position {position:?}, quaternion {wxyz:?}"
        ));
    }
    Ok(McapPose {
        topic,
        t_ns: m.timestamp.ns(),
        log_ns,
        position,
        wxyz: wxyz.map(|v| v / norm),
    })
}

/// Bytes per pixel of an image encoding, and bytes the pixels must hold.
fn geometry(
    pixels: &[u8],
    width: u32,
    height: u32,
    step: u32,
    encoding: &str,
) -> Result<usize, String> {
    let bpp = match encoding {
        "rgb8" | "bgr8" | "8UC3" => 3,
        "mono8" | "8UC1" => 1,
        other => {
            return Err(format!(
                "unsupported image encoding `{other}` (rgb8, bgr8, mono8)"
            ))
        }
    };
    let (w, h, step) = (width as usize, height as usize, step as usize);
    let row = w.checked_mul(bpp).ok_or("width overflows")?;
    if w == 0 || h == 0 || step < row {
        return Err(format!("bad geometry {width}x{height} with step {step}"));
    }
    let need = step
        .checked_mul(h - 1)
        .and_then(|n| n.checked_add(row))
        .ok_or("size overflows")?;
    if pixels.len() < need {
        return Err(format!("{} bytes of pixels, {need} needed", pixels.len()));
    }
    Ok(bpp)
}

/// De-strides and converts `pixels` into packed RGB8 in `out` (exactly
/// `width * height * 3` bytes).
pub fn write_packed_rgb(
    pixels: &[u8],
    width: u32,
    height: u32,
    step: u32,
    encoding: &str,
    out: &mut [u8],
) -> Result<(), String> {
    let bpp = geometry(pixels, width, height, step, encoding)?;
    let (w, step) = (width as usize, step as usize);
    if out.len() != w * height as usize * 3 {
        return Err(format!(
            "destination holds {} bytes, a {width}x{height} RGB8 frame needs {}",
            out.len(),
            w * height as usize * 3
        ));
    }
    for (y, dst) in out.chunks_exact_mut(w * 3).enumerate() {
        let src = &pixels[y * step..y * step + w * bpp];
        match encoding {
            "bgr8" => dst
                .chunks_exact_mut(3)
                .zip(src.chunks_exact(3))
                .for_each(|(d, s)| {
                    d.copy_from_slice(&[s[2], s[1], s[0]]);
                }),
            "mono8" | "8UC1" => dst
                .chunks_exact_mut(3)
                .zip(src)
                .for_each(|(d, &g)| d.fill(g)),
            _ => dst.copy_from_slice(src),
        }
    }
    Ok(())
}

/// De-strides and converts `pixels` to packed RGB8.
pub fn to_packed_rgb(
    pixels: &[u8],
    width: u32,
    height: u32,
    step: u32,
    encoding: &str,
) -> Result<Vec<u8>, String> {
    geometry(pixels, width, height, step, encoding)?;
    let mut out = vec![0u8; width as usize * height as usize * 3];
    write_packed_rgb(pixels, width, height, step, encoding, &mut out)?;
    Ok(out)
}
