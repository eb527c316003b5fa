//! The numbers that compare the controllers (docs/paper.md, "What is measured"),
//! computed from a [`RunRecord`] alone (or tick by tick, in fixed memory, by
//! [`crate::online::OnlineSummary`], which is what computes them here too), and the readable
//! tables printed after a run.
//!
//! - tracking: RMS and max of `e = q_d - q` per joint; for Cartesian references the wrist-centre
//!   distance to the butterfly point, mm;
//! - control, on the voltage applied to the motors over each step (after saturation, as the
//!   plant reports it): peak `|V|`, share of steps in saturation, energy `sum V^2 dt`, total
//!   variation `sum |V_k - V_(k-1)| / duration`, and the chattering measure: the RMS of V after
//!   a causal 4th-order Butterworth high-pass at 50 Hz, computed tick by tick ([`crate::chatter`]).

use puma_model::N_JOINTS;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

pub use crate::chatter::HF_CUTOFF_HZ;

/// Tracking metrics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Tracking {
    /// RMS of `e` per joint, rad.
    pub rms_rad: [f64; N_JOINTS],
    /// Max of `|e|` per joint, rad.
    pub max_rad: [f64; N_JOINTS],
    /// RMS of the wrist-centre error, mm (null for joint-space references).
    pub cartesian_rms_mm: Option<f64>,
    /// Max of the wrist-centre error, mm (null for joint-space references).
    pub cartesian_max_mm: Option<f64>,
}

/// Control-effort metrics, on the applied voltage.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Control {
    /// Peak `|V|` per joint, V.
    pub peak_abs_v: [f64; N_JOINTS],
    /// Share of steps with the joint's voltage clipped at the limit, 0..1.
    pub saturated_fraction: [f64; N_JOINTS],
    /// `sum V^2 dt` per joint, V^2 s.
    pub energy_v2s: [f64; N_JOINTS],
    /// `sum |V_k - V_(k-1)| / duration` per joint, V/s.
    pub total_variation_v_per_s: [f64; N_JOINTS],
    /// Chattering per joint, V: RMS over every tick of the applied voltage (one sample per tick,
    /// from rest, skipped ticks holding the voltage) after a causal 4th-order Butterworth
    /// high-pass at 50 Hz with zero initial state, as `scipy.signal.lfilter(*butter(4, 50,
    /// 'highpass', fs=1/dt), v)` ([`crate::online::hf_rms`]).
    pub hf_rms_v: [f64; N_JOINTS],
}

impl Control {
    /// Total variation summed over the joints, V/s.
    pub fn total_variation_sum(&self) -> f64 {
        self.total_variation_v_per_s.iter().sum()
    }

    /// Energy summed over the joints, V^2 s.
    pub fn energy_sum(&self) -> f64 {
        self.energy_v2s.iter().sum()
    }
}

/// The first keys of `summary.json` (later keys are added by other parts of the supervisor).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Scenario name.
    pub scenario: String,
    /// Control law.
    pub controller: String,
    /// `inprocess`, `lockstep` or `realtime`.
    pub mode: String,
    /// Ticks run.
    pub ticks: u64,
    /// Step, s.
    pub dt_s: f64,
    /// Simulated duration, s.
    pub duration_s: f64,
    /// Seed.
    pub seed: u64,
    /// Tracking metrics.
    pub tracking: Tracking,
    /// Control metrics.
    pub control: Control,
}

impl RunSummary {
    /// Largest per-joint RMS error, rad.
    pub fn worst_rms(&self) -> f64 {
        self.tracking.rms_rad.iter().fold(0.0, |m, x| m.max(*x))
    }

    /// Largest per-joint max error, rad.
    pub fn worst_max(&self) -> f64 {
        self.tracking.max_rad.iter().fold(0.0, |m, x| m.max(*x))
    }

    /// A readable table of the summary.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{} · {} · {} · {} ticks of {} ms ({:.3} s)",
            self.scenario,
            puma_messages::ControllerKind::from_name(&self.controller)
                .map_or_else(|| self.controller.to_uppercase(), |k| k.label().to_string()),
            self.mode,
            self.ticks,
            self.dt_s * 1e3,
            self.duration_s
        );
        let _ = writeln!(
            s,
            "{:<24}{}",
            "",
            (1..=N_JOINTS)
                .map(|j| format!("{:>11}", format!("joint {j}")))
                .collect::<String>()
        );
        let row = |s: &mut String, name: &str, v: &[f64; N_JOINTS], scale: f64, prec: usize| {
            let _ = writeln!(
                s,
                "{:<24}{}",
                name,
                v.iter()
                    .map(|x| format!("{:>11.*}", prec, x * scale))
                    .collect::<String>()
            );
        };
        row(&mut s, "rms error (mrad)", &self.tracking.rms_rad, 1e3, 4);
        row(&mut s, "max error (mrad)", &self.tracking.max_rad, 1e3, 4);
        row(&mut s, "peak |V| (V)", &self.control.peak_abs_v, 1.0, 2);
        row(
            &mut s,
            "saturated (%)",
            &self.control.saturated_fraction,
            100.0,
            2,
        );
        row(&mut s, "energy (V^2 s)", &self.control.energy_v2s, 1.0, 1);
        row(
            &mut s,
            "total variation (V/s)",
            &self.control.total_variation_v_per_s,
            1.0,
            1,
        );
        row(
            &mut s,
            "rms above 50 Hz (V)",
            &self.control.hf_rms_v,
            1.0,
            4,
        );
        if let (Some(rms), Some(max)) = (
            self.tracking.cartesian_rms_mm,
            self.tracking.cartesian_max_mm,
        ) {
            let _ = writeln!(s, "wrist-centre error: rms {rms:.4} mm, max {max:.4} mm");
        }
        s
    }
}

