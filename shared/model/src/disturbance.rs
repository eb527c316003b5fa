//! Disturbance torques `d(t)` on the joints (`M qdd + h + d = K V`), as profiles that can be
//! scheduled, sent to the plant over IPC ([`DisturbanceEntry`] is a fixed-size sample) and
//! evaluated at any time, in particular at the RK4 stage times.
//!
//! A profile is active on `[start, end)` of simulated time; inside it, `tau = t - start`.
//! Overlapping profiles add up.

use crate::integrator::Disturbance;
use crate::{Vec6, N_JOINTS};

/// Shape of a disturbance profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum ProfileKind {
    /// Eq. 29 as docs/paper.md reads it:
    /// `7.5 sin(4.3575 tau) + 3.5 sin(9.825 tau) + 3.5 sin(2.7075 tau) - 4.5` N m.
    Paper = 0,
    /// Eq. 29 as printed: `7.5 sin(4.3575 tau) + 3.5 sin(9.825) + 3.5 sin(2.7075) - 4.5` N m
    /// (the second and third terms are constants).
    PaperLiteral = 1,
    /// `amp` while active.
    Step = 2,
    /// `amp sin(2 pi freq tau + phase)`.
    Sine = 3,
    /// `amp` for `width` seconds from `start` (a rectangular pulse).
    Impulse = 4,
    /// From 0 at `start` linearly to `amp` at `end`.
    Ramp = 5,
    /// Seeded band-limited noise of RMS `amp`, frequencies up to `freq` Hz.
    Noise = 6,
}

impl ProfileKind {
    /// Every kind with its name (as in `--inject` and `[[fault]]`).
    pub const ALL: [(ProfileKind, &'static str); 7] = [
        (ProfileKind::Paper, "paper"),
        (ProfileKind::PaperLiteral, "paper-literal"),
        (ProfileKind::Step, "step"),
        (ProfileKind::Sine, "sine"),
        (ProfileKind::Impulse, "impulse"),
        (ProfileKind::Ramp, "ramp"),
        (ProfileKind::Noise, "noise"),
    ];

    /// Decode a wire value.
    pub fn from_wire(v: u32) -> Option<Self> {
        Self::ALL.iter().map(|(k, _)| *k).find(|k| *k as u32 == v)
    }

    /// The name of the kind.
    pub fn name(self) -> &'static str {
        Self::ALL
            .iter()
            .find(|(k, _)| *k == self)
            .map(|(_, n)| *n)
            .unwrap_or("?")
    }

    /// Parse a name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().find(|(_, n)| *n == name).map(|(k, _)| *k)
    }
}

/// Every joint, as a [`DisturbanceEntry::joint_mask`].
pub const ALL_JOINTS: u32 = (1 << N_JOINTS) - 1;

/// One scheduled disturbance profile: fixed-size and self-contained (`#[repr(C)]`, no
/// pointers), so the runtime can send it as it is (`puma_messages::WireDisturbance`).
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct DisturbanceEntry {
    /// [`ProfileKind`] as `u32`.
    pub profile: u32,
    /// Bit `i` set: applies to joint `i + 1`.
    pub joint_mask: u32,
    /// Start of the active interval, s of simulated time.
    pub start_s: f64,
    /// End of the active interval (exclusive), s; `f64::INFINITY` for "until the end".
    pub end_s: f64,
    /// Amplitude, N m (step, sine, impulse, ramp final value, noise RMS).
    pub amp: f64,
    /// Frequency, Hz (sine), or bandwidth, Hz (noise).
    pub freq_hz: f64,
    /// Phase, rad (sine).
    pub phase_rad: f64,
    /// Width, s (impulse).
    pub width_s: f64,
    /// Seed (noise).
    pub seed: u64,
}

impl DisturbanceEntry {
    /// The eq. 29 disturbance on every joint for the whole run.
    pub fn paper_all_joints() -> Self {
        DisturbanceEntry {
            profile: ProfileKind::Paper as u32,
            joint_mask: ALL_JOINTS,
            start_s: 0.0,
            end_s: f64::INFINITY,
            amp: 0.0,
            freq_hz: 0.0,
            phase_rad: 0.0,
            width_s: 0.0,
            seed: 0,
        }
    }

    /// The end of the interval in which the entry is non-zero (impulses end after `width`).
    pub fn effective_end(&self) -> f64 {
        if self.profile == ProfileKind::Impulse as u32 {
            (self.start_s + self.width_s).min(self.end_s)
        } else {
            self.end_s
        }
    }
}

/// Tolerance on the interval ends, s, so that `k * dt` computed in floating point lands on the
/// tick a schedule names.
const EDGE_EPS: f64 = 1e-9;

/// Number of sinusoids summed for band-limited noise.
const NOISE_COMPONENTS: usize = 24;

