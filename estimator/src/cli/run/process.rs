//! The event loop: wake on the frame event, take the newest frame, estimate, publish.

use anyhow::Context;
use estimator::{Camera, Estimate, Estimator, EstimatorOptions, Method, Reason, RgbImage, Target};
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use shm_config::bus::{Bus, FrameSubscriber, Ipc, MessageSubscriber};
use shm_config::{clock, PixelFormat, PoseMsg, Prefix, ReferencePose, ServiceLimits};

use super::message::{pose_msg, Stamps};
use super::references::References;

/// What the process was told.
pub struct Settings {
    pub method: Method,
    /// The camera's rolling-shutter readout, s (0: global).
    pub readout_s: f64,
    pub use_reference: bool,
    pub reference_max_age_ns: u64,
    pub max_poses: Option<u64>,
}

/// What the process did.
#[derive(Debug, Default, Clone, Copy)]
pub struct Stats {
    pub poses: u64,
    pub valid: u64,
    /// Frames never processed (sequence gaps: skipped for a newer one, or overwritten
    /// in the queue before this process read them).
    pub dropped: u64,
    /// Of those, frames this process drained and skipped for a newer one.
    pub skipped: u64,
    pub bad_frames: u64,
}

/// Runs until SIGINT/SIGTERM (or `max_poses`).
pub fn run(
    prefix: &Prefix,
    limits: &ServiceLimits,
    camera: Camera,
    target: Target,
    settings: &Settings,
) -> anyhow::Result<Stats> {
    let bus = Bus::new(prefix, limits, "estimator").context("opening the bus")?;
    let frames = bus.frames()?;
    let frame_sub = bus.frame_subscriber(&frames)?;
    // Map the data segment of a source that is already up now, not on its first frame.
    // A source that comes later announces its notifier and wakes the loop below.
    frame_sub
        .update_connections()
        .map_err(|e| anyhow::anyhow!("connecting to the frame source: {e:?}"))?;
    let frame_listener = bus.listener(&bus.event(&bus.names().frames_event)?)?;
    let poses = bus.poses()?;
    let pose_pub = poses
        .publisher_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("creating the pose publisher: {e:?}"))?;
    let pose_notifier = bus.notifier(&bus.event(&bus.names().poses_event)?)?;
    let refs = bus.references()?;
    let ref_sub: MessageSubscriber<ReferencePose> = refs
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("creating the reference subscriber: {e:?}"))?;

    let options = EstimatorOptions {
        readout_s: settings.readout_s,
        ..EstimatorOptions::default()
    };
    let mut estimator = Estimator::new(camera, target, settings.method, options);
    let mut references = References::default();
    let mut stats = Stats::default();
    let mut last_sequence: Option<u64> = None;

    let waitset = WaitSetBuilder::new()
        .create::<Ipc>()
        .map_err(|e| anyhow::anyhow!("creating the WaitSet: {e:?}"))?;
    let guard = waitset
        .attach_notification(&frame_listener)
        .map_err(|e| anyhow::anyhow!("attaching the frame event: {e:?}"))?;
    eprintln!(
        "estimator: {} on `{}`, waiting for frames",
        settings.method,
        bus.names().frames
    );
    loop {
        // Stray signals (SIGCONT, SIGURG) are waited through: only SIGINT/SIGTERM stop.
        let woke = shm_config::wake::wait_and_process_once(&waitset, |id| {
            if id.has_event_from(&guard) {
                // Consume the notifications (frames sent, sources arriving or
                // leaving); the receive below also connects to a new source.
                let _ = frame_listener.try_wait(|_| {});
            }
            CallbackProgression::Continue
        })
        .map_err(|e| anyhow::anyhow!("waiting for frames: {e:?}"))?;
        if matches!(woke, WaitSetRunResult::TerminationRequest) {
            break;
        }
        // Frames that arrived while the previous one was being processed are here
        // already: keep taking the newest until the queue is empty.
        while let Some((sample, skipped)) = newest(&frame_sub)? {
            let receive_ns = clock::monotonic_ns();
            let header = *sample.user_header();
            let dropped = match last_sequence {
                // A restarted source counts from 0 again: a new stream.
                Some(last) if header.sequence <= last => {
                    estimator.reset();
                    0
                }
                Some(last) => header.sequence - last - 1,
                None => 0,
            };
            last_sequence = Some(header.sequence);
            while let Ok(Some(r)) = ref_sub.receive() {
                references.push(*r);
            }
            let reference = settings
                .use_reference
                .then(|| references.near(header.capture_ns, settings.reference_max_age_ns))
                .flatten();
            let start = clock::monotonic_ns();
            let estimate = estimate(
                &mut estimator,
                &header,
                sample.payload(),
                reference.as_ref(),
            );
            let end = clock::monotonic_ns();
            drop(sample); // the frame's memory goes back to the source at once
            let stamps = Stamps {
                receive_ns,
                estimate_start_ns: start,
                estimate_end_ns: end,
            };
            let mut msg = pose_msg(&header, &estimate, stamps, dropped, reference.is_some());
            publish(&pose_pub, &mut msg)?;
            let _ = pose_notifier.notify();
            stats.poses += 1;
            stats.valid += estimate.is_ok() as u64;
            stats.dropped += dropped;
            stats.skipped += skipped;
            stats.bad_frames += matches!(estimate, Err(Reason::BadFrame)) as u64;
            if settings.max_poses.is_some_and(|m| stats.poses >= m) {
                return Ok(stats);
            }
        }
    }
    Ok(stats)
}

type FrameSample = iceoryx2::sample::Sample<Ipc, [u8], shm_config::FrameHeader>;

/// Drains the frame queue, keeping only the newest frame; also returns how many
/// older ones were skipped.
fn newest(sub: &FrameSubscriber) -> anyhow::Result<Option<(FrameSample, u64)>> {
    let mut last = None;
    let mut skipped = 0;
    loop {
        match sub.receive() {
            Ok(Some(s)) => {
                if last.replace(s).is_some() {
                    skipped += 1;
                }
            }
            Ok(None) => break,
            Err(e) => anyhow::bail!("receiving a frame: {e:?}"),
        }
    }
    Ok(last.map(|s| (s, skipped)))
}

fn estimate(
    estimator: &mut Estimator,
    header: &shm_config::FrameHeader,
    payload: &[u8],
    reference: Option<&estimator::Pose>,
) -> Estimate {
    if header.is_corrupt()
        || header.pixel_format() != Some(PixelFormat::Rgb8)
        || header.expected_len() != Some(payload.len())
    {
        return Err(Reason::BadFrame);
    }
    let image = RgbImage::new(
        header.width as usize,
        header.height as usize,
        header.stride as usize,
        payload,
    )
    .map_err(|_| Reason::BadFrame)?;
    estimator.estimate(&image, header.capture_ns, reference)
}

fn publish(
    publisher: &iceoryx2::port::publisher::Publisher<Ipc, PoseMsg, ()>,
    msg: &mut PoseMsg,
) -> anyhow::Result<()> {
    let sample = publisher
        .loan_uninit()
        .map_err(|e| anyhow::anyhow!("loaning a pose: {e:?}"))?;
    msg.publish_ns = clock::monotonic_ns();
    sample
        .write_payload(*msg)
        .send()
        .map_err(|e| anyhow::anyhow!("sending a pose: {e:?}"))?;
    Ok(())
}
