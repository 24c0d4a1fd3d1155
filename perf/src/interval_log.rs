//! HdrHistogram interval logs: one tagged, compressed histogram per stage per interval.
//!
//! The format is the one of the Java `HistogramLogWriter` (and `HistogramLogProcessor`,
//! HdrHistogram's plotter), written and parsed with the hdrhistogram crate's
//! `serialization::interval_log`, so a log of `perf monitor` can be read by any
//! HdrHistogram tool as well as by `perf report`. Values are nanoseconds. Interval
//! start stamps are seconds since the log's BaseTime (the wall-clock start of the
//! recording), so they read as "seconds into the run".

use hdrhistogram::serialization::interval_log::{
    IntervalLogIterator, IntervalLogWriterBuilder, LogEntry, Tag,
};
use hdrhistogram::serialization::{Deserializer, V2DeflateSerializer};
use hdrhistogram::Histogram;
use std::collections::BTreeMap;
use std::io::{self, Write};
use std::time::{Duration, SystemTime};

use base64::Engine as _;

/// Why a log could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("i/o error on the interval log: {0}")]
    Io(#[from] io::Error),
    #[error("tag `{0}` is not allowed in an interval log (no spaces, commas or line breaks)")]
    BadTag(String),
    #[error("could not serialize a histogram: {0}")]
    Serialize(String),
    #[error("the interval log is malformed at byte {offset}")]
    Parse { offset: usize },
    #[error("interval {index} (starting {start_s:.3} s) holds a corrupt histogram: {why}")]
    CorruptHistogram {
        index: usize,
        start_s: f64,
        why: String,
    },
}

/// Writes an interval log to `W` (a file, usually).
pub struct IntervalLog<W: Write> {
    out: W,
    serializer: V2DeflateSerializer,
}

impl<W: Write> IntervalLog<W> {
    /// Starts a log: format comments, `StartTime` and `BaseTime` (both `start`), and the
    /// column legend line the Java tools expect.
    pub fn create(mut out: W, start: SystemTime, comment: &str) -> Result<Self, LogError> {
        let mut serializer = V2DeflateSerializer::new();
        {
            let mut b = IntervalLogWriterBuilder::new();
            b.add_comment("[Histogram log format version 1.3]")
                .add_comment("[Values are nanoseconds; tags name the pipeline stage]");
            for line in comment.lines() {
                b.add_comment(line);
            }
            b.with_start_time(start).with_base_time(start);
            b.begin_log_with(&mut out, &mut serializer)?;
        }
        out.write_all(
            b"\"StartTimestamp\",\"Interval_Length\",\"Interval_Max\",\"Interval_Compressed_Histogram\"\n",
        )?;
        Ok(Self { out, serializer })
    }

    /// Appends one interval histogram, `start` being its offset from the log's start.
    pub fn write(
        &mut self,
        tag: &str,
        h: &Histogram<u64>,
        start: Duration,
        duration: Duration,
    ) -> Result<(), LogError> {
        let tag_ok = Tag::new(tag).filter(|_| !tag.is_empty() && !tag.contains('='));
        let Some(tag) = tag_ok else {
            return Err(LogError::BadTag(tag.to_string()));
        };
        // A bare builder writes no header lines, only hands out a writer for this line.
        let mut w =
            IntervalLogWriterBuilder::new().begin_log_with(&mut self.out, &mut self.serializer)?;
        w.write_histogram(h, start, duration, Some(tag))
            .map_err(|e| LogError::Serialize(e.to_string()))
    }

    /// Appends a comment line (e.g. the summary at the end of a run).
    pub fn comment(&mut self, text: &str) -> Result<(), LogError> {
        for line in text.lines() {
            writeln!(self.out, "#{line}")?;
        }
        Ok(())
    }

    pub fn flush(&mut self) -> Result<(), LogError> {
        self.out.flush()?;
        Ok(())
    }

    /// The underlying writer (tests read back what was written).
    pub fn into_inner(self) -> W {
        self.out
    }
}