/// splitmix64: a small, well-mixed deterministic generator for seeded noise.
#[inline]
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A uniform number in [0, 1) from the generator.
#[inline]
pub fn unit_uniform(state: &mut u64) -> f64 {
    (splitmix64(state) >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A profile ready for evaluation (noise tables expanded once).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Active {
    entry: DisturbanceEntry,
    kind: ProfileKind,
    end: f64,
    /// Noise: angular frequencies, rad/s, and phases, rad.
    omega: [f64; NOISE_COMPONENTS],
    phase: [f64; NOISE_COMPONENTS],
}

impl Active {
    fn new(entry: DisturbanceEntry, kind: ProfileKind) -> Self {
        let mut omega = [0.0; NOISE_COMPONENTS];
        let mut phase = [0.0; NOISE_COMPONENTS];
        if kind == ProfileKind::Noise {
            let mut s = entry.seed;
            for i in 0..NOISE_COMPONENTS {
                // Frequencies spread over (0, bandwidth], phases uniform.
                omega[i] =
                    2.0 * core::f64::consts::PI * entry.freq_hz * (1.0 - unit_uniform(&mut s));
                phase[i] = 2.0 * core::f64::consts::PI * unit_uniform(&mut s);
            }
        }
        Active {
            entry,
            kind,
            end: entry.effective_end(),
            omega,
            phase,
        }
    }

    /// The scalar profile value at `t`, 0 outside the active interval.
    #[inline]
    fn value(&self, t: f64) -> f64 {
        let e = &self.entry;
        if !(t + EDGE_EPS >= e.start_s && t + EDGE_EPS < self.end) {
            return 0.0;
        }
        let tau = t - e.start_s;
        // The paper's profiles are scaled by `amp` (0: the paper's amplitude, a factor of 1).
        let scale = if e.amp == 0.0 { 1.0 } else { e.amp };
        match self.kind {
            ProfileKind::Paper => {
                (7.5 * (4.3575 * tau).sin()
                    + 3.5 * (9.825 * tau).sin()
                    + 3.5 * (2.7075 * tau).sin()
                    - 4.5)
                    * scale
            }
            ProfileKind::PaperLiteral => {
                (7.5 * (4.3575 * tau).sin() + 3.5 * 9.825f64.sin() + 3.5 * 2.7075f64.sin() - 4.5)
                    * scale
            }
            ProfileKind::Step | ProfileKind::Impulse => e.amp,
            ProfileKind::Sine => {
                e.amp * (2.0 * core::f64::consts::PI * e.freq_hz * tau + e.phase_rad).sin()
            }
            ProfileKind::Ramp => {
                let span = e.end_s - e.start_s;
                if span.is_finite() && span > 0.0 {
                    e.amp * (tau / span).clamp(0.0, 1.0)
                } else {
                    e.amp
                }
            }
            ProfileKind::Noise => {
                let scale = e.amp * (2.0 / NOISE_COMPONENTS as f64).sqrt();
                let mut sum = 0.0;
                for i in 0..NOISE_COMPONENTS {
                    sum += (self.omega[i] * tau + self.phase[i]).sin();
                }
                scale * sum
            }
        }
    }
}

/// Why an entry cannot be added.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum DisturbanceError {
    /// The set is full.
    #[error("at most {max} disturbance profiles can be active at once")]
    Full {
        /// Capacity.
        max: usize,
    },
    /// The entry names an unknown profile or no joint, or has a non-finite parameter.
    #[error("invalid disturbance entry: {0}")]
    Invalid(&'static str),
}

/// Maximum number of profiles in a [`DisturbanceSet`].
pub const MAX_DISTURBANCES: usize = 16;

/// The disturbance profiles acting on the plant; evaluates `d(t)` as their sum.
/// Fixed capacity, allocation-free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisturbanceSet {
    items: [Option<Active>; MAX_DISTURBANCES],
    len: usize,
}

impl Default for DisturbanceSet {
    fn default() -> Self {
        Self::new()
    }
}

impl DisturbanceSet {
    /// No disturbance.
    pub const fn new() -> Self {
        DisturbanceSet {
            items: [None; MAX_DISTURBANCES],
            len: 0,
        }
    }

    /// Validate an entry (as received over IPC).
    pub fn validate(entry: &DisturbanceEntry) -> Result<ProfileKind, DisturbanceError> {
        let kind = ProfileKind::from_wire(entry.profile)
            .ok_or(DisturbanceError::Invalid("unknown profile"))?;
        if entry.joint_mask == 0 || entry.joint_mask & !ALL_JOINTS != 0 {
            return Err(DisturbanceError::Invalid(
                "joint mask names no joint or a joint > 6",
            ));
        }
        let finite = [
            entry.start_s,
            entry.amp,
            entry.freq_hz,
            entry.phase_rad,
            entry.width_s,
        ]
        .iter()
        .all(|x| x.is_finite());
        if !finite || entry.end_s.is_nan() {
            return Err(DisturbanceError::Invalid("non-finite parameter"));
        }
        Ok(kind)
    }

    /// Add a profile.
    pub fn push(&mut self, entry: DisturbanceEntry) -> Result<(), DisturbanceError> {
        let kind = Self::validate(&entry)?;
        if self.len == MAX_DISTURBANCES {
            return Err(DisturbanceError::Full {
                max: MAX_DISTURBANCES,
            });
        }
        self.items[self.len] = Some(Active::new(entry, kind));
        self.len += 1;
        Ok(())
    }

    /// Remove every profile.
    pub fn clear(&mut self) {
        *self = Self::new();
    }

    /// Number of profiles.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there is no profile.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The scheduled entries.
    pub fn entries(&self) -> impl Iterator<Item = &DisturbanceEntry> {
        self.items[..self.len].iter().flatten().map(|a| &a.entry)
    }
}

impl Disturbance for DisturbanceSet {
    #[inline]
    fn torque(&self, t: f64) -> Vec6 {
        let mut d = Vec6::zeros();
        for a in self.items[..self.len].iter().flatten() {
            let v = a.value(t);
            if v != 0.0 {
                for (i, di) in d.iter_mut().enumerate() {
                    if a.entry.joint_mask & (1 << i) != 0 {
                        *di += v;
                    }
                }
            }
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(kind: ProfileKind, mask: u32, start: f64, end: f64) -> DisturbanceEntry {
        DisturbanceEntry {
            profile: kind as u32,
            joint_mask: mask,
            start_s: start,
            end_s: end,
            amp: 2.0,
            freq_hz: 5.0,
            phase_rad: 0.0,
            width_s: 0.01,
            seed: 7,
        }
    }

    #[test]
    fn paper_profile_is_eq_29() {
        let mut set = DisturbanceSet::new();
        set.push(DisturbanceEntry::paper_all_joints()).unwrap();
        let t: f64 = 1.234;
        let expected =
            7.5 * (4.3575 * t).sin() + 3.5 * (9.825 * t).sin() + 3.5 * (2.7075 * t).sin() - 4.5;
        assert_eq!(set.torque(t), Vec6::repeat(expected));
        assert_eq!(set.torque(0.0), Vec6::repeat(-4.5));
    }

    #[test]
    fn step_is_active_on_its_ticks_only_and_profiles_add() {
        let mut set = DisturbanceSet::new();
        set.push(entry(ProfileKind::Step, 0b10, 2.0, 3.0)).unwrap();
        set.push(entry(ProfileKind::Step, 0b10, 2.5, 3.0)).unwrap();
        let dt = 1e-3;
        for k in 0..4000u64 {
            let d = set.torque(k as f64 * dt)[1];
            let expected = match k {
                2000..=2499 => 2.0,
                2500..=2999 => 4.0,
                _ => 0.0,
            };
            assert_eq!(d, expected, "tick {k}");
            assert_eq!(set.torque(k as f64 * dt)[0], 0.0);
        }
    }

    #[test]
    fn impulse_ramp_sine_noise() {
        let mut s = DisturbanceSet::new();
        s.push(entry(ProfileKind::Impulse, 1, 1.0, f64::INFINITY))
            .unwrap();
        assert_eq!(s.torque(1.005)[0], 2.0);
        assert_eq!(s.torque(1.02)[0], 0.0);
        let mut r = DisturbanceSet::new();
        r.push(entry(ProfileKind::Ramp, 1, 1.0, 2.0)).unwrap();
        assert!((r.torque(1.5)[0] - 1.0).abs() < 1e-12);
        let mut n = DisturbanceSet::new();
        n.push(entry(ProfileKind::Noise, 1, 0.0, 100.0)).unwrap();
        let samples: Vec<f64> = (0..100_000).map(|k| n.torque(k as f64 * 1e-3)[0]).collect();
        let rms = (samples.iter().map(|x| x * x).sum::<f64>() / samples.len() as f64).sqrt();
        assert!((rms - 2.0).abs() < 0.3, "noise rms {rms}");
        // Same seed, same values.
        let mut n2 = DisturbanceSet::new();
        n2.push(entry(ProfileKind::Noise, 1, 0.0, 100.0)).unwrap();
        assert_eq!(n.torque(3.21), n2.torque(3.21));
    }

    #[test]
    fn invalid_entries_are_rejected() {
        let mut set = DisturbanceSet::new();
        let mut e = entry(ProfileKind::Step, 0, 0.0, 1.0);
        assert!(set.push(e).is_err());
        e.joint_mask = 1 << 7;
        assert!(set.push(e).is_err());
        e.joint_mask = 1;
        e.profile = 99;
        assert!(set.push(e).is_err());
        e.profile = 2;
        e.amp = f64::NAN;
        assert!(set.push(e).is_err());
        for _ in 0..MAX_DISTURBANCES {
            set.push(entry(ProfileKind::Step, 1, 0.0, 1.0)).unwrap();
        }
        assert!(matches!(
            set.push(entry(ProfileKind::Step, 1, 0.0, 1.0)),
            Err(DisturbanceError::Full { .. })
        ));
    }
}
