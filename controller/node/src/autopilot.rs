//! The MAVLink side of the `controller` process: a UDP socket beside the autopilot
//! and the sans-io link of `mavlink-link`. Datagrams from any address but the
//! configured autopilot's are dropped and counted: nothing else may talk to it.

use std::net::{SocketAddr, UdpSocket};

use anyhow::Context;
use mavlink_link::{Estimate, Link};
use shm_config::config::MavlinkOutput;
use shm_config::PoseMsg;

/// A socket, the link, and what was refused.
pub struct AutopilotLink {
    socket: UdpSocket,
    autopilot: SocketAddr,
    link: Link,
    out: Vec<Vec<u8>>,
    buf: Vec<u8>,
    /// Datagrams from an address other than the autopilot's.
    pub foreign: u64,
    /// Poses the link refused as input (non-finite, absurd).
    pub refused_poses: u64,
    /// Datagrams the socket failed to send.
    pub send_errors: u64,
}

impl AutopilotLink {
    /// Binds the socket (non-blocking) and builds the link.
    pub fn open(cfg: &MavlinkOutput) -> anyhow::Result<Self> {
        let socket = UdpSocket::bind(cfg.bind)
            .with_context(|| format!("binding the MAVLink socket {}", cfg.bind))?;
        socket
            .set_nonblocking(true)
            .context("making the MAVLink socket non-blocking")?;
        let link = Link::new(cfg.link.clone()).context("controller.mavlink.link")?;
        Ok(Self {
            socket,
            autopilot: cfg.autopilot,
            link,
            out: Vec::new(),
            buf: vec![0u8; 65_536],
            foreign: 0,
            refused_poses: 0,
            send_errors: 0,
        })
    }

    /// Hands a valid pose to the link (sent at the link's rate by [`Self::service`]).
    pub fn on_pose(&mut self, p: &PoseMsg) {
        let sigma = if p.has_sigma != 0 { p.sigma } else { [0.0; 6] };
        match Estimate::new(p.capture_ns, p.position, p.quaternion_wxyz, sigma) {
            Ok(e) => self.link.on_estimate(&e),
            Err(_) => self.refused_poses += 1,
        }
    }

    /// Reads what the autopilot sent, then sends what is due.
    pub fn service(&mut self, now_ns: u64) {
        while let Ok((n, from)) = self.socket.recv_from(&mut self.buf) {
            if from != self.autopilot {
                self.foreign += 1;
                continue;
            }
            self.link.receive(&self.buf[..n], now_ns);
        }
        self.out.clear();
        self.link.poll(now_ns, &mut self.out);
        for datagram in &self.out {
            if self.socket.send_to(datagram, self.autopilot).is_err() {
                self.send_errors += 1;
            }
        }
    }
}
