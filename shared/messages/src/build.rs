//! The identity of this build (`build.rs`).

/// The git revision this build came from (`-dirty` with uncommitted changes; "unknown" outside
/// a git checkout).
pub const GIT_REVISION: &str = env!("PUMA_GIT_REVISION");

/// The identity every binary of one build shares (version, git revision, uncommitted changes),
/// as 16 hex digits. Plant and controller send it in their hello
/// ([`crate::State::build_id`], [`crate::Voltage::build_id`]); the supervisor refuses to run with
/// binaries of another build.
pub const BUILD_ID_HEX: &str = env!("PUMA_BUILD_ID");

/// [`BUILD_ID_HEX`] as a number.
pub const BUILD_ID: u64 = parse_hex(BUILD_ID_HEX);

/// The build id the binary reports, held once in its read-only data (little-endian) and read
/// from there: what a binary says of itself is what its file holds (a test makes a binary "of
/// another build" by changing these bytes in a copy).
#[used]
static BUILD_ID_LE: [u8; 8] = BUILD_ID.to_le_bytes();

/// The build id this binary reports in its samples ([`BUILD_ID`], read from the binary's data).
#[inline]
pub fn build_id() -> u64 {
    // SAFETY: a valid, aligned static of plain bytes.
    u64::from_le_bytes(unsafe { core::ptr::read_volatile(&BUILD_ID_LE) })
}

const fn parse_hex(s: &str) -> u64 {
    let b = s.as_bytes();
    let mut v = 0u64;
    let mut i = 0;
    while i < b.len() {
        let d = match b[i] {
            c @ b'0'..=b'9' => c - b'0',
            c @ b'a'..=b'f' => c - b'a' + 10,
            _ => panic!("PUMA_BUILD_ID is not lower-case hex"),
        };
        v = (v << 4) | d as u64;
        i += 1;
    }
    v
}
