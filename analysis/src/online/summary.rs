//! The summary of a run accumulated tick by tick: [`OnlineTracking`], [`OnlineControl`] and
//! both in [`OnlineSummary`], whose summary is bit for bit the [`RunSummary`] of the record of
//! the ticks pushed so far.

use super::wrist_centres;
use crate::chatter::ChatterMeter;
use crate::metrics::{Control, RunSummary, Tracking};
use puma_model::{Puma560, N_JOINTS};
use puma_record::record::{RunMeta, RunRecord, TickRecord};

/// The value `Iterator::sum::<f64>()` starts from (`-0.0` in current Rust, `0.0` in older
/// releases): the streaming sums start from it, so an empty or all-zero sum has the sign the
/// batch form had.
fn empty_sum() -> f64 {
    std::iter::empty::<f64>().sum()
}

/// The tracking metrics ([`Tracking`]) accumulated tick by tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OnlineTracking {
    model: Puma560,
    cartesian: bool,
    ticks: u64,
    sq: [f64; N_JOINTS],
    max: [f64; N_JOINTS],
    cart_sq: f64,
    cart_max: f64,
    cart_n: u64,
}

impl OnlineTracking {
    /// An empty accumulator; `cartesian` is [`RunMeta::cartesian`], `model` gives the wrist
    /// centre of Cartesian references.
    pub fn new(cartesian: bool, model: Puma560) -> Self {
        OnlineTracking {
            model,
            cartesian,
            ticks: 0,
            sq: [0.0; N_JOINTS],
            max: [0.0; N_JOINTS],
            cart_sq: 0.0,
            cart_max: 0.0,
            cart_n: 0,
        }
    }

    /// Add the next tick.
    #[inline]
    pub fn push(&mut self, rec: &TickRecord) {
        for i in 0..N_JOINTS {
            // `RunRecord::error`: `Vec6::from(q_d) - Vec6::from(q)`, element by element.
            let e = rec.tick.q_d[i] - rec.state.q[i];
            self.sq[i] += e * e;
            self.max[i] = self.max[i].max(e.abs());
        }
        if let Some((desired, actual)) = wrist_centres(&self.model, rec) {
            let d_mm = (desired - actual).norm() * 1e3;
            self.cart_sq += d_mm * d_mm;
            self.cart_max = self.cart_max.max(d_mm);
            self.cart_n += 1;
        }
        self.ticks += 1;
    }

    /// Ticks pushed so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// The tracking metrics of the ticks pushed so far.
    pub fn tracking(&self) -> Tracking {
        let n = self.ticks.max(1) as f64;
        let cartesian = self.cartesian && self.cart_n > 0;
        Tracking {
            rms_rad: self.sq.map(|s| (s / n).sqrt()),
            max_rad: self.max,
            cartesian_rms_mm: cartesian.then(|| (self.cart_sq / self.cart_n as f64).sqrt()),
            cartesian_max_mm: cartesian.then_some(self.cart_max),
        }
    }
}

/// The control-effort metrics ([`Control`]) accumulated tick by tick, on the applied voltage
/// as [`RunRecord::applied_voltages`] pairs the ticks: the voltage held over step `j` is the one
/// state `j + 1` reports, so the first tick only starts the series (and the chattering meter).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OnlineControl {
    dt_s: f64,
    ticks: u64,
    /// The last applied voltage of the series (from the second tick on).
    prev: Option<[f64; N_JOINTS]>,
    peak: [f64; N_JOINTS],
    saturated: [u64; N_JOINTS],
    energy: [f64; N_JOINTS],
    variation: [f64; N_JOINTS],
    chatter: ChatterMeter,
}

impl OnlineControl {
    /// An empty accumulator for a step of `dt_s`.
    pub fn new(dt_s: f64) -> Self {
        OnlineControl {
            dt_s,
            ticks: 0,
            prev: None,
            peak: [0.0; N_JOINTS],
            saturated: [0; N_JOINTS],
            energy: [empty_sum(); N_JOINTS],
            variation: [empty_sum(); N_JOINTS],
            chatter: ChatterMeter::new(dt_s),
        }
    }

