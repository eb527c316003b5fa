//! The chattering measure `control.hf_rms_v`: the RMS of the applied voltage after a causal
//! 4th-order Butterworth high-pass at [`HF_CUTOFF_HZ`], computed tick by tick.
//!
//! Definition (issue #11): for each joint, the applied-voltage series (one sample per tick of
//! simulated time, starting at rest) goes through the filter of
//! `scipy.signal.butter(4, 50, "highpass", fs = 1 / dt)` applied as
//! `scipy.signal.lfilter(b, a, v)` (direct form II transposed, zero initial state), and the
//! measure is `sqrt(mean(y^2))` over every sample. Unlike an FFT of the whole run, a slow or
//! constant voltage contributes nothing once the start transient has died out (a few tens of
//! milliseconds), so the value does not depend on where the run ends.
//!
//! [`ChatterFilter`] is the streaming form: fixed size, no allocation, one `push` per sample, its
//! [`ChatterFilter::rms`] readable at any time (a live monitor can show it). [`ChatterMeter`]
//! feeds it from states numbered by `seq` and fills skipped ticks with the held voltage, so the
//! series stays uniformly sampled. [`hf_rms`] is the measure of a whole [`RunRecord`]; the
//! summary of a run and `review` (the summary rebuilt from an MCAP file) both use it.
//!
//! The coefficients are designed here as scipy does: analog Butterworth prototype, low-pass to
//! high-pass at the pre-warped cut-off, bilinear transform, zeros and poles expanded to
//! polynomials (`supervisor/tests/data/butterworth_scipy.json` holds scipy's values).

use puma_model::{Vec6, N_JOINTS};

/// Cut-off of the chattering measure, Hz.
pub const HF_CUTOFF_HZ: f64 = 50.0;

/// Order of the Butterworth high-pass.
pub const ORDER: usize = 4;

/// Minimal complex arithmetic for the design (the per-sample path is real).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Complex {
    re: f64,
    im: f64,
}

impl Complex {
    const fn new(re: f64, im: f64) -> Self {
        Complex { re, im }
    }

    fn real(re: f64) -> Self {
        Complex::new(re, 0.0)
    }

    fn add(self, o: Complex) -> Complex {
        Complex::new(self.re + o.re, self.im + o.im)
    }

    fn sub(self, o: Complex) -> Complex {
        Complex::new(self.re - o.re, self.im - o.im)
    }

    fn mul(self, o: Complex) -> Complex {
        Complex::new(
            self.re * o.re - self.im * o.im,
            self.re * o.im + self.im * o.re,
        )
    }

    /// Division by Smith's method, as numpy divides complex numbers (with the reciprocal of the
    /// scaled denominator, so the results agree to the last bit).
    fn div(self, o: Complex) -> Complex {
        if o.re.abs() >= o.im.abs() {
            let rat = o.im / o.re;
            let scl = 1.0 / (o.re + o.im * rat);
            Complex::new(
                (self.re + self.im * rat) * scl,
                (self.im - self.re * rat) * scl,
            )
        } else {
            let rat = o.re / o.im;
            let scl = 1.0 / (o.im + o.re * rat);
            Complex::new(
                (self.re * rat + self.im) * scl,
                (self.im * rat - self.re) * scl,
            )
        }
    }
}

