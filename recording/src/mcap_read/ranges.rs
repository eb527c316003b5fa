//! Disjoint, sorted half-open tick ranges ([`Ranges`]), the arithmetic of the coverage.

use puma_record::coverage::TickSpan;
use std::collections::BTreeMap;

/// Disjoint, sorted half-open tick ranges.
#[derive(Debug, Default)]
pub(super) struct Ranges(BTreeMap<u64, u64>);

impl Ranges {
    /// The union of `parts`.
    pub(super) fn of(parts: Vec<(u64, u64)>) -> Self {
        let mut r = Ranges::default();
        for (a, b) in parts {
            r.add(a, b);
        }
        r
    }

    /// No tick at all.
    pub(super) fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// Add [first, end) (merged with the ranges it overlaps or touches).
    pub(super) fn add(&mut self, first: u64, end: u64) {
        if end <= first {
            return;
        }
        let (mut a, mut b) = (first, end);
        // Absorb every range that overlaps or touches [a, b).
        let touching: Vec<(u64, u64)> = self
            .0
            .range(..=b)
            .rev()
            .take_while(|(_, &e)| e >= a)
            .map(|(&s, &e)| (s, e))
            .collect();
        for (s, e) in touching {
            self.0.remove(&s);
            a = a.min(s);
            b = b.max(e);
        }
        self.0.insert(a, b);
    }

    /// Whether tick `t` is in these ranges.
    pub(super) fn contains(&self, t: u64) -> bool {
        self.0.range(..=t).next_back().is_some_and(|(_, &e)| t < e)
    }

    /// Ticks of [first, end) in these ranges.
    pub(super) fn count_in(&self, first: u64, end: u64) -> u64 {
        self.0
            .range(..end)
            .rev()
            .take_while(|(_, &e)| e > first)
            .map(|(&s, &e)| e.min(end).saturating_sub(s.max(first)))
            .sum()
    }

    /// The parts of [first, end) outside these ranges.
    pub(super) fn outside(&self, first: u64, end: u64, out: &mut Vec<(u64, u64)>) {
        let mut at = first;
        // From the range that holds `first`, if one does.
        let from = self
            .0
            .range(..=first)
            .next_back()
            .map_or(first, |(&s, _)| s);
        for (&s, &e) in self.0.range(from..end.max(from)) {
            if e <= at {
                continue;
            }
            if s > at {
                out.push((at, s));
            }
            at = at.max(e);
        }
        if at < end {
            out.push((at, end));
        }
    }

    /// The parts of [first, end) in these ranges.
    pub(super) fn inside(&self, first: u64, end: u64, out: &mut Vec<(u64, u64)>) {
        let mut outside = Vec::new();
        self.outside(first, end, &mut outside);
        let mut at = first;
        for (a, b) in outside.into_iter().chain(std::iter::once((end, end))) {
            if a > at {
                out.push((at, a));
            }
            at = b;
        }
    }

    /// The ranges as spans of ticks, each with its start time (`dt_s`: the step).
    pub(super) fn spans(&self, dt_s: f64) -> Vec<TickSpan> {
        self.0
            .iter()
            .map(|(&s, &e)| TickSpan {
                first_tick: s,
                ticks: e - s,
                // Divided (correctly rounded): 4.076, not 4.0760000000000005.
                t_s: (s as f64 * (dt_s * 1e9).round()) / 1e9,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_merge_and_split() {
        let mut r = Ranges::default();
        r.add(10, 20);
        r.add(30, 40);
        r.add(20, 25); // touches the first
        r.add(5, 6);
        assert_eq!(
            r.0.iter().map(|(&a, &b)| (a, b)).collect::<Vec<_>>(),
            [(5, 6), (10, 25), (30, 40)]
        );
        r.add(24, 31); // bridges two
        assert_eq!(
            r.0.iter().map(|(&a, &b)| (a, b)).collect::<Vec<_>>(),
            [(5, 6), (10, 40)]
        );
        assert!(r.contains(10) && r.contains(39) && !r.contains(40) && !r.contains(7));
        assert_eq!(r.count_in(0, 12), 3);
        let (mut out, mut inside) = (Vec::new(), Vec::new());
        r.outside(3, 45, &mut out);
        r.inside(3, 45, &mut inside);
        assert_eq!(out, [(3, 5), (6, 10), (40, 45)]);
        assert_eq!(inside, [(5, 6), (10, 40)]);
        out.clear();
        r.outside(12, 20, &mut out);
        assert!(out.is_empty());
    }
}
