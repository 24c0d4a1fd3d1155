//! Typed ports of the message services: a publisher with the notifier that wakes its
//! subscribers, and a subscriber with the listener to sleep on.
//!
//! Every process of the set publishes "send, then notify" and subscribes "sleep on the
//! listener, then drain"; written once here, with the errors as [`BusError`]s, so a
//! process is a few lines of plumbing around its library.

use iceoryx2::prelude::*;

use crate::bus::{Bus, BusError, EventListener, EventNotifier, MessageService};
use crate::bus::{MessagePublisher, MessageSubscriber};

/// A publisher of `T` and the notifier of its Event service.
pub struct Outlet<T: std::fmt::Debug + ZeroCopySend + 'static> {
    publisher: MessagePublisher<T>,
    notifier: EventNotifier,
    /// Messages the transport refused (no room, service gone); counted, never fatal.
    pub send_errors: u64,
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> Outlet<T> {
    /// Creates the publisher on `service` and the notifier on the Event service
    /// `event` (publisher first: a subscriber woken by the notifier's announcement
    /// then maps the publisher's data segment at once).
    pub fn new(bus: &Bus, service: &MessageService<T>, event: &str) -> Result<Self, BusError> {
        let publisher = service.publisher_builder().create().map_err(|e| BusError {
            what: format!("creating a publisher for `{event}`"),
            detail: format!("{e:?}"),
        })?;
        let notifier = bus.notifier(&bus.event(event)?)?;
        Ok(Self {
            publisher,
            notifier,
            send_errors: 0,
        })
    }

    /// Sends a copy of `msg` and wakes the subscribers; false when it could not be sent.
    pub fn send(&mut self, msg: T) -> bool {
        match self.publisher.send_copy(msg) {
            Ok(_) => {
                let _ = self.notifier.notify();
                true
            }
            Err(_) => {
                self.send_errors += 1;
                false
            }
        }
    }
}

/// A subscriber of `T`, with the listener of its Event service when it has one.
///
/// Its methods take `&self`: a WaitSet's attachment borrows the listener for the whole
/// loop, while the loop drains the subscriber.
pub struct Inlet<T: std::fmt::Debug + ZeroCopySend + 'static> {
    subscriber: MessageSubscriber<T>,
    listener: Option<EventListener>,
    receive_errors: std::cell::Cell<u64>,
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> Inlet<T> {
    /// Subscribes to `service`; with `event`, also listens on that Event service.
    pub fn new(
        bus: &Bus,
        service: &MessageService<T>,
        event: Option<&str>,
    ) -> Result<Self, BusError> {
        let subscriber = service
            .subscriber_builder()
            .create()
            .map_err(|e| BusError {
                what: "creating a subscriber".to_string(),
                detail: format!("{e:?}"),
            })?;
        let listener = match event {
            Some(name) => Some(bus.listener(&bus.event(name)?)?),
            None => None,
        };
        Ok(Self {
            subscriber,
            listener,
            receive_errors: std::cell::Cell::new(0),
        })
    }

    /// The listener to attach to a WaitSet.
    pub fn listener(&self) -> Option<&EventListener> {
        self.listener.as_ref()
    }

    /// Empties the listener's queue (so a WaitSet sleeps again) and hands every waiting
    /// message to `take`; returns how many there were.
    pub fn drain(&self, mut take: impl FnMut(T)) -> usize {
        if let Some(l) = &self.listener {
            let _ = l.try_wait(|_| {});
        }
        let mut n = 0;
        loop {
            match self.subscriber.receive() {
                Ok(Some(s)) => {
                    n += 1;
                    take(*s.payload());
                }
                Ok(None) => break,
                Err(_) => {
                    self.receive_errors.set(self.receive_errors.get() + 1);
                    break;
                }
            }
        }
        n
    }

    /// Receive errors so far (a publisher gone mid-read); counted, never fatal.
    pub fn receive_errors(&self) -> u64 {
        self.receive_errors.get()
    }

    /// The newest waiting message, dropping the older ones.
    pub fn newest(&self) -> Option<T> {
        let mut last = None;
        self.drain(|m| last = Some(m));
        last
    }
}