/// The paper's comparison of two runs (ANSMC first, SMC second), with ratios `b / a`.
pub fn comparison_table(a: &RunSummary, b: &RunSummary) -> String {
    let name_a = a.controller.to_uppercase();
    let name_b = b.controller.to_uppercase();
    let mut s = String::new();
    let _ = writeln!(s, "{} · {} vs {} · {}", a.scenario, name_a, name_b, a.mode);
    let _ = writeln!(
        s,
        "{:<34}{:>14}{:>14}{:>12}",
        "",
        name_a,
        name_b,
        format!("{name_b}/{name_a}")
    );
    let mut row = |name: &str, x: f64, y: f64, prec: usize| {
        let ratio = if x != 0.0 {
            format!("{:.2}x", y / x)
        } else {
            "-".into()
        };
        let _ = writeln!(
            s,
            "{:<34}{:>14.*}{:>14.*}{:>12}",
            name, prec, x, prec, y, ratio
        );
    };
    row(
        "worst-joint rms error (mrad)",
        a.worst_rms() * 1e3,
        b.worst_rms() * 1e3,
        4,
    );
    row(
        "worst-joint max error (mrad)",
        a.worst_max() * 1e3,
        b.worst_max() * 1e3,
        4,
    );
    if let (Some(x), Some(y)) = (a.tracking.cartesian_rms_mm, b.tracking.cartesian_rms_mm) {
        row("wrist-centre rms error (mm)", x, y, 4);
    }
    if let (Some(x), Some(y)) = (a.tracking.cartesian_max_mm, b.tracking.cartesian_max_mm) {
        row("wrist-centre max error (mm)", x, y, 4);
    }
    let max6 = |v: &[f64; N_JOINTS]| v.iter().fold(0.0f64, |m, x| m.max(*x));
    let sum6 = |v: &[f64; N_JOINTS]| v.iter().sum::<f64>();
    row(
        "chattering: total variation (V/s)",
        sum6(&a.control.total_variation_v_per_s),
        sum6(&b.control.total_variation_v_per_s),
        1,
    );
    row(
        "chattering: max rms > 50 Hz (V)",
        max6(&a.control.hf_rms_v),
        max6(&b.control.hf_rms_v),
        4,
    );
    row(
        "energy, all joints (V^2 s)",
        sum6(&a.control.energy_v2s),
        sum6(&b.control.energy_v2s),
        1,
    );
    row(
        "peak |V| (V)",
        max6(&a.control.peak_abs_v),
        max6(&b.control.peak_abs_v),
        2,
    );
    row(
        "saturated steps, worst joint (%)",
        max6(&a.control.saturated_fraction) * 100.0,
        max6(&b.control.saturated_fraction) * 100.0,
        2,
    );
    s
}

/// The per-joint comparison of runs of one scenario, each named by its label (`compare`): RMS
/// and max error, total variation, peak |V| and saturated steps, one row per run and quantity.
pub fn per_joint_table(runs: &[(&str, &RunSummary)]) -> String {
    type Of = fn(&RunSummary) -> [f64; N_JOINTS];
    let blocks: [(&str, Of, usize); 5] = [
        (
            "rms error (mrad)",
            |r| r.tracking.rms_rad.map(|x| x * 1e3),
            4,
        ),
        (
            "max error (mrad)",
            |r| r.tracking.max_rad.map(|x| x * 1e3),
            4,
        ),
        (
            "total variation (V/s)",
            |r| r.control.total_variation_v_per_s,
            1,
        ),
        ("peak |V| (V)", |r| r.control.peak_abs_v, 2),
        (
            "saturated steps (%)",
            |r| r.control.saturated_fraction.map(|x| x * 100.0),
            2,
        ),
    ];
    let mut s = String::new();
    let _ = write!(s, "{:<23}{:<9}", "per joint", "");
    for j in 1..=N_JOINTS {
        let _ = write!(s, "{:>9}", format!("j{j}"));
    }
    s.push('\n');
    for (title, of, prec) in blocks {
        for (i, (label, r)) in runs.iter().enumerate() {
            let _ = write!(s, "{:<23}{:<9}", if i == 0 { title } else { "" }, label);
            for x in of(r) {
                let _ = write!(s, "{:>9.*}", prec, x);
            }
            s.push('\n');
        }
    }
    s
}
