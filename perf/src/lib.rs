//! Latency measurement of the ground station (modules land with issue 3).
