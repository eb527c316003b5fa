//! The markers of the runs of a sweep figure: their sizes, their sort keys (layer, series,
//! pixel: markers on one pixel are drawn once), the deterministic sample of the runs drawn
//! beyond a number of them, and the runs pinned at an edge.

use plotters::prelude::*;

use super::scales::YAt;
use super::{count, SUMMARY_KEY_C};
use crate::draw::legend::{Key, Sample};
use crate::draw::marks::Marker;

/// Marker sizes, px: dot radius, cross and pinned triangle half-widths.
pub(super) const DOT_R: i32 = 3;
pub(super) const CROSS_R: i32 = 4;
pub(super) const PIN_R: i32 = 5;

/// Distance of the pinned markers from the edge of the plotting area, px.
pub(super) const PIN_INSET: i32 = 7;

/// Marker layers of a sweep figure, in drawing order.
pub(super) const LAYER_OK: u64 = 0;
pub(super) const LAYER_FAILED: u64 = 1;
pub(super) const LAYER_TOP: u64 = 2;
pub(super) const LAYER_BOTTOM: u64 = 3;
pub(super) const LAYER_SHIFT: u32 = 60;

/// A number in [0, 1) from an index, evenly spread and unrelated to its neighbours'
/// (SplitMix64): the sample of the runs to draw.
pub(super) fn unit_hash(i: usize) -> f64 {
    let mut z = (i as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

/// The sort key of a marker: its layer, then its series (drawn in this order), then its pixel.
pub(super) fn marker_key(layer: u64, series: usize, (x, y): (i32, i32)) -> u64 {
    let px = |v: i32| (i64::from(v).clamp(-(1 << 23), (1 << 23) - 1) + (1 << 23)) as u64;
    (layer << LAYER_SHIFT) | ((series.min(0xFFF) as u64) << 48) | (px(x) << 24) | px(y)
}

/// The layer, series and pixel of a [`marker_key`].
pub(super) fn marker_of_key(k: u64) -> (u64, usize, (i32, i32)) {
    let px = |v: u64| ((v & 0xFF_FFFF) as i64 - (1 << 23)) as i32;
    (
        k >> LAYER_SHIFT,
        ((k >> 48) & 0xFFF) as usize,
        (px(k >> 24), px(k)),
    )
}

/// The runs of a sweep figure pinned at an edge, by reason.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Pinned {
    pub(super) non_finite: usize,
    pub(super) above: usize,
    pub(super) not_positive: usize,
    pub(super) below: usize,
}

impl Pinned {
    pub(super) fn add(&mut self, at: YAt, y: f64, log: bool) {
        match at {
            YAt::In(_) => {}
            YAt::Top if y.is_finite() => self.above += 1,
            YAt::Top => self.non_finite += 1,
            YAt::Bottom if y.is_finite() && !(log && y <= 0.0) => self.below += 1,
            YAt::Bottom => self.not_positive += 1,
        }
    }

    /// Their legend entries (none if no run is pinned).
    pub(super) fn keys(&self, log: bool) -> Vec<Key> {
        let join = |parts: &[(usize, &str)]| {
            parts
                .iter()
                .filter(|(n, _)| *n > 0)
                .map(|(n, why)| format!("{} {why}", count(*n)))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let mut out = Vec::new();
        let top = join(&[
            (self.non_finite, "NaN or +inf"),
            (self.above, "above the axis"),
        ]);
        if !top.is_empty() {
            out.push(Key {
                sample: Sample::Marker(Marker::Up, SUMMARY_KEY_C.to_rgba()),
                label: format!("pinned at the top: {top}"),
            });
        }
        let low = if log { "with y ≤ 0" } else { "-inf" };
        let bottom = join(&[(self.not_positive, low), (self.below, "below the axis")]);
        if !bottom.is_empty() {
            out.push(Key {
                sample: Sample::Marker(Marker::Down, SUMMARY_KEY_C.to_rgba()),
                label: format!("pinned at the bottom: {bottom}"),
            });
        }
        out
    }
}
