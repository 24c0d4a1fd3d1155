//! Bytes to MAVLink messages, with every rejected byte counted by reason.
//!
//! The `mavlink` crate's readers resynchronise silently; a link that lands a drone must
//! say *why* it is not hearing the autopilot (wrong baud rate = garbage, noisy radio =
//! CRC errors, wrong dialect = unknown ids), so the framing is done here and only the
//! checksum and payload decoding are the crate's. MAVLink 1 and 2 frames are accepted;
//! signed MAVLink 2 frames are accepted unverified (we hold no key) and counted.
//!
//! Two feeding modes: a datagram ends every frame in it (a partial frame at its end is
//! *truncated*), a stream carries a partial frame over to the next call (bounded by
//! the 280-byte maximum frame, so the carry never grows).

use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkVersion, Message};

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
const IFLAG_SIGNED: u8 = 0x01;
const SIGNATURE_LEN: usize = 13;
const V1_HEADER: usize = 6; // STX, len, seq, sys, comp, msgid
const V2_HEADER: usize = 10; // STX, len, incompat, compat, seq, sys, comp, msgid x3
const CRC_LEN: usize = 2;
/// Largest possible frame: signed MAVLink 2 with a 255-byte payload.
pub const MAX_FRAME_LEN: usize = V2_HEADER + 255 + CRC_LEN + SIGNATURE_LEN;

/// Rejections and acceptances since the link started, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ParseCounts {
    /// Frames that passed the checksum and decoded.
    pub frames: u64,
    /// Bytes skipped while looking for a start-of-frame marker.
    pub garbage_bytes: u64,
    /// Frames cut off by the end of a datagram.
    pub truncated: u64,
    /// Candidate frames whose checksum did not match.
    pub bad_crc: u64,
    /// Frames with a message id the common dialect does not know (checksum unverifiable).
    pub unknown_id: u64,
    /// Frames with a good checksum whose payload did not decode (bad enum value, oversize).
    pub bad_payload: u64,
    /// MAVLink 2 frames with incompatibility flags we do not implement.
    pub bad_flags: u64,
    /// Signed frames accepted without verifying the signature.
    pub signed_unverified: u64,
}

/// One decoded message with its sender.
#[derive(Debug, Clone)]
pub struct Received {
    /// Sender ids and sequence.
    pub header: MavHeader,
    /// Protocol version it came in.
    pub version: MavlinkVersion,
    /// The message.
    pub message: MavMessage,
}

/// What the scanner found at the start of a buffer.
// A transient return value, never stored: boxing the message would cost an allocation per frame.
#[allow(clippy::large_enum_variant)]
enum Step {
    /// A frame of this many bytes (decoded, or rejected after a good checksum).
    Frame(usize, Option<Received>),
    /// Reject this many bytes for the reason already counted.
    Skip(usize),
    /// The buffer starts with an incomplete frame.
    NeedMore,
}

/// Splits bytes into MAVLink messages.
#[derive(Debug, Default)]
pub struct Deframer {
    carry: Vec<u8>,
    counts: ParseCounts,
}

impl Deframer {
    /// An empty deframer.
    pub fn new() -> Self {
        Self::default()
    }

    /// Counts so far.
    pub fn counts(&self) -> ParseCounts {
        self.counts
    }

    /// Decodes one datagram; a frame cut off by its end is counted as truncated.
    pub fn push_datagram(&mut self, bytes: &[u8], mut sink: impl FnMut(Received)) {
        let rest = self.scan(bytes, &mut sink);
        if !rest.is_empty() {
            self.counts.truncated += 1;
        }
    }

    /// Decodes a piece of a byte stream; an incomplete frame at the end is kept for the next call.
    pub fn push_stream(&mut self, bytes: &[u8], mut sink: impl FnMut(Received)) {
        let mut carry = std::mem::take(&mut self.carry);
        carry.extend_from_slice(bytes);
        let kept = self.scan(&carry, &mut sink).len();
        carry.drain(..carry.len() - kept);
        self.carry = carry;
    }