/// One decoded interval of a log.
#[derive(Debug, Clone)]
pub struct LogInterval {
    pub tag: Option<String>,
    /// Start, as written (offset from BaseTime when the log has one).
    pub start: Duration,
    pub duration: Duration,
    pub histogram: Histogram<u64>,
}

/// A whole parsed log.
#[derive(Debug, Clone, Default)]
pub struct LogContents {
    /// StartTime header (seconds since the Unix epoch), if present.
    pub start_time: Option<Duration>,
    /// BaseTime header, if present.
    pub base_time: Option<Duration>,
    pub intervals: Vec<LogInterval>,
    /// True when the last line was cut short (the writer was killed) and was skipped.
    pub truncated_tail: bool,
}

impl LogContents {
    /// The distinct tags in order of first appearance (`None` for untagged intervals).
    pub fn tags(&self) -> Vec<Option<String>> {
        let mut out: Vec<Option<String>> = Vec::new();
        for i in &self.intervals {
            if !out.contains(&i.tag) {
                out.push(i.tag.clone());
            }
        }
        out
    }

    /// All intervals of `tag` added together: the distribution of the whole run.
    pub fn merged(&self, tag: Option<&str>) -> Option<Histogram<u64>> {
        let mut it = self.intervals.iter().filter(|i| i.tag.as_deref() == tag);
        let mut total = it.next()?.histogram.clone();
        for i in it {
            // `add` grows an auto-resizing histogram; it fails only when `total` cannot
            // hold the value range, which deserialized histograms of one log never exceed.
            let _ = total.add(&i.histogram);
        }
        Some(total)
    }

    /// Merged histogram of every tag, by tag.
    pub fn merged_by_tag(&self) -> BTreeMap<Option<String>, Histogram<u64>> {
        self.tags()
            .into_iter()
            .filter_map(|t| self.merged(t.as_deref()).map(|h| (t, h)))
            .collect()
    }
}