    /// Add the next tick.
    #[inline]
    pub fn push(&mut self, rec: &TickRecord) {
        let s = &rec.state;
        if self.ticks > 0 {
            let v = &s.v_applied;
            let dt = self.dt_s;
            for i in 0..N_JOINTS {
                self.peak[i] = self.peak[i].max(v[i].abs());
                if s.saturated_mask & (1 << i) != 0 {
                    self.saturated[i] += 1;
                }
                self.energy[i] += v[i] * v[i] * dt;
                if let Some(p) = &self.prev {
                    self.variation[i] += (v[i] - p[i]).abs();
                }
            }
            self.prev = Some(*v);
        }
        self.chatter.on_sample(s.seq, &s.v_applied);
        self.ticks += 1;
    }

    /// Ticks pushed so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// The chattering measure so far per joint, V (`control.hf_rms_v`).
    pub fn hf_rms(&self) -> [f64; N_JOINTS] {
        self.chatter.rms()
    }

    /// The control metrics of the ticks pushed so far.
    pub fn control(&self) -> Control {
        let dt = self.dt_s;
        let duration = (self.ticks as f64 * dt).max(dt);
        let steps = self.ticks.saturating_sub(1).max(1) as f64;
        Control {
            peak_abs_v: self.peak,
            saturated_fraction: self.saturated.map(|n| n as f64 / steps),
            energy_v2s: self.energy,
            total_variation_v_per_s: self.variation.map(|s| s / duration),
            hf_rms_v: self.hf_rms(),
        }
    }
}

/// The [`RunSummary`] of a run, accumulated tick by tick in fixed memory: after any number of
/// [`OnlineSummary::push`]es, [`OnlineSummary::summary`] is bit for bit the
/// [`RunSummary::of`] of the record of those ticks.
#[derive(Debug, Clone, PartialEq)]
pub struct OnlineSummary {
    meta: RunMeta,
    tracking: OnlineTracking,
    control: OnlineControl,
}

impl OnlineSummary {
    /// An empty summary of the run `meta`; `model` gives the wrist centre of Cartesian
    /// references (the scenario's nominal model, as [`RunSummary::of`] is given).
    pub fn new(meta: RunMeta, model: Puma560) -> Self {
        OnlineSummary {
            tracking: OnlineTracking::new(meta.cartesian, model),
            control: OnlineControl::new(meta.dt_s),
            meta,
        }
    }

    /// A summary from its parts (e.g. copied out of a running loop).
    pub fn from_parts(meta: RunMeta, tracking: OnlineTracking, control: OnlineControl) -> Self {
        OnlineSummary {
            meta,
            tracking,
            control,
        }
    }

    /// The summary of a whole record (its ticks pushed in order).
    pub fn of_record(record: &RunRecord, model: Puma560) -> Self {
        let mut s = OnlineSummary::new(record.meta.clone(), model);
        for t in &record.ticks {
            s.push(t);
        }
        s
    }

    /// Add the next tick (in order of `seq`). Never allocates.
    #[inline]
    pub fn push(&mut self, rec: &TickRecord) {
        self.tracking.push(rec);
        self.control.push(rec);
    }

    /// Ticks pushed so far.
    pub fn ticks(&self) -> u64 {
        self.tracking.ticks()
    }

    /// The run's identification.
    pub fn meta(&self) -> &RunMeta {
        &self.meta
    }

    /// The tracking part.
    pub fn tracking(&self) -> &OnlineTracking {
        &self.tracking
    }

    /// The control part.
    pub fn control(&self) -> &OnlineControl {
        &self.control
    }

