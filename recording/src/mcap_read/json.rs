//! The fast path of the messages' JSON ([`Scan`]): a scanner of a strict subset of JSON, in
//! place, without allocating, for the per-tick messages (`messages.rs` decodes each with it).
//!
//! `serde_json` stays the reference: a message the scanner does not take (anything outside the
//! subset, a field missing, twice or of another type) is decoded by `serde_json` instead, which
//! gives the same value or the same error as ever. So the scanner only has to give, for what it
//! takes, exactly what `serde_json` gives, and it takes only what `serde_json` takes:
//!
//! - whitespace, objects, arrays, `true`, `false`, `null`, numbers of the JSON grammar, and
//!   strings of printable ASCII without escapes (a string with a `\` or any other byte: not
//!   taken), at most [`MAX_DEPTH`] deep;
//! - numbers into `f64` by the standard library's `str::parse`, which is correctly rounded, as
//!   `serde_json` is with its `float_roundtrip` feature (the workspace's): the same bits for
//!   every decimal; a number out of range (`serde_json` refuses it) is not taken;
//! - integers of the grammar's integer form only (no fraction, no exponent, no sign) within
//!   their type.
//!
//! Why: the reader of `review` and `replay` was bound by `serde_json`'s decoding of ~7 messages
//! a tick (its generic visitor machinery, key strings and float parsing); this is several times
//! faster, and keeps the recording's format and the reader's answers as they were.

/// Deeper than this (objects and arrays in one another), the scanner does not take the message.
pub(super) const MAX_DEPTH: u32 = 32;

/// A scan through one JSON text. Every method returns `None` where the text leaves the subset
/// or the expected shape; the caller then decodes the message with `serde_json`.
pub(super) struct Scan<'a> {
    /// The text (checked UTF-8 once: its numbers and strings are then slices of it).
    text: &'a str,
    b: &'a [u8],
    i: usize,
    depth: u32,
}

impl<'a> Scan<'a> {
    /// A scan of `b`, from its start (`None`: not UTF-8, not taken).
    pub(super) fn new(b: &'a [u8]) -> Option<Self> {
        let text = std::str::from_utf8(b).ok()?;
        Some(Scan {
            text,
            b,
            i: 0,
            depth: 0,
        })
    }

    fn ws(&mut self) {
        while let Some(&c) = self.b.get(self.i) {
            if matches!(c, b' ' | b'\n' | b'\r' | b'\t') {
                self.i += 1;
            } else {
                break;
            }
        }
    }

    fn peek(&mut self) -> Option<u8> {
        self.ws();
        self.b.get(self.i).copied()
    }

    fn eat(&mut self, c: u8) -> Option<()> {
        if self.peek()? == c {
            self.i += 1;
            Some(())
        } else {
            None
        }
    }

    fn literal(&mut self, word: &[u8]) -> Option<()> {
        self.ws();
        let end = self.i + word.len();
        if self.b.get(self.i..end)? == word {
            self.i = end;
            Some(())
        } else {
            None
        }
    }

    /// The end of the text: nothing but whitespace is left.
    pub(super) fn end(&mut self) -> Option<()> {
        self.ws();
        (self.i == self.b.len()).then_some(())
    }

    fn deeper(&mut self) -> Option<()> {
        self.depth += 1;
        (self.depth <= MAX_DEPTH).then_some(())
    }

