//! One row of `results.csv`: how a run ended ([`Status`]), its numbers ([`Metrics`]), and the
//! exact text of its values.

use puma_analysis::metrics::RunSummary;
use puma_model::N_JOINTS;

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Status {
    /// Tracked to the end without saturating.
    Ok,
    /// Its error grew past the campaign's `diverged_max_rad` or its state stopped being
    /// finite.
    Diverged,
    /// At least one step had a voltage clipped at the limit.
    Saturated,
    /// The ANSMC learning rate is beyond the stability limit: not run.
    UnstableGain,
}

impl Status {
    /// The name in `results.csv`.
    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Diverged => "diverged",
            Status::Saturated => "saturated",
            Status::UnstableGain => "unstable-gain",
        }
    }

    /// Every status, in the order of the counts.
    pub const ALL: [Status; 4] = [
        Status::Ok,
        Status::Diverged,
        Status::Saturated,
        Status::UnstableGain,
    ];

    pub(super) fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|x| x.name() == s)
    }
}

/// One row of `results.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Run index.
    pub index: u64,
    /// Control law.
    pub controller: String,
    /// The varied values, as written (TOML values: numbers, strings, arrays).
    pub values: Vec<String>,
    /// How it ended.
    pub status: Status,
    /// The metrics (`None`: not run).
    pub summary: Option<Metrics>,
}

/// The numbers of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Metrics {
    /// RMS error per joint, rad.
    pub rms_rad: [f64; N_JOINTS],
    /// Max error per joint, rad.
    pub max_rad: [f64; N_JOINTS],
    /// Wrist-centre RMS error, mm (Cartesian references).
    pub cartesian_rms_mm: Option<f64>,
    /// Peak |V| per joint.
    pub peak_abs_v: [f64; N_JOINTS],
    /// Share of steps saturated per joint.
    pub saturated_fraction: [f64; N_JOINTS],
    /// Energy summed over the joints, V^2 s.
    pub energy_v2s: f64,
    /// Total variation summed over the joints, V/s.
    pub total_variation_v_per_s: f64,
    /// Ticks run.
    pub ticks: u64,
}

impl Metrics {
    pub(super) fn of(s: &RunSummary) -> Self {
        Metrics {
            rms_rad: s.tracking.rms_rad,
            max_rad: s.tracking.max_rad,
            cartesian_rms_mm: s.tracking.cartesian_rms_mm,
            peak_abs_v: s.control.peak_abs_v,
            saturated_fraction: s.control.saturated_fraction,
            energy_v2s: s.control.energy_sum(),
            total_variation_v_per_s: s.control.total_variation_sum(),
            ticks: s.ticks,
        }
    }

    /// Worst joint's RMS error, rad.
    pub fn worst_rms(&self) -> f64 {
        worst(&self.rms_rad)
    }

    /// Worst joint's max error, rad.
    pub fn worst_max(&self) -> f64 {
        worst(&self.max_rad)
    }
}

pub(super) fn worst(v: &[f64; N_JOINTS]) -> f64 {
    // NaN wins: a run that produced one is not a good run.
    v.iter().fold(0.0f64, |m, x| {
        if x.is_nan() || m.is_nan() {
            f64::NAN
        } else {
            m.max(*x)
        }
    })
}

/// A TOML value as a CSV field: numbers in their exact shortest form, strings bare.
pub(super) fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::Float(x) => num(*x),
        toml::Value::Integer(i) => i.to_string(),
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// An `f64` that reads back bit for bit.
pub(super) fn num(x: f64) -> String {
    format!("{x:?}")
}
