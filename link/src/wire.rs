//! Frames on the link: a 16-byte header and the payload.
//!
//! | bytes | field |
//! |---|---|
//! | 0 | [`Kind`] |
//! | 1..4 | 0 |
//! | 4..8 | payload length, little-endian `u32` |
//! | 8..16 | the sender's session id, little-endian `u64` |
//! | 16.. | payload: a sample's own bytes ([`Plain`]), or a [`crate::Hello`] / [`crate::Join`] |
//!
//! Both hosts must share the byte order (the build check at the hello refuses another build;
//! x86-64 and aarch64 Linux are both little-endian).

use puma_messages::{ControllerFault, State, Tick, Voltage};

/// Header bytes before the payload.
pub const HEADER_LEN: usize = 16;
/// The largest sample frame (a [`State`]).
pub const FRAME_MAX: usize = HEADER_LEN + core::mem::size_of::<State>();

/// What a frame carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    /// Controller -> plant side: a controller asks to join ([`crate::Join`]).
    Join = 1,
    /// Plant side -> controller: the run ([`crate::Hello`]).
    Hello = 2,
    /// Plant side -> controller: a [`Tick`].
    Tick = 3,
    /// Plant side -> controller: a [`State`].
    State = 4,
    /// Plant side -> controller: a [`ControllerFault`].
    Fault = 5,
    /// Controller -> plant side: a [`Voltage`].
    Voltage = 6,
    /// Plant side -> controller: the run ended; exit.
    Stop = 7,
    /// Either way: refused (another build, another controller already in the run); the payload
    /// is the reason, UTF-8.
    Refused = 8,
}

impl Kind {
    /// Decode a wire value.
    pub fn from_wire(b: u8) -> Option<Self> {
        Some(match b {
            1 => Kind::Join,
            2 => Kind::Hello,
            3 => Kind::Tick,
            4 => Kind::State,
            5 => Kind::Fault,
            6 => Kind::Voltage,
            7 => Kind::Stop,
            8 => Kind::Refused,
            _ => return None,
        })
    }
}

/// A frame that could not be read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// Shorter than a header.
    #[error("frame of {0} bytes: shorter than its 16-byte header")]
    Short(usize),
    /// The kind byte is unknown.
    #[error("frame kind {0} is unknown")]
    UnknownKind(u8),
    /// The length in the header is not the frame's.
    #[error("frame says {said} payload bytes, carries {has}")]
    Length {
        /// The header's length.
        said: usize,
        /// The payload's.
        has: usize,
    },
    /// The payload is not the size of the sample its kind names.
    #[error("{kind:?} payload of {has} bytes; a {kind:?} is {want}")]
    Size {
        /// The frame's kind.
        kind: Kind,
        /// The sample's size.
        want: usize,
        /// The payload's.
        has: usize,
    },
}

/// A received frame: its kind, sender and payload (borrowed from the received bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame<'a> {
    /// What it carries.
    pub kind: Kind,
    /// The sender's session id.
    pub session: u64,
    /// The payload.
    pub payload: &'a [u8],
}

impl<'a> Frame<'a> {
    /// Read the header of `bytes`.
    pub fn parse(bytes: &'a [u8]) -> Result<Self, DecodeError> {
        if bytes.len() < HEADER_LEN {
            return Err(DecodeError::Short(bytes.len()));
        }
        let kind = Kind::from_wire(bytes[0]).ok_or(DecodeError::UnknownKind(bytes[0]))?;
        let said = u32::from_le_bytes([bytes[4], bytes[5], bytes[6], bytes[7]]) as usize;
        let payload = &bytes[HEADER_LEN..];
        if said != payload.len() {
            return Err(DecodeError::Length {
                said,
                has: payload.len(),
            });
        }
        let mut id = [0u8; 8];
        id.copy_from_slice(&bytes[8..16]);
        Ok(Frame {
            kind,
            session: u64::from_le_bytes(id),
            payload,
        })
    }

    /// The sample this frame carries.
    pub fn sample<T: Plain>(&self) -> Result<T, DecodeError> {
        let want = core::mem::size_of::<T>();
        if self.kind != T::KIND || self.payload.len() != want {
            return Err(DecodeError::Size {
                kind: self.kind,
                want,
                has: self.payload.len(),
            });
        }
        // SAFETY: `T: Plain` (below): `#[repr(C)]`, no padding, only integer and float
        // fields, so any `size_of::<T>()` bytes are a valid `T`; the read is unaligned-safe.
        Ok(unsafe { core::ptr::read_unaligned(self.payload.as_ptr().cast::<T>()) })
    }
}

/// Write a header for `kind` with `len` payload bytes into `out[..HEADER_LEN]`.
pub fn header(out: &mut [u8], kind: Kind, session: u64, len: usize) {
    out[0] = kind as u8;
    out[1..4].fill(0);
    out[4..8].copy_from_slice(&(len as u32).to_le_bytes());
    out[8..16].copy_from_slice(&session.to_le_bytes());
}