    /// An object: each key handed to `field`, which takes its value.
    pub(super) fn object(
        &mut self,
        mut field: impl FnMut(&mut Self, &'a [u8]) -> Option<()>,
    ) -> Option<()> {
        self.eat(b'{')?;
        self.deeper()?;
        if self.peek()? == b'}' {
            self.i += 1;
        } else {
            loop {
                let key = self.string()?;
                self.eat(b':')?;
                field(self, key)?;
                match self.peek()? {
                    b',' => self.i += 1,
                    b'}' => {
                        self.i += 1;
                        break;
                    }
                    _ => return None,
                }
            }
        }
        self.depth -= 1;
        Some(())
    }

    /// An array: each element, with its index, handed to `element`, which takes it. Returns the
    /// number of elements.
    pub(super) fn array(
        &mut self,
        mut element: impl FnMut(&mut Self, usize) -> Option<()>,
    ) -> Option<usize> {
        self.eat(b'[')?;
        self.deeper()?;
        let mut n = 0;
        if self.peek()? == b']' {
            self.i += 1;
        } else {
            loop {
                element(self, n)?;
                n += 1;
                match self.peek()? {
                    b',' => self.i += 1,
                    b']' => {
                        self.i += 1;
                        break;
                    }
                    _ => return None,
                }
            }
        }
        self.depth -= 1;
        Some(n)
    }

    /// An array of exactly `N` values, each taken by `value`.
    pub(super) fn array_of<T: Copy + Default, const N: usize>(
        &mut self,
        mut value: impl FnMut(&mut Self) -> Option<T>,
    ) -> Option<[T; N]> {
        let mut out = [T::default(); N];
        let n = self.array(|s, i| {
            *out.get_mut(i)? = value(s)?;
            Some(())
        })?;
        (n == N).then_some(out)
    }

    /// A string of printable ASCII without escapes, without its quotes.
    pub(super) fn str(&mut self) -> Option<&'a str> {
        self.eat(b'"')?;
        let start = self.i;
        loop {
            let c = *self.b.get(self.i)?;
            self.i += 1;
            match c {
                b'"' => return self.text.get(start..self.i - 1),
                b'\\' => return None,
                0x20..=0x7e => {}
                _ => return None,
            }
        }
    }

    /// A string's bytes (see [`Scan::str`]).
    pub(super) fn string(&mut self) -> Option<&'a [u8]> {
        self.str().map(str::as_bytes)
    }

    /// A number of the JSON grammar: its text, and its digits read on the way.
    fn number(&mut self) -> Option<Number<'a>> {
        self.ws();
        let (b, start) = (self.b, self.i);
        let mut n = Number {
            integer: true,
            ..Number::default()
        };
        let mut i = start;
        if b.get(i) == Some(&b'-') {
            n.negative = true;
            i += 1;
        }
        match b.get(i)? {
            b'0' => i += 1,
            b'1'..=b'9' => i = n.read_digits(b, i),
            _ => return None,
        }
        if b.get(i) == Some(&b'.') {
            n.integer = false;
            let from = i + 1;
            i = from;
            if n.mantissa == 0 {
                // Leading zeros of the fraction: no significant digit.
                while b.get(i) == Some(&b'0') {
                    i += 1;
                }
            }
            let zeros = i - from;
            let before = n.digits;
            i = n.read_digits(b, i);
            if i == from {
                return None;
            }
            n.exponent -= (zeros + (n.digits - before) as usize) as i64;
        }
        if matches!(b.get(i), Some(b'e' | b'E')) {
            n.integer = false;
            i += 1;
            let negative = b.get(i) == Some(&b'-');
            i += usize::from(matches!(b.get(i), Some(b'+' | b'-')));
            let (from, mut e) = (i, 0i64);
            while let Some(d) = digit(b, i) {
                // Past any exponent a double has, the exact value no longer matters here.
                e = (e * 10 + i64::from(d)).min(1 << 20);
                i += 1;
            }
            if i == from {
                return None;
            }
            n.exponent += if negative { -e } else { e };
        }
        self.i = i;
        n.text = self.text.get(start..i)?;
        Some(n)
    }

    /// A number as `f64` (finite): exactly the double nearest to it, as `serde_json` gives.
    pub(super) fn f64(&mut self) -> Option<f64> {
        let n = self.number()?;
        let x = n.fast_f64().or_else(|| n.text.parse().ok())?;
        x.is_finite().then_some(x)
    }

    /// An unsigned integer (no fraction, no exponent, no sign).
    pub(super) fn u64(&mut self) -> Option<u64> {
        let n = self.number()?;
        if !n.integer || n.negative {
            return None;
        }
        if n.digits <= 19 {
            Some(n.mantissa)
        } else {
            n.text.parse().ok()
        }
    }

    /// `true` or `false`.
    pub(super) fn bool(&mut self) -> Option<bool> {
        match self.peek()? {
            b't' => self.literal(b"true").map(|()| true),
            b'f' => self.literal(b"false").map(|()| false),
            _ => None,
        }
    }

    /// `null` (`None`) or what `value` takes.
    pub(super) fn nullable<T>(
        &mut self,
        value: impl FnOnce(&mut Self) -> Option<T>,
    ) -> Option<Option<T>> {
        if self.peek()? == b'n' {
            self.literal(b"null")?;
            Some(None)
        } else {
            value(self).map(Some)
        }
    }

    /// Any value, passed over.
    pub(super) fn skip(&mut self) -> Option<()> {
        match self.peek()? {
            b'{' => self.object(|s, _| s.skip()),
            b'[' => self.array(|s, _| s.skip()).map(|_| ()),
            b'"' => self.string().map(|_| ()),
            b't' => self.literal(b"true"),
            b'f' => self.literal(b"false"),
            b'n' => self.literal(b"null"),
            _ => self.number().map(|_| ()),
        }
    }
}