/// `(b, a)` of the digital Butterworth high-pass of order [`ORDER`] at `cutoff_hz` for a step of
/// `dt_s`, as `scipy.signal.butter(4, cutoff_hz, "highpass", fs=1/dt_s)` returns them (`a[0] = 1`).
/// `None` unless `0 < cutoff_hz < 1 / (2 dt_s)` (scipy raises there).
pub fn butterworth_highpass(
    cutoff_hz: f64,
    dt_s: f64,
) -> Option<([f64; ORDER + 1], [f64; ORDER + 1])> {
    let fs = 1.0 / dt_s;
    // Normalised to Nyquist, then pre-warped with scipy's internal fs = 2.
    let wn = 2.0 * cutoff_hz / fs;
    if !(wn > 0.0 && wn < 1.0) {
        return None;
    }
    let fs_design = 2.0;
    let warped = 2.0 * fs_design * (std::f64::consts::PI * wn / fs_design).tan();
    // Analog prototype: poles -exp(j pi m / (2N)), m = -N+1, -N+3, .., N-1; no zeros; gain 1.
    let mut p = [Complex::real(0.0); ORDER];
    for (i, pole) in p.iter_mut().enumerate() {
        let m = (2 * i) as f64 - (ORDER as f64 - 1.0);
        let theta = std::f64::consts::PI * m / (2 * ORDER) as f64;
        *pole = Complex::new(-theta.cos(), -theta.sin());
    }
    // Low-pass to high-pass: p -> wo / p, the N zeros at infinity move to 0,
    // k_hp = k * real(prod(-z) / prod(-p)) with no zeros.
    let prod_neg_p = p.iter().fold(Complex::real(1.0), |acc, x| {
        acc.mul(Complex::real(0.0).sub(*x))
    });
    let k_hp = Complex::real(1.0).div(prod_neg_p).re;
    let p_hp = p.map(|x| Complex::real(warped).div(x));
    // Bilinear transform with fs2 = 2 fs: z -> (fs2 + z) / (fs2 - z); the zeros at 0 go to 1
    // (the relative degree is then 0: no zeros added at -1).
    let fs2 = Complex::real(2.0 * fs_design);
    let p_z = p_hp.map(|x| fs2.add(x).div(fs2.sub(x)));
    let prod_fs2_z = fs2.re.powi(ORDER as i32);
    let prod_fs2_p = p_hp
        .iter()
        .fold(Complex::real(1.0), |acc, x| acc.mul(fs2.sub(*x)));
    let k_z = k_hp * Complex::real(prod_fs2_z).div(prod_fs2_p).re;
    // b = k poly(ones), a = real(poly(p_z)) (the poles come in conjugate pairs). numpy's poly
    // convolves with [1, -r] root by root; its complex dot product sums the four real products
    // separately (re = sum(ar br) - sum(ai bi), im = sum(ar bi) + sum(ai br)): done the same way
    // here, the coefficients come out bit for bit as scipy's.
    let poly = |roots: &[Complex; ORDER]| {
        let mut c = [Complex::real(0.0); ORDER + 1];
        c[0] = Complex::real(1.0);
        for (n, r) in roots.iter().enumerate() {
            let v = [Complex::real(1.0), Complex::real(0.0).sub(*r)];
            let old = c;
            for (j, out) in c.iter_mut().enumerate().take(n + 2) {
                let (mut rr, mut ii, mut ri, mut ir) = (0.0, 0.0, 0.0, 0.0);
                for (i, a) in old.iter().enumerate().take(n + 1) {
                    if let Some(b) = j.checked_sub(i).and_then(|d| v.get(d)) {
                        rr += a.re * b.re;
                        ii += a.im * b.im;
                        ri += a.re * b.im;
                        ir += a.im * b.re;
                    }
                }
                *out = Complex::new(rr - ii, ri + ir);
            }
        }
        c
    };
    let ones = [Complex::real(1.0); ORDER];
    let b = poly(&ones).map(|c| k_z * c.re);
    let a = poly(&p_z).map(|c| c.re);
    Some((b, a))
}

/// The high-pass of the chattering measure on the six joints, applied sample by sample, with the
/// running sum of squares of its output. Fixed size; [`ChatterFilter::push`] never allocates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChatterFilter {
    b: [f64; ORDER + 1],
    a: [f64; ORDER + 1],
    /// Direct-form-II-transposed state per joint (zero at the start: the series starts at rest).
    z: [[f64; ORDER]; N_JOINTS],
    /// Sum of the squared outputs per joint, with its Neumaier compensation.
    sum_sq: [f64; N_JOINTS],
    comp: [f64; N_JOINTS],
    samples: u64,
}

impl ChatterFilter {
    /// The filter of `control.hf_rms_v` for a step of `dt_s` ([`HF_CUTOFF_HZ`]).
    pub fn new(dt_s: f64) -> Self {
        Self::with_cutoff(dt_s, HF_CUTOFF_HZ)
    }

    /// The same filter with another cut-off. When the cut-off is not below the Nyquist frequency
    /// nothing above it can be represented: the filter outputs 0.
    pub fn with_cutoff(dt_s: f64, cutoff_hz: f64) -> Self {
        let (b, a) = butterworth_highpass(cutoff_hz, dt_s).unwrap_or(([0.0; ORDER + 1], {
            let mut a = [0.0; ORDER + 1];
            a[0] = 1.0;
            a
        }));
        ChatterFilter {
            b,
            a,
            z: [[0.0; ORDER]; N_JOINTS],
            sum_sq: [0.0; N_JOINTS],
            comp: [0.0; N_JOINTS],
            samples: 0,
        }
    }