/// Parses a whole interval log. A final line without its newline (a log whose writer
/// was killed mid-line) is skipped and reported in `truncated_tail`; any other damage is
/// an error naming where it is.
pub fn parse(bytes: &[u8]) -> Result<LogContents, LogError> {
    let mut contents = LogContents::default();
    let body = match bytes.iter().rposition(|&b| b == b'\n') {
        Some(last_nl) => {
            contents.truncated_tail = last_nl + 1 < bytes.len();
            &bytes[..=last_nl]
        }
        None => {
            contents.truncated_tail = !bytes.is_empty();
            &bytes[..0]
        }
    };
    let mut deserializer = Deserializer::new();
    for entry in IntervalLogIterator::new(body) {
        match entry.map_err(|e| match e {
            hdrhistogram::serialization::interval_log::LogIteratorError::ParseError { offset } => {
                LogError::Parse { offset }
            }
        })? {
            LogEntry::StartTime(t) => contents.start_time = Some(t),
            LogEntry::BaseTime(t) => contents.base_time = Some(t),
            LogEntry::Interval(ih) => {
                let index = contents.intervals.len();
                let corrupt = |why: String| LogError::CorruptHistogram {
                    index,
                    start_s: ih.start_timestamp().as_secs_f64(),
                    why,
                };
                let raw = base64::engine::general_purpose::STANDARD
                    .decode(ih.encoded_histogram())
                    .map_err(|e| corrupt(format!("bad base64: {e}")))?;
                let histogram: Histogram<u64> = deserializer
                    .deserialize(&mut io::Cursor::new(&raw))
                    .map_err(|e| corrupt(format!("{e:?}")))?;
                contents.intervals.push(LogInterval {
                    tag: ih.tag().map(|t| t.as_str().to_string()),
                    start: ih.start_timestamp(),
                    duration: ih.duration(),
                    histogram,
                });
            }
        }
    }
    Ok(contents)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::latency::{new_histogram, record};

    fn hist(values_us: &[u64]) -> Histogram<u64> {
        let mut h = new_histogram();
        for v in values_us {
            record(&mut h, v * 1_000);
        }
        h
    }

    #[test]
    fn a_written_log_reads_back_with_the_same_distributions() {
        let start = SystemTime::UNIX_EPOCH + Duration::from_secs(1_765_000_000);
        let mut log = IntervalLog::create(Vec::new(), start, "test run\nsecond line").unwrap();
        let a1 = hist(&[100, 200, 300]);
        let b1 = hist(&[5_000]);
        let a2 = hist(&[400, 10_000]);
        log.write(
            "capture_to_pose",
            &a1,
            Duration::ZERO,
            Duration::from_secs(1),
        )
        .unwrap();
        log.write("estimation", &b1, Duration::ZERO, Duration::from_secs(1))
            .unwrap();
        log.write(
            "capture_to_pose",
            &a2,
            Duration::from_secs(1),
            Duration::from_secs(1),
        )
        .unwrap();
        log.comment("the end").unwrap();
        let bytes = log.into_inner();
        let text = String::from_utf8(bytes.clone()).unwrap();
        assert!(text.starts_with("#[Histogram log format version 1.3]\n"));
        assert!(text.contains("#test run\n#second line\n"));
        assert!(text.contains("#[BaseTime: 1765000000.000 (seconds since epoch)]\n"));

        let c = parse(&bytes).unwrap();
        assert!(!c.truncated_tail);
        assert_eq!(c.base_time, Some(Duration::from_secs(1_765_000_000)));
        assert_eq!(c.intervals.len(), 3);
        assert_eq!(c.intervals[2].start, Duration::from_secs(1));
        assert_eq!(
            c.tags(),
            vec![
                Some("capture_to_pose".to_string()),
                Some("estimation".to_string())
            ]
        );
        let m = c.merged(Some("capture_to_pose")).unwrap();
        assert_eq!(m.len(), 5);
        // Max of the run is 10 ms; the median of 100,200,300,400,10000 us is 300 us.
        assert!((m.max() as f64 - 10_000_000.0).abs() < 10_000.0);
        assert!((m.value_at_quantile(0.5) as f64 - 300_000.0).abs() < 1_000.0);
        assert_eq!(c.merged(Some("estimation")).unwrap().len(), 1);
        assert!(c.merged(Some("nope")).is_none());
    }

    #[test]
    fn bad_tags_are_refused() {
        let mut log = IntervalLog::create(Vec::new(), SystemTime::now(), "").unwrap();
        let h = hist(&[1]);
        for bad in ["a b", "a,b", "", "a=b", "a\nb"] {
            assert!(matches!(
                log.write(bad, &h, Duration::ZERO, Duration::from_secs(1)),
                Err(LogError::BadTag(_))
            ));
        }
    }

    #[test]
    fn a_cut_last_line_is_skipped_and_damage_is_reported() {
        let mut log = IntervalLog::create(Vec::new(), SystemTime::now(), "").unwrap();
        let h = hist(&[1, 2, 3]);
        log.write("t", &h, Duration::ZERO, Duration::from_secs(1))
            .unwrap();
        log.write("t", &h, Duration::from_secs(1), Duration::from_secs(1))
            .unwrap();
        let bytes = log.into_inner();
        let cut = &bytes[..bytes.len() - 10];
        let c = parse(cut).unwrap();
        assert!(c.truncated_tail);
        assert_eq!(c.intervals.len(), 1);

        // A histogram whose payload was damaged in the middle of the file.
        let text = String::from_utf8(bytes).unwrap();
        let first = text.lines().find(|l| l.starts_with("Tag=t,")).unwrap();
        let encoded = first.rsplit(',').next().unwrap();
        let damaged = text.replacen(encoded, "AAAAAAAAAAAA", 1);
        assert!(matches!(
            parse(damaged.as_bytes()),
            Err(LogError::CorruptHistogram { index: 0, .. })
        ));
        assert!(matches!(
            parse(b"garbage line\n"),
            Err(LogError::Parse { offset: 0 })
        ));
        assert!(parse(b"").unwrap().intervals.is_empty());
    }
}