/// The decimal digit at `b[i]`, if there is one.
fn digit(b: &[u8], i: usize) -> Option<u8> {
    let d = b.get(i)?.wrapping_sub(b'0');
    (d < 10).then_some(d)
}

/// The eight ASCII digits at `b[i..i + 8]` as one number, if they are all digits (eight at a
/// time, as in `fast_float`: the numbers' digits are most of the messages' bytes).
fn eight_digits(b: &[u8], i: usize) -> Option<u64> {
    let bytes: [u8; 8] = b.get(i..i + 8)?.try_into().ok()?;
    let v = u64::from_le_bytes(bytes);
    let above = v.wrapping_add(0x4646_4646_4646_4646);
    let below = v.wrapping_sub(0x3030_3030_3030_3030);
    if (above | below) & 0x8080_8080_8080_8080 != 0 {
        return None;
    }
    // Pairs, then fours, then all eight (the first digit is the lowest byte).
    let v = below.wrapping_mul(10).wrapping_add(below >> 8);
    let low = (v & 0x0000_00FF_0000_00FF).wrapping_mul(100 + (1_000_000 << 32));
    let high = ((v >> 16) & 0x0000_00FF_0000_00FF).wrapping_mul(1 + (10_000 << 32));
    Some(u64::from((low.wrapping_add(high) >> 32) as u32))
}

/// A number as scanned: its text, and `mantissa` times ten to the `exponent`, read on the way.
#[derive(Default)]
struct Number<'a> {
    text: &'a str,
    negative: bool,
    /// No fraction, no exponent.
    integer: bool,
    /// The significant digits (from the first non-zero one), as an integer: exact if there
    /// are at most 19 of them.
    mantissa: u64,
    /// Significant digits (the zeros after the last non-zero one too).
    digits: u32,
    exponent: i64,
}

/// Powers of ten a double holds exactly.
const EXACT_POWERS: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

impl Number<'_> {
    /// The digits from `b[i]` on into the mantissa (wrapping past 19 of them: then `digits`
    /// says so); returns the index after them.
    fn read_digits(&mut self, b: &[u8], mut i: usize) -> usize {
        while let Some(v) = eight_digits(b, i) {
            self.mantissa = self.mantissa.wrapping_mul(100_000_000).wrapping_add(v);
            self.digits += 8;
            i += 8;
        }
        while let Some(d) = digit(b, i) {
            self.mantissa = self.mantissa.wrapping_mul(10).wrapping_add(u64::from(d));
            self.digits += 1;
            i += 1;
        }
        i
    }

    /// The number as `f64`, correctly rounded, where that is quick (`None`: the standard
    /// library's parser, correctly rounded as well, reads the text):
    ///
    /// - Clinger's fast path: a mantissa a double holds exactly, times or divided by a power of
    ///   ten it holds exactly (IEEE 754 rounds the one product or quotient correctly);
    /// - a mantissa of up to 19 digits divided by such a power (most of the recordings' numbers:
    ///   17 significant digits after the point): the quotient in doubles, then checked, and
    ///   corrected, against the halfway points to its neighbours in exact integer arithmetic.
    fn fast_f64(&self) -> Option<f64> {
        if self.digits > 19 {
            return None;
        }
        let x = if self.mantissa == 0 {
            0.0
        } else if self.exponent >= 0 {
            if self.mantissa > 1 << 53 {
                return None;
            }
            self.mantissa as f64 * EXACT_POWERS.get(usize::try_from(self.exponent).ok()?)?
        } else {
            exact_quotient(self.mantissa, usize::try_from(-self.exponent).ok()?)?
        };
        Some(if self.negative { -x } else { x })
    }
}

