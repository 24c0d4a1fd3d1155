//! The Foxglove message schemas the recorder writes and the MCAP reader understands.
//!
//! Images are `foxglove.RawImage` in protobuf: the pixels travel as raw bytes (JSON
//! would need base64, a third larger and slow to parse for Foxglove at 30 fps). The
//! schema is the protobuf FileDescriptorSet of Foxglove's published `RawImage.proto`,
//! built here field by field with prost-types. Poses are `foxglove.PoseInFrame` in JSON
//! with Foxglove's JSON schema: small, readable with any tool, and plotted directly.
//! The reader also accepts JSON RawImages (base64 data) written by other tools, and
//! `foxglove.CompressedImage` (JPEG or PNG; protobuf or JSON), what a camera driver
//! that passes MJPG through records.

use prost::Message as _;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet};
use serde::{Deserialize, Serialize};

pub const RAW_IMAGE: &str = "foxglove.RawImage";
pub const POSE_IN_FRAME: &str = "foxglove.PoseInFrame";
pub const COMPRESSED_IMAGE: &str = "foxglove.CompressedImage";

/// `foxglove.RawImage` (field numbers of Foxglove's RawImage.proto).
#[derive(Clone, PartialEq, prost::Message)]
pub struct RawImage {
    #[prost(message, optional, tag = "1")]
    pub timestamp: Option<prost_types::Timestamp>,
    #[prost(string, tag = "7")]
    pub frame_id: String,
    #[prost(fixed32, tag = "2")]
    pub width: u32,
    #[prost(fixed32, tag = "3")]
    pub height: u32,
    #[prost(string, tag = "4")]
    pub encoding: String,
    #[prost(fixed32, tag = "5")]
    pub step: u32,
    #[prost(bytes = "vec", tag = "6")]
    pub data: Vec<u8>,
}

/// `foxglove.CompressedImage` (field numbers of Foxglove's CompressedImage.proto):
/// `format` is `jpeg`, `png`, `webp` or `avif`; replay reads the first two.
#[derive(Clone, PartialEq, prost::Message)]
pub struct CompressedImage {
    #[prost(message, optional, tag = "1")]
    pub timestamp: Option<prost_types::Timestamp>,
    #[prost(string, tag = "4")]
    pub frame_id: String,
    #[prost(bytes = "vec", tag = "2")]
    pub data: Vec<u8>,
    #[prost(string, tag = "3")]
    pub format: String,
}

/// Protobuf field number of `RawImage.data`.
const DATA_FIELD: u32 = 6;

fn field(name: &str, number: i32, ty: Type, type_name: Option<&str>) -> FieldDescriptorProto {
    FieldDescriptorProto {
        name: Some(name.into()),
        number: Some(number),
        label: Some(Label::Optional as i32),
        r#type: Some(ty as i32),
        type_name: type_name.map(Into::into),
        json_name: Some(name.into()),
        ..Default::default()
    }
}

/// The serialized FileDescriptorSet of `foxglove.RawImage` (with its Timestamp import):
/// the MCAP schema data of a protobuf channel.
pub fn raw_image_descriptor_set() -> Vec<u8> {
    let timestamp = FileDescriptorProto {
        name: Some("google/protobuf/timestamp.proto".into()),
        package: Some("google.protobuf".into()),
        message_type: vec![DescriptorProto {
            name: Some("Timestamp".into()),
            field: vec![
                field("seconds", 1, Type::Int64, None),
                field("nanos", 2, Type::Int32, None),
            ],
            ..Default::default()
        }],
        syntax: Some("proto3".into()),
        ..Default::default()
    };
    let raw_image = FileDescriptorProto {
        name: Some("foxglove/RawImage.proto".into()),
        package: Some("foxglove".into()),
        dependency: vec!["google/protobuf/timestamp.proto".into()],
        message_type: vec![DescriptorProto {
            name: Some("RawImage".into()),
            field: vec![
                field(
                    "timestamp",
                    1,
                    Type::Message,
                    Some(".google.protobuf.Timestamp"),
                ),
                field("frame_id", 7, Type::String, None),
                field("width", 2, Type::Fixed32, None),
                field("height", 3, Type::Fixed32, None),
                field("encoding", 4, Type::String, None),
                field("step", 5, Type::Fixed32, None),
                field("data", DATA_FIELD as i32, Type::Bytes, None),
            ],
            ..Default::default()
        }],
        syntax: Some("proto3".into()),
        ..Default::default()
    };
    FileDescriptorSet {
        file: vec![timestamp, raw_image],
    }
    .encode_to_vec()
}

/// A protobuf Timestamp of `t_ns`.
pub fn timestamp(t_ns: u64) -> prost_types::Timestamp {
    prost_types::Timestamp {
        seconds: (t_ns / 1_000_000_000) as i64,
        nanos: (t_ns % 1_000_000_000) as i32,
    }
}

