//! The Zenoh session of one side of a link: the plant side listens on the endpoint, the
//! controller connects to it; each publishes on its own key expression and subscribes to the
//! other's.

use crate::{DOWN, UP};
use std::time::Duration;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::Sample;
use zenoh::Wait;

/// Which side of the link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// The plant's host (the supervisor's bridge): listens.
    Plant,
    /// The controller's host: connects.
    Controller,
}

/// Why a link could not open, send or receive.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// Zenoh refused the configuration.
    #[error("link {endpoint}: configuration: {source}")]
    Config {
        /// The endpoint.
        endpoint: String,
        /// Zenoh's error.
        #[source]
        source: zenoh::Error,
    },
    /// The session could not open (nothing listening there within the connect timeout, the
    /// address not this host's, the port taken).
    #[error("link {endpoint}: {what}: {source}")]
    Open {
        /// The endpoint.
        endpoint: String,
        /// Listening or connecting.
        what: &'static str,
        /// Zenoh's error.
        #[source]
        source: zenoh::Error,
    },
    /// A publisher or subscriber could not be declared.
    #[error("link {endpoint}: declaring {what}: {source}")]
    Declare {
        /// The endpoint.
        endpoint: String,
        /// Which.
        what: &'static str,
        /// Zenoh's error.
        #[source]
        source: zenoh::Error,
    },
    /// A frame could not be sent.
    #[error("link: sending: {0}")]
    Send(#[source] zenoh::Error),
    /// The receive channel is closed (the session ended).
    #[error("link: receiving: {0}")]
    Recv(#[source] zenoh::Error),
}

/// One side of a link: its Zenoh session, publisher and subscriber, and a session id.
pub struct Link {
    endpoint: String,
    /// This side's session id (random per process), in every frame it sends.
    pub id: u64,
    publisher: Publisher<'static>,
    subscriber: Subscriber<FifoChannelHandler<Sample>>,
    session: zenoh::Session,
}

/// A session id: the clock and the pid mixed (splitmix64), unique enough to tell two
/// controller processes apart.
fn session_id() -> u64 {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let mut z = t ^ ((std::process::id() as u64) << 32) ^ 0x9E37_79B9_7F4A_7C15;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (z ^ (z >> 31)).max(1)
}

fn config(side: Side, ep: &str, timeout: Duration) -> Result<zenoh::Config, zenoh::Error> {
    let mut c = zenoh::Config::default();
    let list = format!("[\"{ep}\"]");
    c.insert_json5("scouting/multicast/enabled", "false")?;
    c.insert_json5("scouting/gossip/enabled", "false")?;
    match side {
        Side::Plant => {
            c.insert_json5("mode", "\"peer\"")?;
            c.insert_json5("listen/endpoints", &list)?;
        }
        Side::Controller => {
            c.insert_json5("mode", "\"client\"")?;
            c.insert_json5("connect/endpoints", &list)?;
            c.insert_json5("connect/timeout_ms", &timeout.as_millis().to_string())?;
            c.insert_json5("connect/exit_on_failure", "true")?;
            c.insert_json5(
                "connect/retry",
                "{period_init_ms: 50, period_max_ms: 200, period_increase_factor: 2}",
            )?;
        }
    }
    Ok(c)
}

impl Link {
    /// Open `side` of the link on `endpoint` (a Zenoh locator, e.g. `tcp/10.0.0.1:7447`,
    /// checked by `puma_runtime::child::parse_endpoint`): the plant side listens on it, the
    /// controller connects to it, trying for up to `timeout`.
    pub fn open(side: Side, endpoint: &str, timeout: Duration) -> Result<Link, LinkError> {
        let ep = endpoint.to_string();
        let cfg = config(side, endpoint, timeout).map_err(|source| LinkError::Config {
            endpoint: ep.clone(),
            source,
        })?;
        let what = match side {
            Side::Plant => "listening",
            Side::Controller => "connecting (nothing answered within the connect timeout?)",
        };
        let session = zenoh::open(cfg).wait().map_err(|source| LinkError::Open {
            endpoint: ep.clone(),
            what,
            source,
        })?;
        let (ours, theirs) = match side {
            Side::Plant => (DOWN, UP),
            Side::Controller => (UP, DOWN),
        };
        let declare = |what| {
            let endpoint = ep.clone();
            move |source| LinkError::Declare {
                endpoint,
                what,
                source,
            }
        };
        let subscriber = session
            .declare_subscriber(theirs)
            .wait()
            .map_err(declare("the subscriber"))?;
        let publisher = session
            .declare_publisher(ours)
            .congestion_control(CongestionControl::Block)
            .priority(Priority::RealTime)
            .express(true)
            .wait()
            .map_err(declare("the publisher"))?;
        Ok(Link {
            endpoint: ep,
            id: session_id(),
            publisher,
            subscriber,
            session,
        })
    }

    /// The endpoint.
    pub fn endpoint(&self) -> &str {
        &self.endpoint
    }

    /// Send one frame.
    pub fn send(&self, frame: &[u8]) -> Result<(), LinkError> {
        self.publisher.put(frame).wait().map_err(LinkError::Send)
    }

    /// The next frame into `out` (cleared first), waiting up to `timeout` (`None`: only what
    /// is already there). Returns whether one came.
    pub fn recv(&self, timeout: Option<Duration>, out: &mut Vec<u8>) -> Result<bool, LinkError> {
        let got = match timeout {
            None => self.subscriber.try_recv(),
            Some(t) => self.subscriber.recv_timeout(t),
        }
        .map_err(LinkError::Recv)?;
        out.clear();
        match got {
            Some(sample) => {
                for s in sample.payload().slices() {
                    out.extend_from_slice(s);
                }
                Ok(true)
            }
            None => Ok(false),
        }
    }

    /// Close the session (a stop frame sent just before still goes out).
    pub fn close(self) {
        let _ = self.session.close().wait();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_sides_configure() {
        let t = Duration::from_secs(1);
        config(Side::Plant, "tcp/127.0.0.1:7447", t).unwrap();
        config(Side::Controller, "tcp/127.0.0.1:7447", t).unwrap();
    }
}