/// `w / 10^k` (`k` ≤ 22) correctly rounded to a double (round half to even), or `None` where
/// it falls outside the normal doubles below 2^53 (the standard library's parser then reads
/// the text).
///
/// The product of the doubles nearest `w` and `10^-k` (a multiplication, not a division: the
/// division's latency was most of the time) is within two units in the last place of
/// `w / 10^k`. With it `m · 2^e` (`m` of 53 bits), `w / 10^k` is compared with the halfway
/// points `(2m ± 1) · 2^(e-1)` to its neighbours exactly, as `w · 2^(1-e)` against
/// `(2m ± 1) · 10^k` in 128-bit integers (below 2^128: `2^54 · 10^22 < 2^128`); the
/// candidate moves to its neighbour until `w / 10^k` lies between them.
fn exact_quotient(w: u64, k: usize) -> Option<f64> {
    let power = POWERS_OF_TEN.get(k).copied()?;
    let mut x = w as f64 * RECIPROCALS.get(k).copied()?;
    for _ in 0..6 {
        let bits = x.to_bits();
        let biased = (bits >> 52) as i64;
        if biased == 0 || biased >= 0x7ff {
            return None;
        }
        let m = u128::from((bits & ((1 << 52) - 1)) | (1 << 52));
        // x = m · 2^e, and the halfway points are (2m ± 1) · 2^(e-1).
        let shift = u32::try_from(1 - (biased - 1075)).ok()?;
        let scaled = u128::from(w).checked_shl(shift)?;
        if scaled >> shift != u128::from(w) {
            return None;
        }
        let upper = (2 * m + 1) * power;
        // At the bottom of a binade the neighbour below is half as far.
        let (lower, scaled_low) = if m == 1 << 52 {
            ((4 * m - 1) * power, scaled.checked_mul(2)?)
        } else {
            ((2 * m - 1) * power, scaled)
        };
        if scaled > upper {
            x = f64::from_bits(bits + 1);
        } else if scaled_low < lower {
            x = f64::from_bits(bits - 1);
        } else if (scaled == upper || scaled_low == lower) && m & 1 == 1 {
            // Halfway: to the even neighbour.
            return Some(f64::from_bits(if scaled == upper {
                bits + 1
            } else {
                bits - 1
            }));
        } else {
            return Some(x);
        }
    }
    None
}

/// The doubles nearest `10^-k`, `k` ≤ 22.
const RECIPROCALS: [f64; 23] = [
    1e0, 1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12, 1e-13, 1e-14,
    1e-15, 1e-16, 1e-17, 1e-18, 1e-19, 1e-20, 1e-21, 1e-22,
];

/// `10^k` as integers, `k` ≤ 22.
const POWERS_OF_TEN: [u128; 23] = {
    let mut p = [1u128; 23];
    let mut k = 1;
    while k < 23 {
        p[k] = p[k - 1] * 10;
        k += 1;
    }
    p
};

/// The fields of a message met so far, to refuse one met twice (`serde_json` does).
#[derive(Default)]
pub(super) struct Seen(u64);

impl Seen {
    /// Field `bit` is met: `None` if it was already.
    pub(super) fn first(&mut self, bit: u32) -> Option<()> {
        let m = 1u64 << bit;
        if self.0 & m != 0 {
            return None;
        }
        self.0 |= m;
        Some(())
    }

    /// Whether every field of `mask` (bit `i`: field `i`) was met.
    pub(super) fn all(&self, mask: u64) -> bool {
        self.0 & mask == mask
    }
}

#[cfg(test)]
mod tests {
    use super::Scan;