    /// Consumes every complete frame and garbage; returns the incomplete tail.
    fn scan<'a>(&mut self, mut buf: &'a [u8], sink: &mut impl FnMut(Received)) -> &'a [u8] {
        loop {
            let Some(start) = buf.iter().position(|b| *b == STX_V1 || *b == STX_V2) else {
                self.counts.garbage_bytes += buf.len() as u64;
                return &[];
            };
            self.counts.garbage_bytes += start as u64;
            buf = &buf[start..];
            match self.step(buf) {
                Step::Frame(len, received) => {
                    if let Some(r) = received {
                        self.counts.frames += 1;
                        sink(r);
                    }
                    buf = &buf[len..];
                }
                Step::Skip(n) => {
                    self.counts.garbage_bytes += n as u64;
                    buf = &buf[n..];
                }
                Step::NeedMore => return buf,
            }
        }
    }

    /// Examines the frame candidate at `buf[0]` (a start marker).
    fn step(&mut self, buf: &[u8]) -> Step {
        let v2 = buf[0] == STX_V2;
        let header_len = if v2 { V2_HEADER } else { V1_HEADER };
        if buf.len() < header_len {
            return Step::NeedMore;
        }
        let payload_len = usize::from(buf[1]);
        let signed = v2 && buf[2] & IFLAG_SIGNED != 0;
        if v2 && buf[2] & !IFLAG_SIGNED != 0 {
            self.counts.bad_flags += 1;
            return Step::Skip(1);
        }
        let crc_at = header_len + payload_len;
        let len = crc_at + CRC_LEN + if signed { SIGNATURE_LEN } else { 0 };
        if buf.len() < len {
            return Step::NeedMore;
        }
        let (msg_id, seq, sys, comp) = if v2 {
            (
                u32::from_le_bytes([buf[7], buf[8], buf[9], 0]),
                buf[4],
                buf[5],
                buf[6],
            )
        } else {
            (u32::from(buf[5]), buf[2], buf[3], buf[4])
        };
        if MavMessage::default_message_from_id(msg_id).is_none() {
            // Without the id's CRC_EXTRA the checksum cannot be checked, so this may
            // be noise that looks like a header: resynchronise from the next byte.
            self.counts.unknown_id += 1;
            return Step::Skip(1);
        }
        let crc = mavlink::calculate_crc(&buf[1..crc_at], MavMessage::extra_crc(msg_id));
        if crc != u16::from_le_bytes([buf[crc_at], buf[crc_at + 1]]) {
            self.counts.bad_crc += 1;
            return Step::Skip(1);
        }
        if signed {
            self.counts.signed_unverified += 1;
        }
        let version = if v2 {
            MavlinkVersion::V2
        } else {
            MavlinkVersion::V1
        };
        match MavMessage::parse(version, msg_id, &buf[header_len..crc_at]) {
            Ok(message) => Step::Frame(
                len,
                Some(Received {
                    header: MavHeader {
                        system_id: u32::from(sys),
                        component_id: comp,
                        sequence: seq,
                    },
                    version,
                    message,
                }),
            ),
            Err(_) => {
                self.counts.bad_payload += 1;
                Step::Frame(len, None)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::HEARTBEAT_DATA;
    use mavlink::MAVLinkV2MessageRaw;

    fn heartbeat_frame(seq: u8) -> Vec<u8> {
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message(
            MavHeader {
                system_id: 1,
                component_id: 1,
                sequence: seq,
            },
            &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
        );
        raw.raw_bytes().to_vec()
    }

    fn collect(d: &mut Deframer, bytes: &[u8], stream: bool) -> Vec<Received> {
        let mut out = Vec::new();
        if stream {
            d.push_stream(bytes, |r| out.push(r));
        } else {
            d.push_datagram(bytes, |r| out.push(r));
        }
        out
    }

    #[test]
    fn frames_between_garbage_are_found_and_garbage_counted() {
        let mut bytes = vec![0x00, 0x11, 0x22];
        bytes.extend(heartbeat_frame(7));
        bytes.extend([0x33, 0x44]);
        bytes.extend(heartbeat_frame(8));
        let mut d = Deframer::new();
        let got = collect(&mut d, &bytes, false);
        assert_eq!(got.len(), 2);
        assert_eq!(got[0].header.sequence, 7);
        assert_eq!(got[1].header.sequence, 8);
        assert_eq!(d.counts().garbage_bytes, 5);
        assert_eq!(d.counts().frames, 2);
    }

    #[test]
    fn corrupted_byte_is_a_crc_error() {
        let mut frame = heartbeat_frame(0);
        frame[12] ^= 0x40;
        let mut d = Deframer::new();
        assert!(collect(&mut d, &frame, false).is_empty());
        assert_eq!(d.counts().bad_crc, 1);
    }

    #[test]
    fn cut_datagram_is_truncated_but_cut_stream_waits() {
        let frame = heartbeat_frame(0);
        let mut d = Deframer::new();
        assert!(collect(&mut d, &frame[..frame.len() - 3], false).is_empty());
        assert_eq!(d.counts().truncated, 1);

        let mut s = Deframer::new();
        assert!(collect(&mut s, &frame[..5], true).is_empty());
        assert_eq!(collect(&mut s, &frame[5..], true).len(), 1);
        assert_eq!(s.counts().truncated, 0);
        assert_eq!(s.counts().garbage_bytes, 0);
    }

    #[test]
    fn unknown_id_is_counted() {
        let mut frame = heartbeat_frame(0);
        frame[7] = 0xEE; // message id 0xEEEE is not in common
        frame[8] = 0xEE;
        let mut d = Deframer::new();
        assert!(collect(&mut d, &frame, false).is_empty());
        assert_eq!(d.counts().unknown_id, 1);
    }

    #[test]
    fn unknown_incompat_flags_are_refused() {
        let mut frame = heartbeat_frame(0);
        frame[2] = 0x04;
        let mut d = Deframer::new();
        assert!(collect(&mut d, &frame, false).is_empty());
        assert_eq!(d.counts().bad_flags, 1);
    }
}
