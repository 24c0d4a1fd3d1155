//! WaitSet loops that stop on SIGINT/SIGTERM only.
//!
//! iceoryx2's WaitSet reports [`WaitSetRunResult::Interrupt`] whenever its
//! `epoll_wait` returns EINTR, which any signal does: SIGCONT after a SIGSTOP, SIGURG,
//! SIGWINCH, SIGCHLD. Taken as shutdown, a `kill -CONT` ended the estimator and the
//! monitor with status 0. A real SIGINT/SIGTERM is remembered by iceoryx2's signal
//! handler, and the next call reports it as [`WaitSetRunResult::TerminationRequest`],
//! so an interrupt is simply waited through again. Every process of the set runs its
//! WaitSet through these two functions, so all of them stop alike.

use iceoryx2::prelude::CallbackProgression;
use iceoryx2::service::Service;
use iceoryx2::waitset::{WaitSet, WaitSetAttachmentId, WaitSetRunError, WaitSetRunResult};

/// [`WaitSet::wait_and_process`], waiting through stray signals: returns on a
/// termination request (SIGINT, SIGTERM), a `Stop` from `f`, or an error.
pub fn wait_and_process<S, F>(
    waitset: &WaitSet<S>,
    mut f: F,
) -> Result<WaitSetRunResult, WaitSetRunError>
where
    S: Service,
    F: FnMut(WaitSetAttachmentId<S>) -> CallbackProgression,
{
    through_interrupts(|| waitset.wait_and_process(&mut f))
}

/// [`WaitSet::wait_and_process_once`], waiting through stray signals: returns
/// after one round of events, on a termination request, or on an error; never
/// [`WaitSetRunResult::Interrupt`].
pub fn wait_and_process_once<S, F>(
    waitset: &WaitSet<S>,
    mut f: F,
) -> Result<WaitSetRunResult, WaitSetRunError>
where
    S: Service,
    F: FnMut(WaitSetAttachmentId<S>) -> CallbackProgression,
{
    through_interrupts(|| waitset.wait_and_process_once(&mut f))
}

/// Runs `wait` again for as long as it ends on a signal that is not SIGINT/SIGTERM
/// (those come back as a termination request from the next call).
fn through_interrupts(
    mut wait: impl FnMut() -> Result<WaitSetRunResult, WaitSetRunError>,
) -> Result<WaitSetRunResult, WaitSetRunError> {
    loop {
        match wait()? {
            WaitSetRunResult::Interrupt => continue,
            other => return Ok(other),
        }
    }
}
