//! The bare round trips at the cadence: a raw UDP echo and the Zenoh link (`puma-link`), each a
//! State-sized frame down and a Voltage-sized frame back. The echo side runs in the
//! controller's namespace, the measuring side in the plant's (`puma-bench remote-echo` and
//! `remote-probe`, started by `puma-bench remote`).

use super::RoundTrip;
use puma_link::wire::{self, Frame, Kind, Plain, FRAME_MAX, HEADER_LEN};
use puma_link::{Link, LinkError, Side};
use puma_messages::{ControllerKind, State, Voltage};
use puma_runtime::clock::{monotonic_ns, sleep_until_ns};
use std::net::UdpSocket;
use std::time::{Duration, Instant};

/// Bytes of a State frame.
pub const DOWN_BYTES: usize = FRAME_MAX;
/// Bytes of a Voltage frame.
pub const UP_BYTES: usize = HEADER_LEN + core::mem::size_of::<Voltage>();

/// Why a probe failed.
#[derive(Debug, thiserror::Error)]
pub enum ProbeError {
    /// A socket call failed.
    #[error("udp {what}: {source}")]
    Udp {
        /// Which call.
        what: &'static str,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The link failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// The echo never answered.
    #[error("{0}: the echo side never answered")]
    NoEcho(&'static str),
}

fn udp(what: &'static str) -> impl FnOnce(std::io::Error) -> ProbeError {
    move |source| ProbeError::Udp { what, source }
}

/// Answer every datagram on `bind` with a Voltage-sized one, until an empty one (the probe's
/// stop) or `idle` without one.
pub fn udp_echo(bind: &str, idle: Duration) -> Result<(), ProbeError> {
    let s = UdpSocket::bind(bind).map_err(udp("bind"))?;
    s.set_read_timeout(Some(idle)).map_err(udp("timeout"))?;
    let (mut buf, reply) = ([0u8; 2048], [0u8; UP_BYTES]);
    while let Ok((n, from)) = s.recv_from(&mut buf) {
        if n == 0 {
            break;
        }
        let mut r = reply;
        r[..8.min(n)].copy_from_slice(&buf[..8.min(n)]);
        let _ = s.send_to(&r, from);
    }
    Ok(())
}

/// Send `n` State-sized datagrams to `target`, one per `cadence`, each waiting for its echo
/// (at most a period): the round trips.
pub fn udp_probe(target: &str, n: usize, cadence: Duration) -> Result<RoundTrip, ProbeError> {
    let s = UdpSocket::bind("0.0.0.0:0").map_err(udp("bind"))?;
    s.connect(target).map_err(udp("connect"))?;
    s.set_read_timeout(Some(cadence)).map_err(udp("timeout"))?;
    let mut buf = [0u8; 2048];
    let mut down = [0u8; DOWN_BYTES];
    // The echo side may still be starting: wait for a first answer.
    let start = Instant::now();
    loop {
        s.send(&down).map_err(udp("send"))?;
        if s.recv(&mut buf).is_ok() {
            break;
        }
        if start.elapsed() > Duration::from_secs(10) {
            return Err(ProbeError::NoEcho("udp"));
        }
    }
    let (mut samples, mut lost) = (Vec::with_capacity(n), 0u64);
    let period = cadence.as_nanos() as u64;
    let t0 = monotonic_ns() + period;
    for i in 0..n as u64 {
        sleep_until_ns(t0 + i * period);
        down[..8].copy_from_slice(&i.to_le_bytes());
        let sent = monotonic_ns();
        s.send(&down).map_err(udp("send"))?;
        loop {
            match s.recv(&mut buf) {
                Ok(m) if m >= 8 && buf[..8] == i.to_le_bytes() => {
                    samples.push(monotonic_ns() - sent);
                    break;
                }
                Ok(_) => continue,
                Err(_) => {
                    lost += 1;
                    break;
                }
            }
        }
    }
    let _ = s.send(&[]);
    Ok(RoundTrip {
        link: "udp".into(),
        bytes: (DOWN_BYTES, UP_BYTES),
        cadence_us: cadence.as_micros() as u64,
        lost,
        rtt_us: super::percentiles(&samples),
    })
}

/// Connect to the probe's link on `endpoint` and answer every State frame with a Voltage frame
/// of its `seq`, until a stop frame or `idle` without a frame.
pub fn zenoh_echo(endpoint: &str, idle: Duration) -> Result<(), ProbeError> {
    let link = Link::open(Side::Controller, endpoint, Duration::from_secs(20))?;
    let (mut rx, mut buf) = (Vec::with_capacity(4096), [0u8; FRAME_MAX]);
    while link.recv(Some(idle), &mut rx)? {
        let Ok(f) = Frame::parse(&rx) else { continue };
        match f.kind {
            Kind::Stop => break,
            Kind::State => {
                if let Ok(s) = f.sample::<State>() {
                    let v = Voltage::zeroed(s.seq, ControllerKind::Pd);
                    link.send(v.encode(link.id, &mut buf))?;
                }
            }
            _ => {}
        }
    }
    link.close();
    Ok(())
}

/// Listen on `endpoint` (the plant side) and send `n` State frames, one per `cadence`, each
/// waiting for its Voltage (at most a period): the round trips.
pub fn zenoh_probe(endpoint: &str, n: usize, cadence: Duration) -> Result<RoundTrip, ProbeError> {
    let link = Link::open(Side::Plant, endpoint, Duration::from_secs(20))?;
    let (mut rx, mut buf) = (Vec::with_capacity(4096), [0u8; FRAME_MAX]);
    let answered = |link: &Link, rx: &mut Vec<u8>, seq: u64, wait: Duration| {
        let until = Instant::now() + wait;
        while let Some(left) = until.checked_duration_since(Instant::now()) {
            if !link.recv(Some(left), rx).unwrap_or(false) {
                return false;
            }
            let v = Frame::parse(rx)
                .ok()
                .and_then(|f| f.sample::<Voltage>().ok());
            if v.is_some_and(|v| v.seq == seq) {
                return true;
            }
        }
        false
    };
    let start = Instant::now();
    let mut probe = u64::MAX;
    loop {
        let s = State::zeroed(probe);
        link.send(s.encode(link.id, &mut buf))?;
        if answered(&link, &mut rx, probe, Duration::from_millis(100)) {
            break;
        }
        probe -= 1;
        if start.elapsed() > Duration::from_secs(20) {
            return Err(ProbeError::NoEcho("zenoh"));
        }
    }
    let (mut samples, mut lost) = (Vec::with_capacity(n), 0u64);
    let period = cadence.as_nanos() as u64;
    let t0 = monotonic_ns() + period;
    for i in 0..n as u64 {
        sleep_until_ns(t0 + i * period);
        let s = State::zeroed(i);
        let sent = monotonic_ns();
        link.send(s.encode(link.id, &mut buf))?;
        if answered(&link, &mut rx, i, cadence) {
            samples.push(monotonic_ns() - sent);
        } else {
            lost += 1;
        }
    }
    link.send(&wire::empty(Kind::Stop, link.id))?;
    std::thread::sleep(Duration::from_millis(20));
    link.close();
    Ok(RoundTrip {
        link: "zenoh".into(),
        bytes: (DOWN_BYTES, UP_BYTES),
        cadence_us: cadence.as_micros() as u64,
        lost,
        rtt_us: super::percentiles(&samples),
    })
}