/// A sample whose bytes are its encoding.
///
/// # Safety
/// Implemented only for `#[repr(C)]` `Copy` types without padding whose fields are all
/// integers, floats or arrays of them: every bit pattern of `size_of::<Self>()` bytes is then a
/// valid value, and no byte of a value is uninitialised (the sizes are checked in the tests).
pub unsafe trait Plain: Copy + 'static {
    /// The frame kind that carries it.
    const KIND: Kind;

    /// Encode `self` from `session` into `buf`; returns the frame's bytes.
    fn encode<'b>(&self, session: u64, buf: &'b mut [u8; FRAME_MAX]) -> &'b [u8] {
        let n = core::mem::size_of::<Self>();
        header(buf, Self::KIND, session, n);
        // SAFETY: see the trait: every byte of `self` is initialised (no padding).
        let bytes = unsafe { core::slice::from_raw_parts((self as *const Self).cast::<u8>(), n) };
        buf[HEADER_LEN..HEADER_LEN + n].copy_from_slice(bytes);
        &buf[..HEADER_LEN + n]
    }
}

// SAFETY: u64, u32 and f64 fields only; `layouts_have_no_implicit_padding` in
// `puma-messages` and `sizes_are_the_sums_of_the_fields` below check the sizes.
unsafe impl Plain for Tick {
    const KIND: Kind = Kind::Tick;
}
// SAFETY: as for `Tick`.
unsafe impl Plain for State {
    const KIND: Kind = Kind::State;
}
// SAFETY: as for `Tick`.
unsafe impl Plain for Voltage {
    const KIND: Kind = Kind::Voltage;
}
// SAFETY: as for `Tick`.
unsafe impl Plain for ControllerFault {
    const KIND: Kind = Kind::Fault;
}

/// A frame of `kind` with no payload (stop).
pub fn empty(kind: Kind, session: u64) -> [u8; HEADER_LEN] {
    let mut b = [0u8; HEADER_LEN];
    header(&mut b, kind, session, 0);
    b
}

/// A frame of `kind` with `payload` (hello, join, refusal: start-up only, allocates).
pub fn with_payload(kind: Kind, session: u64, payload: &[u8]) -> Vec<u8> {
    let mut b = vec![0u8; HEADER_LEN + payload.len()];
    header(&mut b, kind, session, payload.len());
    b[HEADER_LEN..].copy_from_slice(payload);
    b
}

#[cfg(test)]
mod tests {
    use super::*;
    use puma_messages::{ControllerKind, TickMode};

    #[test]
    fn sizes_are_the_sums_of_the_fields() {
        assert_eq!(
            core::mem::size_of::<ControllerFault>(),
            8 + 4 + 4 + 8 + 8 + 8 + 8
        );
        assert_eq!(core::mem::size_of::<Voltage>(), 6 * 8 + 4 * 4 + 4 * 48 + 8);
        assert!(FRAME_MAX >= HEADER_LEN + core::mem::size_of::<Tick>());
    }

    #[test]
    fn samples_round_trip_bit_for_bit() {
        let mut buf = [0u8; FRAME_MAX];
        let mut v = Voltage::zeroed(42, ControllerKind::Smc);
        v.v = [1.5, -2.0, f64::NAN, 0.0, 1e-300, -0.0];
        let bytes = v.encode(7, &mut buf).to_vec();
        let f = Frame::parse(&bytes).unwrap();
        assert_eq!((f.kind, f.session), (Kind::Voltage, 7));
        let back: Voltage = f.sample().unwrap();
        assert_eq!(back.seq, 42);
        assert_eq!(back.v[2].to_bits(), v.v[2].to_bits());
        assert_eq!(back.v[5].to_bits(), (-0.0f64).to_bits());
        let r = puma_model::trajectory::ReferenceSample {
            q: puma_model::Vec6::repeat(0.5),
            qd: puma_model::Vec6::repeat(-1.0),
            qdd: puma_model::Vec6::repeat(2.0),
            cartesian: None,
        };
        let t = Tick::new(3, TickMode::Run, 3_000_000, &r);
        let tb = t.encode(1, &mut buf).to_vec();
        assert_eq!(Frame::parse(&tb).unwrap().sample::<Tick>().unwrap(), t);
    }

    #[test]
    fn bad_frames_are_refused_by_name() {
        assert_eq!(Frame::parse(&[1, 2]), Err(DecodeError::Short(2)));
        let mut b = empty(Kind::Stop, 0);
        b[0] = 99;
        assert_eq!(Frame::parse(&b), Err(DecodeError::UnknownKind(99)));
        let mut buf = [0u8; FRAME_MAX];
        let s = State::zeroed(1);
        let bytes = s.encode(0, &mut buf);
        assert!(matches!(
            Frame::parse(&bytes[..bytes.len() - 1]),
            Err(DecodeError::Length { .. })
        ));
        let f = Frame::parse(bytes).unwrap();
        assert!(matches!(
            f.sample::<Voltage>(),
            Err(DecodeError::Size { .. })
        ));
    }
}