    /// A small deterministic generator (xorshift64*).
    struct Rng(u64);

    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
        }

        fn below(&mut self, n: u64) -> u64 {
            self.next() % n
        }
    }

    /// The scanner's number, if it takes the text whole.
    fn scanned(text: &str) -> Option<f64> {
        let mut s = Scan::new(text.as_bytes())?;
        let x = s.f64()?;
        s.end().map(|()| x)
    }

    /// The scanner takes `text` as `serde_json` does, to the bit, or leaves it to it.
    fn same(text: &str) {
        let fast = scanned(text).map(f64::to_bits);
        let reference = serde_json::from_str::<f64>(text).ok().map(f64::to_bits);
        match fast {
            Some(_) => assert_eq!(fast, reference, "{text}"),
            None => assert!(
                reference.is_none()
                    || !text.starts_with(['-', '0', '1', '2', '3', '4', '5', '6', '7', '8', '9']),
                "{text}: not taken, though serde_json reads it"
            ),
        }
    }

    #[test]
    fn numbers_read_as_serde_json_reads_them() {
        for t in [
            "0",
            "-0",
            "0.0",
            "-0.0",
            "1",
            "-1",
            "1e22",
            "1e23",
            "-1e-22",
            "1e-23",
            "9007199254740992",
            "9007199254740993",
            "9007199254740993.0",
            "18446744073709551615",
            "18446744073709551616",
            "123456789012345678901234567890",
            "0.1",
            "0.30000000000000004",
            "2.2250738585072011e-308",
            "2.2250738585072014e-308",
            "4.9e-324",
            "2e-324",
            "1e-400",
            "1.7976931348623157e308",
            "1.7976931348623159e308",
            "1e309",
            "1e400",
            "1E5",
            "1e+5",
            "0.000000000000000000000000000001",
            "1.00000000000000000000000000001",
            "7.261",
            "-4.5",
            "0.6718299999999999",
            "0.7071067811865476",
            " 1.5 ",
        ] {
            same(t);
        }
        for t in [
            "01", "1.", ".5", "+1", "-", "1e", "1e+", "--1", "1.5.2", "inf", "NaN", "0x10",
        ] {
            assert_eq!(scanned(t), None, "{t}");
        }
    }

    #[test]
    fn every_double_reads_back_as_serde_json_reads_it() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        for i in 0..200_000u64 {
            let x = match i % 3 {
                0 => f64::from_bits(rng.next()),
                // Values of the recordings' size: joint angles, voltages, microseconds.
                1 => (rng.next() as f64 / u64::MAX as f64 - 0.5) * 100.0,
                _ => (rng.next() as f64 / u64::MAX as f64) * 1e-4,
            };
            if x.is_finite() {
                same(&serde_json::to_string(&x).unwrap());
            }
        }
    }

    #[test]
    fn decimal_texts_read_as_serde_json_reads_them() {
        let mut rng = Rng(12345);
        for _ in 0..200_000 {
            let mut t = String::new();
            if rng.below(2) == 0 {
                t.push('-');
            }
            let int = rng.below(12);
            if int == 0 {
                t.push('0');
            } else {
                t.push(char::from(b'1' + rng.below(9) as u8));
                for _ in 1..int {
                    t.push(char::from(b'0' + rng.below(10) as u8));
                }
            }
            let frac = rng.below(24);
            if frac > 0 {
                t.push('.');
                let zeros = rng.below(frac);
                for k in 0..frac {
                    let d = if k < zeros { 0 } else { rng.below(10) as u8 };
                    t.push(char::from(b'0' + d));
                }
            }
            if rng.below(3) == 0 {
                t.push(['e', 'E'][rng.below(2) as usize]);
                t.push_str(["", "+", "-"][rng.below(3) as usize]);
                t.push_str(&rng.below(330).to_string());
            }
            same(&t);
        }
    }

    /// The quick paths' own answer (`None`: the standard library's parser).
    fn quick(text: &str) -> Option<f64> {
        Scan::new(text.as_bytes())?.number()?.fast_f64()
    }

    #[test]
    fn the_recordings_numbers_take_the_quick_paths() {
        let mut rng = Rng(5);
        for i in 0..100_000 {
            let scale = [1e-6, 1e-3, 1.0, 100.0][i % 4];
            let x = (rng.next() as f64 / u64::MAX as f64 - 0.5) * scale;
            let t = serde_json::to_string(&x).unwrap();
            if t.contains('e') {
                continue;
            }
            let q = quick(&t).unwrap_or_else(|| panic!("{t}: not taken"));
            assert_eq!(q.to_bits(), x.to_bits(), "{t}");
        }
    }

    #[test]
    fn quotients_of_any_mantissa_are_correctly_rounded() {
        let mut rng = Rng(2024);
        for _ in 0..300_000 {
            let w = (rng.next() % 10_000_000_000_000_000_000) >> rng.below(60);
            let k = 1 + rng.below(22) as usize;
            let reference: f64 = format!("{w}e-{k}").parse().unwrap();
            if let Some(x) = super::exact_quotient(w, k) {
                assert_eq!(x.to_bits(), reference.to_bits(), "{w}e-{k}");
            } else {
                // Only zero and quotients past 2^53 are left to the standard library.
                assert!(w == 0 || reference >= 2f64.powi(52), "{w}e-{k} not taken");
            }
        }
    }

    #[test]
    fn halfway_cases_round_to_even() {
        // (2m + 1) · 2^(e-1) with 2^(1-e) = 2^k written with k decimals: w = (2m + 1) · 5^k.
        let mut rng = Rng(99);
        for _ in 0..100_000 {
            let k = 1 + rng.below(4) as u32;
            let m = (1u64 << 52) | (rng.next() >> 12);
            let Some(w) = (2 * m + 1).checked_mul(5u64.pow(k)) else {
                continue;
            };
            let digits = w.to_string();
            if digits.len() > 19 {
                continue;
            }
            let (int, frac) = digits.split_at(digits.len() - k as usize);
            let t = format!("{int}.{frac}");
            let reference = serde_json::from_str::<f64>(&t).unwrap();
            assert_eq!(
                quick(&t).map(f64::to_bits),
                Some(reference.to_bits()),
                "{t}"
            );
            assert_eq!(
                scanned(&t).map(f64::to_bits),
                Some(reference.to_bits()),
                "{t}"
            );
            // Either side of the halfway point.
            for w in [w - 1, w + 1] {
                let digits = w.to_string();
                let (int, frac) = digits.split_at(digits.len() - k as usize);
                same(&format!("{int}.{frac}"));
            }
        }
    }

    #[test]
    fn eight_digits_at_a_time() {
        let mut rng = Rng(77);
        for _ in 0..100_000 {
            let b: Vec<u8> = (0..8)
                .map(|_| match rng.below(4) {
                    0 => rng.below(256) as u8,
                    _ => b'0' + rng.below(10) as u8,
                })
                .collect();
            let expected = b
                .iter()
                .all(u8::is_ascii_digit)
                .then(|| std::str::from_utf8(&b).unwrap().parse::<u64>().unwrap());
            assert_eq!(super::eight_digits(&b, 0), expected, "{b:?}");
        }
        assert_eq!(super::eight_digits(b"99999999", 0), Some(99_999_999));
        assert_eq!(super::eight_digits(b"9999999", 0), None);
    }

    #[test]
    fn integers_and_structure() {
        let u = |t: &str| {
            let mut s = Scan::new(t.as_bytes())?;
            let x = s.u64()?;
            s.end().map(|()| x)
        };
        assert_eq!(u("0"), Some(0));
        assert_eq!(u("18446744073709551615"), Some(u64::MAX));
        assert_eq!(u("18446744073709551616"), None);
        assert_eq!(u("1234567890123456789"), Some(1_234_567_890_123_456_789));
        for t in ["-0", "-1", "1.0", "1e3", "01", "\"1\""] {
            assert_eq!(u(t), None, "{t}");
        }
        let skip =
            |t: &str| Scan::new(t.as_bytes()).and_then(|mut s| s.skip().and_then(|()| s.end()));
        assert!(skip(r#"{"a":[1,2.5,{"b":null}],"c":"x y","d":true,"e":false}"#).is_some());
        for t in [
            r#"{"a":1,}"#,
            r#"[1,]"#,
            r#"{"a" 1}"#,
            r#""a\"b""#,
            "\"\u{e9}\"",
            "[1] x",
            "nul",
        ] {
            assert!(skip(t).is_none(), "{t}");
        }
        let deep = "[".repeat(40) + &"]".repeat(40);
        assert!(skip(&deep).is_none());
    }
}
