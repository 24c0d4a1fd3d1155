//! Lines out of a byte stream (gpsd's JSON, NMEA over TCP or a serial port), with a
//! bound: a peer that never sends a newline cannot make the buffer grow without end.

/// Splits a stream into `\n`-terminated lines (a trailing `\r` is removed).
#[derive(Debug, Clone)]
pub struct LineBuffer {
    buf: Vec<u8>,
    max_line: usize,
    /// Set while the bytes of an over-long line are being thrown away.
    skipping: bool,
    /// Over-long lines dropped so far.
    pub oversized: u64,
}

impl LineBuffer {
    /// Lines longer than `max_line` bytes are dropped (and counted).
    pub fn new(max_line: usize) -> Self {
        Self {
            buf: Vec::with_capacity(max_line.min(4096)),
            max_line,
            skipping: false,
            oversized: 0,
        }
    }

    /// Takes the bytes read; hands every complete line to `line`.
    pub fn push(&mut self, mut bytes: &[u8], mut line: impl FnMut(&[u8])) {
        while let Some(i) = bytes.iter().position(|&b| b == b'\n') {
            if !self.skipping && self.buf.len() + i <= self.max_line {
                self.buf.extend_from_slice(&bytes[..i]);
                let mut l = self.buf.as_slice();
                if let [rest @ .., b'\r'] = l {
                    l = rest;
                }
                if !l.is_empty() {
                    line(l);
                }
            } else if !self.skipping {
                self.oversized += 1;
            }
            self.buf.clear();
            self.skipping = false;
            bytes = &bytes[i + 1..];
        }
        if self.skipping {
            return;
        }
        if self.buf.len() + bytes.len() > self.max_line {
            self.oversized += 1;
            self.buf.clear();
            self.skipping = true;
        } else {
            self.buf.extend_from_slice(bytes);
        }
    }

    /// Forgets a partial line (the stream was closed and opened again).
    pub fn reset(&mut self) {
        self.buf.clear();
        self.skipping = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn lines(b: &mut LineBuffer, chunks: &[&[u8]]) -> Vec<Vec<u8>> {
        let mut out = Vec::new();
        for c in chunks {
            b.push(c, |l| out.push(l.to_vec()));
        }
        out
    }

    #[test]
    fn lines_split_across_reads_and_crlf_are_whole() {
        let mut b = LineBuffer::new(100);
        let out = lines(&mut b, &[b"$GPGGA,1", b"23\r\n$GPRMC", b",x\n\n", b"tail"]);
        assert_eq!(out, vec![b"$GPGGA,123".to_vec(), b"$GPRMC,x".to_vec()]);
    }

    #[test]
    fn an_endless_line_is_dropped_once_and_the_next_one_kept() {
        let mut b = LineBuffer::new(8);
        let out = lines(&mut b, &[b"0123456", b"789abc", b"def\nok\n"]);
        assert_eq!(out, vec![b"ok".to_vec()]);
        assert_eq!(b.oversized, 1);
        let out = lines(&mut b, &[b"0123456789\nfine\n"]);
        assert_eq!(out, vec![b"fine".to_vec()]);
        assert_eq!(b.oversized, 2);
    }

    proptest! {
        #[test]
        fn any_chunking_gives_the_same_lines(text in "[a-z\n]{0,200}", cut in proptest::collection::vec(0usize..200, 0..8)) {
            let bytes = text.as_bytes();
            let mut whole = LineBuffer::new(1000);
            let expect = lines(&mut whole, &[bytes]);
            let mut cuts: Vec<usize> = cut.into_iter().map(|c| c.min(bytes.len())).collect();
            cuts.sort();
            let mut parts = Vec::new();
            let mut at = 0;
            for c in cuts { parts.push(&bytes[at..c]); at = c; }
            parts.push(&bytes[at..]);
            let mut b = LineBuffer::new(1000);
            prop_assert_eq!(lines(&mut b, &parts), expect);
        }
    }
}