    /// The summary of the ticks pushed so far (cheap: a few square roots and the two strings of
    /// the identification).
    pub fn summary(&self) -> RunSummary {
        let ticks = self.ticks();
        RunSummary {
            scenario: self.meta.scenario.clone(),
            controller: self.meta.controller.name().to_string(),
            mode: self.meta.mode.clone(),
            ticks,
            dt_s: self.meta.dt_s,
            // `RunRecord::duration_s`.
            duration_s: ticks as f64 * self.meta.dt_s,
            seed: self.meta.seed,
            tracking: self.tracking.tracking(),
            control: self.control.control(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::online::testing::record;

    /// The metrics as `metrics.rs` computed them before issue #12 (from the whole record),
    /// kept here as the reference the streaming form must match bit for bit.
    fn batch(record: &RunRecord, model: &Puma560) -> (Tracking, Control) {
        let n = record.ticks.len().max(1) as f64;
        let mut sq = [0.0; N_JOINTS];
        let mut max = [0.0f64; N_JOINTS];
        let mut cart_sq = 0.0;
        let mut cart_max = 0.0f64;
        let mut cart_n = 0usize;
        for k in 0..record.ticks.len() {
            let e = record.error(k);
            for i in 0..N_JOINTS {
                sq[i] += e[i] * e[i];
                max[i] = max[i].max(e[i].abs());
            }
            if let Some((desired, actual)) = record.wrist_centres(model, k) {
                let d_mm = (desired - actual).norm() * 1e3;
                cart_sq += d_mm * d_mm;
                cart_max = cart_max.max(d_mm);
                cart_n += 1;
            }
        }
        let cartesian = record.meta.cartesian && cart_n > 0;
        let tracking = Tracking {
            rms_rad: sq.map(|s| (s / n).sqrt()),
            max_rad: max,
            cartesian_rms_mm: cartesian.then(|| (cart_sq / cart_n as f64).sqrt()),
            cartesian_max_mm: cartesian.then_some(cart_max),
        };
        let dt = record.meta.dt_s;
        let duration = record.duration_s().max(dt);
        let series: Vec<([f64; N_JOINTS], u32)> =
            record.applied_voltages().map(|(_, v, m)| (v, m)).collect();
        let steps = series.len().max(1) as f64;
        let mut meter = ChatterMeter::new(dt);
        for t in &record.ticks {
            meter.on_sample(t.state.seq, &t.state.v_applied);
        }
        let mut c = Control {
            peak_abs_v: [0.0; N_JOINTS],
            saturated_fraction: [0.0; N_JOINTS],
            energy_v2s: [0.0; N_JOINTS],
            total_variation_v_per_s: [0.0; N_JOINTS],
            hf_rms_v: meter.rms(),
        };
        for i in 0..N_JOINTS {
            let v: Vec<f64> = series.iter().map(|(v, _)| v[i]).collect();
            let saturated = series.iter().filter(|(_, m)| m & (1 << i) != 0).count();
            c.peak_abs_v[i] = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            c.saturated_fraction[i] = saturated as f64 / steps;
            c.energy_v2s[i] = v.iter().map(|x| x * x * dt).sum();
            c.total_variation_v_per_s[i] =
                v.windows(2).map(|w| (w[1] - w[0]).abs()).sum::<f64>() / duration;
        }
        (tracking, c)
    }

    fn json<T: serde::Serialize>(x: &T) -> String {
        serde_json::to_string(x).unwrap()
    }

    #[test]
    fn the_streaming_summary_is_the_batch_summary_at_every_tick() {
        let model = Puma560::plant();
        // Uniform ticks, and ticks with gaps (skipped ticks hold the voltage in hf_rms).
        let gappy: Vec<u64> = (0..300u64).filter(|k| k % 17 != 5 && *k != 40).collect();
        for cartesian in [false, true] {
            for seqs in [(0..300u64).collect::<Vec<_>>(), gappy.clone()] {
                let full = record(cartesian, &seqs);
                let mut online = OnlineSummary::new(full.meta.clone(), model);
                for n in 0..=full.ticks.len() {
                    let prefix = RunRecord {
                        meta: full.meta.clone(),
                        ticks: full.ticks[..n].to_vec(),
                    };
                    let (tracking, control) = batch(&prefix, &model);
                    let got = online.summary();
                    assert_eq!(json(&got.tracking), json(&tracking), "{cartesian} {n}");
                    assert_eq!(json(&got.control), json(&control), "{cartesian} {n}");
                    assert_eq!(got, RunSummary::of(&prefix, &model));
                    assert_eq!(got.ticks, n as u64);
                    assert_eq!(got.duration_s.to_bits(), prefix.duration_s().to_bits());
                    if n < full.ticks.len() {
                        online.push(&full.ticks[n]);
                    }
                }
            }
        }
    }

    #[test]
    fn zero_sums_keep_the_sign_of_the_batch_form() {
        let model = Puma560::plant();
        // Joint 5 has a zero voltage throughout: its energy and variation are sums of +0.0
        // terms; with one tick or none they are empty sums.
        for n in [0usize, 1, 2, 3, 50] {
            let full = record(false, &(0..n as u64).collect::<Vec<_>>());
            let (_, control) = batch(&full, &model);
            let got = OnlineSummary::of_record(&full, model).summary().control;
            for i in 0..N_JOINTS {
                assert_eq!(got.energy_v2s[i].to_bits(), control.energy_v2s[i].to_bits());
                assert_eq!(
                    got.total_variation_v_per_s[i].to_bits(),
                    control.total_variation_v_per_s[i].to_bits()
                );
            }
        }
    }
}
