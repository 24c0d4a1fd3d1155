//! Latency measurement of the ground station: per-stage latency histograms from the pose
//! messages' stage stamps, the live monitor, interval logs, the percentile plot, and the
//! IPC hop used by the benchmarks.
pub mod accuracy; // live pose error against the reference poses
pub mod display; // the monitor's per-interval table and final summary
pub mod hop; // one frame hop over iceoryx2 (zero-copy) or a unix socket (benches)
pub mod interval_log; // HdrHistogram interval logs: writing and parsing
pub mod latency; // per-stage HDR histograms and percentile summaries
pub mod monitor; // `perf monitor`: live subscription to poses, frames, references
pub mod plot; // the percentile-distribution plot, PNG and SVG
pub mod rates; // message and drop counts from sequence numbers
pub mod report; // `perf report`: interval log -> plots, .hgrm tables, summary
pub mod silence; // one warning when nothing at all arrives on the prefix
pub mod stage; // the pipeline's stages and their latency from a pose's stamps
pub mod tally; // the monitor's per-interval and whole-run tallies
