//! Reading camera frames back out of an MCAP file (for replay).
//!
//! The file is streamed with mcap's sans-io `LinearReader`: memory stays at one chunk
//! however long the recording, and chunks are decompressed as they come (lz4, zstd).
//! Every channel whose schema is `foxglove.RawImage` is an image channel, protobuf (as
//! `record` writes) or JSON with base64 data (as other tools write). Frames come out as
//! packed RGB8 (rows de-strided; bgr8 and mono8 converted) in file order, with the
//! image's own timestamp (the capture time) as `t_ns`.

use crate::foxglove::{timestamp_ns, JsonRawImage, RawImage, RAW_IMAGE};
use base64::Engine as _;
use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader};
use prost::Message as _;
use std::collections::HashMap;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

/// One frame of a recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct McapFrame {
    /// The image's timestamp (its capture time), ns.
    pub t_ns: u64,
    pub width: u32,
    pub height: u32,
    /// Packed RGB8, `width * height * 3` bytes.
    pub rgb: Vec<u8>,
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
    #[error("{path}: image message {sequence} on {topic}: {why}")]
    BadImage {
        path: PathBuf,
        topic: String,
        sequence: u32,
        why: String,
    },
}

/// How an image channel's messages are encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ImageEncoding {
    Protobuf,
    Json,
}

/// The frames of the MCAP file at `path`, in file order. Opening fails on a missing or
/// unreadable file; a malformed message is an `Err` item and the iteration goes on; a
/// damaged file structure ends the iteration after its `Err` item.
pub fn read_mcap_frames(path: &Path) -> Result<McapFrames, McapSourceError> {
    let mut file = File::open(path).map_err(|source| McapSourceError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    let mut magic = [0u8; 8];
    let looks_like_mcap = file.read_exact(&mut magic).is_ok() && &magic == b"\x89MCAP0\r\n";
    if !looks_like_mcap {
        return Err(McapSourceError::Mcap {
            path: path.to_path_buf(),
            source: mcap::McapError::BadMagic,
        });
    }
    // Start again from the beginning: the reader checks the magic itself.
    let file = File::open(path).map_err(|source| McapSourceError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(McapFrames {
        path: path.to_path_buf(),
        file,
        reader: LinearReader::new(),
        schemas: HashMap::new(),
        channels: HashMap::new(),
        done: false,
    })
}

/// Iterator over the frames of one recording.
pub struct McapFrames {
    path: PathBuf,
    file: File,
    reader: LinearReader,
    /// schema id -> (name, encoding)
    schemas: HashMap<u16, (String, String)>,
    /// channel id -> (topic, encoding) for image channels only
    channels: HashMap<u16, (String, ImageEncoding)>,
    done: bool,
}

impl Iterator for McapFrames {
    type Item = Result<McapFrame, McapSourceError>;

    fn next(&mut self) -> Option<Self::Item> {
        while !self.done {
            let event = match self.reader.next_event()? {
                Ok(e) => e,
                Err(source) => {
                    self.done = true;
                    return Some(Err(McapSourceError::Mcap {
                        path: self.path.clone(),
                        source,
                    }));
                }
            };
            match event {
                LinearReadEvent::ReadRequest(need) => {
                    match self.file.read(self.reader.insert(need)) {
                        Ok(n) => self.reader.notify_read(n),
                        Err(source) => {
                            self.done = true;
                            return Some(Err(McapSourceError::Io {
                                path: self.path.clone(),
                                source,
                            }));
                        }
                    }
                }
                LinearReadEvent::Record { opcode, data } => {
                    let record = match mcap::parse_record(opcode, data) {
                        Ok(r) => r,
                        Err(source) => {
                            self.done = true;
                            return Some(Err(McapSourceError::Mcap {
                                path: self.path.clone(),
                                source,
                            }));
                        }
                    };
                    match record {
                        Record::Schema { header, .. } => {
                            self.schemas
                                .insert(header.id, (header.name, header.encoding));
                        }
                        Record::Channel(c) => {
                            let schema = self.schemas.get(&c.schema_id);
                            let encoding = match (schema, c.message_encoding.as_str()) {
                                (Some((name, enc)), "protobuf")
                                    if name == RAW_IMAGE && enc == "protobuf" =>
                                {
                                    Some(ImageEncoding::Protobuf)
                                }
                                (Some((name, _)), "json") if name == RAW_IMAGE => {
                                    Some(ImageEncoding::Json)
                                }
                                _ => None,
                            };
                            if let Some(enc) = encoding {
                                self.channels.insert(c.id, (c.topic, enc));
                            }
                        }
                        Record::Message { header, data } => {
                            if let Some((topic, enc)) = self.channels.get(&header.channel_id) {
                                let bad = |why: String| McapSourceError::BadImage {
                                    path: self.path.clone(),
                                    topic: topic.clone(),
                                    sequence: header.sequence,
                                    why,
                                };
                                return Some(decode_image(&data, *enc).map_err(bad));
                            }
                        }
                        _ => {}
                    }
                }
            }
        }
        None
    }
}

/// One image message -> a packed RGB8 frame.
fn decode_image(data: &[u8], enc: ImageEncoding) -> Result<McapFrame, String> {
    let (t_ns, width, height, encoding, step, pixels) = match enc {
        ImageEncoding::Protobuf => {
            let m = RawImage::decode(data).map_err(|e| format!("bad protobuf: {e}"))?;
            let t = m.timestamp.as_ref().map(timestamp_ns).unwrap_or(0);
            (t, m.width, m.height, m.encoding, m.step, m.data)
        }
        ImageEncoding::Json => {
            let m: JsonRawImage =
                serde_json::from_slice(data).map_err(|e| format!("bad JSON: {e}"))?;
            let px = base64::engine::general_purpose::STANDARD
                .decode(m.data.as_bytes())
                .map_err(|e| format!("bad base64 data: {e}"))?;
            (m.timestamp.ns(), m.width, m.height, m.encoding, m.step, px)
        }
    };
    let rgb = to_packed_rgb(&pixels, width, height, step, &encoding)?;
    Ok(McapFrame {
        t_ns,
        width,
        height,
        rgb,
    })
}

/// De-strides and converts `pixels` to packed RGB8.
pub fn to_packed_rgb(
    pixels: &[u8],
    width: u32,
    height: u32,
    step: u32,
    encoding: &str,
) -> Result<Vec<u8>, String> {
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
    let mut out = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        let r = &pixels[y * step..y * step + row];
        match encoding {
            "bgr8" => r
                .chunks_exact(3)
                .for_each(|p| out.extend_from_slice(&[p[2], p[1], p[0]])),
            "mono8" | "8UC1" => r.iter().for_each(|&g| out.extend_from_slice(&[g, g, g])),
            _ => out.extend_from_slice(r),
        }
    }
    Ok(out)
}
