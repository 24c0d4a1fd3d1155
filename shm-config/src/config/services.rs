//! [`ServiceLimits`]: the sizes and queue depths every process opens the services with.

use serde::{Deserialize, Serialize};

use super::ConfigError;

/// Sizes and queue depths of the services (the QoS every process opens them with).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServiceLimits {
    /// Largest frame payload, bytes (640 x 480 RGB8 = 921600).
    pub max_frame_bytes: usize,
    /// Frames a late subscriber gets on connecting (0: only new frames).
    pub frame_history: usize,
    /// Frames queued per subscriber; the oldest is overwritten when full, so a slow
    /// subscriber never blocks the source.
    pub frame_subscriber_buffer: usize,
    /// Poses, references and commands queued per subscriber.
    pub message_subscriber_buffer: usize,
    /// Most subscribers of one service (estimator, monitor, recorder, tools).
    pub max_subscribers: usize,
    /// Most publishers of one service.
    pub max_publishers: usize,
}

impl Default for ServiceLimits {
    fn default() -> Self {
        Self {
            max_frame_bytes: 640 * 480 * 3,
            frame_history: 0,
            frame_subscriber_buffer: 4,
            message_subscriber_buffer: 256,
            max_subscribers: 8,
            max_publishers: 2,
        }
    }
}

impl ServiceLimits {
    /// Checks the limits; `bad` builds the error for a key.
    pub(super) fn validate(
        &self,
        bad: &dyn Fn(&'static str, String) -> ConfigError,
    ) -> Result<(), ConfigError> {
        let s = self;
        if s.max_frame_bytes == 0 || s.max_frame_bytes > 64 << 20 {
            return Err(bad(
                "services.max_frame_bytes",
                format!("must be 1..=67108864, got {}", s.max_frame_bytes),
            ));
        }
        let positive = [
            (
                "services.frame_subscriber_buffer",
                s.frame_subscriber_buffer,
            ),
            (
                "services.message_subscriber_buffer",
                s.message_subscriber_buffer,
            ),
            ("services.max_subscribers", s.max_subscribers),
            ("services.max_publishers", s.max_publishers),
        ];
        for (key, v) in positive {
            if v == 0 || v > 4096 {
                return Err(bad(key, format!("must be 1..=4096, got {v}")));
            }
        }
        if s.frame_history > s.frame_subscriber_buffer {
            return Err(bad(
                "services.frame_history",
                format!(
                    "({}) cannot exceed services.frame_subscriber_buffer ({})",
                    s.frame_history, s.frame_subscriber_buffer
                ),
            ));
        }
        Ok(())
    }
}