/// ns of a protobuf Timestamp (0 for a negative one).
pub fn timestamp_ns(t: &prost_types::Timestamp) -> u64 {
    if t.seconds < 0 || t.nanos < 0 {
        return 0;
    }
    (t.seconds as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(t.nanos as u64)
}

/// Encodes a RawImage into `out` (cleared), pixels copied once from `data`: the fields
/// but `data` go through prost, then `data` is appended as field 6 (protobuf fields
/// may come in any order), so no intermediate copy of the frame is made.
pub fn encode_raw_image(header: &RawImage, data: &[u8], out: &mut Vec<u8>) {
    out.clear();
    out.reserve(data.len() + 128);
    // Encoding into a Vec cannot run out of space.
    let _ = header.encode(out);
    prost::encoding::encode_key(DATA_FIELD, prost::encoding::WireType::LengthDelimited, out);
    prost::encoding::encode_varint(data.len() as u64, out);
    out.extend_from_slice(data);
}

/// Foxglove's JSON `time`: seconds and nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    pub sec: u64,
    pub nsec: u32,
}

impl Time {
    pub fn from_ns(t_ns: u64) -> Self {
        Time {
            sec: t_ns / 1_000_000_000,
            nsec: (t_ns % 1_000_000_000) as u32,
        }
    }

    pub fn ns(&self) -> u64 {
        self.sec
            .saturating_mul(1_000_000_000)
            .saturating_add(u64::from(self.nsec))
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Vector3,
    pub orientation: Quaternion,
}

/// `foxglove.PoseInFrame`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseInFrame {
    pub timestamp: Time,
    pub frame_id: String,
    pub pose: Pose,
}

impl PoseInFrame {
    /// The camera pose in the target frame: position (m) and R_TC as (w, x, y, z).
    pub fn camera_in_target(t_ns: u64, position: [f64; 3], wxyz: [f64; 4]) -> Self {
        PoseInFrame {
            timestamp: Time::from_ns(t_ns),
            frame_id: "target".into(),
            pose: Pose {
                position: Vector3 {
                    x: position[0],
                    y: position[1],
                    z: position[2],
                },
                orientation: Quaternion {
                    w: wxyz[0],
                    x: wxyz[1],
                    y: wxyz[2],
                    z: wxyz[3],
                },
            },
        }
    }
}

/// Foxglove's JSON schema of `foxglove.PoseInFrame`.
pub const POSE_IN_FRAME_SCHEMA: &str = r#"{
  "title": "foxglove.PoseInFrame",
  "description": "A timestamped pose for an object or reference frame in 3D space",
  "$comment": "Generated by https://github.com/foxglove/schemas",
  "type": "object",
  "properties": {
    "timestamp": {
      "type": "object", "title": "time", "description": "Timestamp of pose",
      "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}
      }
    },
    "frame_id": {"type": "string", "description": "Frame of reference for pose position and orientation"},
    "pose": {
      "title": "foxglove.Pose", "description": "Pose in 3D space", "type": "object",
      "properties": {
        "position": {
          "title": "foxglove.Vector3", "description": "Point denoting position in 3D space", "type": "object",
          "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}
        },
        "orientation": {
          "title": "foxglove.Quaternion", "description": "Quaternion denoting orientation in 3D space", "type": "object",
          "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}
        }
      }
    }
  }
}"#;

/// A JSON RawImage as other tools write it (`data` in base64).
#[derive(Debug, Clone, Deserialize)]
pub struct JsonRawImage {
    pub timestamp: Time,
    pub width: u32,
    pub height: u32,
    pub encoding: String,
    pub step: u32,
    pub data: String,
}

/// `foxglove.CompressedImage` in JSON: the data base64-encoded.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct JsonCompressedImage {
    pub timestamp: Time,
    #[serde(default)]
    pub frame_id: String,
    pub format: String,
    pub data: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_images_round_trip_through_prost_and_the_schema_parses() {
        let header = RawImage {
            timestamp: Some(timestamp(12_345_678_901)),
            frame_id: "camera".into(),
            width: 2,
            height: 1,
            encoding: "rgb8".into(),
            step: 6,
            data: Vec::new(),
        };
        let mut buf = Vec::new();
        encode_raw_image(&header, &[1, 2, 3, 4, 5, 6], &mut buf);
        let back = RawImage::decode(&buf[..]).unwrap();
        assert_eq!(back.data, vec![1, 2, 3, 4, 5, 6]);
        assert_eq!(
            timestamp_ns(back.timestamp.as_ref().unwrap()),
            12_345_678_901
        );
        assert_eq!((back.width, back.height, back.step), (2, 1, 6));
        assert_eq!(back.encoding, "rgb8");

        let set = FileDescriptorSet::decode(&raw_image_descriptor_set()[..]).unwrap();
        let msg = &set.file[1].message_type[0];
        assert_eq!(set.file[1].package.as_deref(), Some("foxglove"));
        assert_eq!(msg.name.as_deref(), Some("RawImage"));
        let data = msg
            .field
            .iter()
            .find(|f| f.name.as_deref() == Some("data"))
            .unwrap();
        assert_eq!(data.number, Some(6));
    }

    #[test]
    fn poses_serialise_in_foxglove_layout() {
        let p = PoseInFrame::camera_in_target(1_500_000_000, [0.1, 0.2, 0.5], [1.0, 0.0, 0.0, 0.0]);
        let v: serde_json::Value = serde_json::to_value(&p).unwrap();
        assert_eq!(v["timestamp"]["sec"], 1);
        assert_eq!(v["timestamp"]["nsec"], 500_000_000);
        assert_eq!(v["pose"]["orientation"]["w"], 1.0);
        assert_eq!(v["frame_id"], "target");
        let schema: serde_json::Value = serde_json::from_str(POSE_IN_FRAME_SCHEMA).unwrap();
        assert_eq!(schema["title"], "foxglove.PoseInFrame");
    }
}