    /// The coefficients `(b, a)` in use.
    pub fn coefficients(&self) -> (&[f64; ORDER + 1], &[f64; ORDER + 1]) {
        (&self.b, &self.a)
    }

    /// Filter one sample of the six voltages (V) and return the filtered sample.
    #[inline]
    pub fn push(&mut self, v: &[f64; N_JOINTS]) -> [f64; N_JOINTS] {
        let (b, a) = (&self.b, &self.a);
        let mut out = [0.0; N_JOINTS];
        for i in 0..N_JOINTS {
            let x = v[i];
            let z = &mut self.z[i];
            // lfilter's direct form II transposed, a[0] = 1.
            let y = b[0] * x + z[0];
            for j in 0..ORDER - 1 {
                z[j] = b[j + 1] * x + z[j + 1] - a[j + 1] * y;
            }
            z[ORDER - 1] = b[ORDER] * x - a[ORDER] * y;
            // Neumaier summation of y^2.
            let sq = y * y;
            let s = self.sum_sq[i] + sq;
            self.comp[i] += if self.sum_sq[i] >= sq {
                (self.sum_sq[i] - s) + sq
            } else {
                (sq - s) + self.sum_sq[i]
            };
            self.sum_sq[i] = s;
            out[i] = y;
        }
        self.samples += 1;
        out
    }

    /// [`ChatterFilter::push`] for a [`Vec6`].
    #[inline]
    pub fn push_vec(&mut self, v: &Vec6) -> [f64; N_JOINTS] {
        self.push(&(*v).into())
    }

    /// Push the same sample `count` times (a voltage held over `count` ticks).
    #[inline]
    pub fn push_held(&mut self, v: &[f64; N_JOINTS], count: u64) {
        for _ in 0..count {
            self.push(v);
        }
    }

    /// Samples pushed so far.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// Sum of the squared filtered samples per joint, V^2 (`rms^2 * samples`).
    pub fn sum_of_squares(&self) -> [f64; N_JOINTS] {
        core::array::from_fn(|i| self.sum_sq[i] + self.comp[i])
    }

    /// RMS of the filtered samples so far per joint, V (0 before the first sample).
    pub fn rms(&self) -> [f64; N_JOINTS] {
        let n = self.samples.max(1) as f64;
        self.sum_of_squares().map(|s| (s.max(0.0) / n).sqrt())
    }
}

/// [`ChatterFilter`] fed by samples numbered by tick `seq`: a sample that comes `d > 1` ticks
/// after the previous one (skipped ticks, or ticks the plant merged into one step) is the voltage
/// the plant held over those `d` steps, so it is pushed `d` times; a repeated or older `seq` is
/// ignored. The series keeps one sample per tick of simulated time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChatterMeter {
    filter: ChatterFilter,
    last_seq: Option<u64>,
}

impl ChatterMeter {
    /// A meter for a step of `dt_s`.
    pub fn new(dt_s: f64) -> Self {
        ChatterMeter {
            filter: ChatterFilter::new(dt_s),
            last_seq: None,
        }
    }

    /// The applied voltage reported by state `seq` (held over the step that ends at `seq`; the
    /// first state's is the voltage at rest before the run).
    #[inline]
    pub fn on_sample(&mut self, seq: u64, v_applied: &[f64; N_JOINTS]) {
        let count = match self.last_seq {
            None => 1,
            Some(p) if seq > p => seq - p,
            Some(_) => return,
        };
        self.filter.push_held(v_applied, count);
        self.last_seq = Some(seq);
    }

    /// The filter.
    pub fn filter(&self) -> &ChatterFilter {
        &self.filter
    }

