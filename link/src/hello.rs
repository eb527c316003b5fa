//! The start-up of a link: the controller's [`Join`] and the plant side's [`Hello`].
//!
//! The controller, once connected, sends `Join` (its session id, build id, the law it was told
//! to run) until a `Hello` for its session comes, or a refusal. The plant side pins the first
//! controller that joins: a second one (or the first coming back on a new session) is refused,
//! never let into a running loop.

/// A start-up message that could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum HelloError {
    /// It ends before its last field.
    #[error("{what}: truncated at byte {at}")]
    Truncated {
        /// Which message.
        what: &'static str,
        /// Where.
        at: usize,
    },
    /// A text field is not UTF-8.
    #[error("{what}: a text field is not UTF-8")]
    Utf8 {
        /// Which message.
        what: &'static str,
    },
    /// The scenario text does not match its fingerprint.
    #[error("hello: the scenario text does not match its fingerprint {0:016x}")]
    Fingerprint(u64),
}

/// Controller -> plant side: a controller asks to join the run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Join {
    /// The controller's session id (random per process).
    pub session: u64,
    /// The build it is of ([`puma_messages::BUILD_ID`]).
    pub build_id: u64,
    /// The law it was told to run (`--controller`), `""` to take the run's.
    pub controller: String,
}

/// Plant side -> controller: the run it joins.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Hello {
    /// The controller session this hello is for (the one pinned).
    pub session: u64,
    /// The plant side's build.
    pub build_id: u64,
    /// The run id.
    pub run_id: String,
    /// The control law (`ansmc`, `smc`, `pd`).
    pub controller: String,
    /// The hand-off of the run (for the record; the controller waits on the link).
    pub handoff: String,
    /// Exit when nothing came over the link for this long, ms.
    pub watchdog_ms: u64,
    /// The scenario, as TOML (the effective scenario, every default written out).
    pub scenario: String,
    /// [`fingerprint`] of `scenario`.
    pub fingerprint: u64,
}

/// FNV-1a, 64 bits: the fingerprint of a scenario text on the link.
pub fn fingerprint(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

fn put_u64(out: &mut Vec<u8>, v: u64) {
    out.extend_from_slice(&v.to_le_bytes());
}

fn put_str(out: &mut Vec<u8>, s: &str) {
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

/// Reads the fields of one message in order.
struct Reader<'a> {
    what: &'static str,
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], HelloError> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            return Err(HelloError::Truncated {
                what: self.what,
                at: self.at,
            });
        };
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }

    fn u64(&mut self) -> Result<u64, HelloError> {
        let mut b = [0u8; 8];
        b.copy_from_slice(self.take(8)?);
        Ok(u64::from_le_bytes(b))
    }

    fn string(&mut self) -> Result<String, HelloError> {
        let mut b = [0u8; 4];
        b.copy_from_slice(self.take(4)?);
        let n = u32::from_le_bytes(b) as usize;
        let what = self.what;
        String::from_utf8(self.take(n)?.to_vec()).map_err(|_| HelloError::Utf8 { what })
    }
}

impl Join {
    /// The payload.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::new();
        put_u64(&mut out, self.session);
        put_u64(&mut out, self.build_id);
        put_str(&mut out, &self.controller);
        out
    }

    /// Read a payload.
    pub fn decode(bytes: &[u8]) -> Result<Self, HelloError> {
        let mut r = Reader {
            what: "join",
            bytes,
            at: 0,
        };
        Ok(Join {
            session: r.u64()?,
            build_id: r.u64()?,
            controller: r.string()?,
        })
    }
}

impl Hello {
    /// The payload.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(64 + self.scenario.len());
        put_u64(&mut out, self.session);
        put_u64(&mut out, self.build_id);
        put_u64(&mut out, self.watchdog_ms);
        put_u64(&mut out, self.fingerprint);
        for s in [
            &self.run_id,
            &self.controller,
            &self.handoff,
            &self.scenario,
        ] {
            put_str(&mut out, s);
        }
        out
    }

    /// Read a payload; the scenario text must match its fingerprint.
    pub fn decode(bytes: &[u8]) -> Result<Self, HelloError> {
        let mut r = Reader {
            what: "hello",
            bytes,
            at: 0,
        };
        let (session, build_id, watchdog_ms, fp) = (r.u64()?, r.u64()?, r.u64()?, r.u64()?);
        let h = Hello {
            session,
            build_id,
            watchdog_ms,
            fingerprint: fp,
            run_id: r.string()?,
            controller: r.string()?,
            handoff: r.string()?,
            scenario: r.string()?,
        };
        if fingerprint(&h.scenario) != fp {
            return Err(HelloError::Fingerprint(fp));
        }
        Ok(h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hello_and_join_round_trip() {
        let text = "dt_s = 0.001\n";
        let h = Hello {
            session: 9,
            build_id: 0xabc,
            run_id: "r1".into(),
            controller: "smc".into(),
            handoff: "event".into(),
            watchdog_ms: 1000,
            scenario: text.into(),
            fingerprint: fingerprint(text),
        };
        assert_eq!(Hello::decode(&h.encode()), Ok(h.clone()));
        let j = Join {
            session: 5,
            build_id: 1,
            controller: String::new(),
        };
        assert_eq!(Join::decode(&j.encode()), Ok(j));
        let bytes = h.encode();
        assert!(matches!(
            Hello::decode(&bytes[..bytes.len() - 2]),
            Err(HelloError::Truncated { what: "hello", .. })
        ));
        let mut bad = h;
        bad.fingerprint ^= 1;
        assert!(matches!(
            Hello::decode(&bad.encode()),
            Err(HelloError::Fingerprint(_))
        ));
    }
}