    /// RMS so far per joint, V.
    pub fn rms(&self) -> [f64; N_JOINTS] {
        self.filter.rms()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use puma_record::alloc_counter::count_allocations;

    fn sine(f: f64, amp: f64, offset: f64, dt: f64, k: u64) -> [f64; N_JOINTS] {
        [offset + amp * (2.0 * std::f64::consts::PI * f * k as f64 * dt).sin(); N_JOINTS]
    }

    #[test]
    fn a_constant_or_slow_voltage_adds_nothing_after_the_transient() {
        let dt = 1e-3;
        for (name, signal) in [
            (
                "constant",
                &(|_k: u64| [3.0; N_JOINTS]) as &dyn Fn(u64) -> [f64; N_JOINTS],
            ),
            ("2 Hz on an offset", &|k| sine(2.0, 1.0, 4.0, dt, k)),
        ] {
            let mut f = ChatterFilter::new(dt);
            let mut energy_at = Vec::new();
            for k in 0..8000u64 {
                let y = f.push(&signal(k));
                if k >= 500 {
                    // 0.5 s after the start: the output is (almost) zero.
                    assert!(y[0].abs() < 1e-5, "{name}: y[{k}] = {}", y[0]);
                }
                if (k + 1) % 1000 == 0 {
                    energy_at.push(f.sum_of_squares()[0]);
                }
            }
            // The energy of the start transient is all there is: ending the run at 1 s, 2 s or
            // 8 s adds nothing to the sum of squares.
            let first = energy_at[0];
            assert!(first > 0.0, "{name}");
            for e in &energy_at {
                assert!((e - first).abs() <= 1e-6 * first, "{name}: {energy_at:?}");
            }
        }
    }

    #[test]
    fn high_frequencies_pass_and_low_frequencies_do_not() {
        let dt = 1e-3;
        let n = 8000u64;
        let rms_of = |f_hz: f64| {
            let mut c = ChatterFilter::new(dt);
            for k in 0..n {
                c.push(&sine(f_hz, 2.0, 0.0, dt, k));
            }
            c.rms()[0]
        };
        // 2 V amplitude: RMS sqrt(2) V in the pass band, more than 40 dB down a decade below the
        // cut-off (start transient included).
        let hf = rms_of(200.0);
        assert!((hf - 2f64.sqrt()).abs() < 0.01, "{hf}");
        let lf = rms_of(5.0);
        assert!(lf < 0.01 * 2f64.sqrt(), "{lf}");
        // -3 dB at the cut-off.
        let at_cutoff = rms_of(HF_CUTOFF_HZ) / 2f64.sqrt();
        assert!((at_cutoff - 0.5f64.sqrt()).abs() < 0.01, "{at_cutoff}");
    }

    #[test]
    fn skipped_ticks_are_filled_with_the_held_voltage() {
        let v = |x: f64| [x; N_JOINTS];
        let mut meter = ChatterMeter::new(1e-3);
        let mut uniform = ChatterFilter::new(1e-3);
        meter.on_sample(0, &v(0.0));
        uniform.push(&v(0.0));
        meter.on_sample(1, &v(1.0));
        uniform.push(&v(1.0));
        // Ticks 2 and 3 skipped: state 4 reports the voltage held over steps 2..4.
        meter.on_sample(4, &v(-2.0));
        uniform.push_held(&v(-2.0), 3);
        meter.on_sample(4, &v(9.0)); // a repeat: ignored
        meter.on_sample(5, &v(0.5));
        uniform.push(&v(0.5));
        assert_eq!(meter.filter().samples(), 6);
        assert_eq!(meter.filter(), &uniform);
    }

    #[test]
    fn pushing_never_allocates_and_a_too_high_cut_off_gives_zero() {
        let mut f = ChatterFilter::new(1e-3);
        let mut meter = ChatterMeter::new(1e-3);
        let (_, n) = count_allocations(|| {
            for k in 0..1000u64 {
                f.push(&sine(120.0, 1.0, 0.0, 1e-3, k));
                meter.on_sample(2 * k, &sine(120.0, 1.0, 0.0, 1e-3, k));
            }
            std::hint::black_box(f.rms());
        });
        assert_eq!(n, 0);
        // 50 Hz at 50 Hz sampling: nothing representable above the cut-off.
        let mut slow = ChatterFilter::new(0.02);
        slow.push(&[1.0; N_JOINTS]);
        slow.push(&[-1.0; N_JOINTS]);
        assert_eq!(slow.rms(), [0.0; N_JOINTS]);
        assert!(butterworth_highpass(50.0, 0.01).is_none());
        assert!(butterworth_highpass(50.0, 0.001).is_some());
    }
}
