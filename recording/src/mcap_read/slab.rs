//! An ordered map of ticks to large values ([`TickMap`]) whose values stay in place: the keys
//! in a `BTreeMap` of slots, the values in a reused array of them. The window inserts at one
//! end and removes at the other every tick; a `BTreeMap` of the values themselves would move
//! a node's worth of them at each removal from the front.

use std::collections::BTreeMap;

/// Values by tick, in tick order.
pub(super) struct TickMap<T> {
    slots: BTreeMap<u64, usize>,
    values: Vec<T>,
    free: Vec<usize>,
}

impl<T: Default> TickMap<T> {
    pub(super) fn new() -> Self {
        TickMap {
            slots: BTreeMap::new(),
            values: Vec::new(),
            free: Vec::new(),
        }
    }

    /// The value of tick `k`, a default one put in if there is none.
    pub(super) fn entry(&mut self, k: u64) -> &mut T {
        let (values, free) = (&mut self.values, &mut self.free);
        let slot = *self.slots.entry(k).or_insert_with(|| match free.pop() {
            Some(i) => i,
            None => {
                values.push(T::default());
                values.len() - 1
            }
        });
        &mut self.values[slot]
    }

    /// The first tick in the map.
    pub(super) fn first_key(&self) -> Option<u64> {
        self.slots.first_key_value().map(|(&k, _)| k)
    }

    /// The first tick and its value, out of the map.
    pub(super) fn pop_first(&mut self) -> Option<(u64, T)> {
        let (k, slot) = self.slots.pop_first()?;
        self.free.push(slot);
        Some((k, std::mem::take(&mut self.values[slot])))
    }

    pub(super) fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::TickMap;

    #[test]
    fn in_tick_order_with_slots_reused() {
        let mut m = TickMap::<u64>::new();
        for k in [5, 3, 9, 3] {
            *m.entry(k) += k;
        }
        assert_eq!(m.first_key(), Some(3));
        assert_eq!(m.pop_first(), Some((3, 6)));
        *m.entry(1) += 1;
        assert_eq!(m.pop_first(), Some((1, 1)));
        assert_eq!(m.pop_first(), Some((5, 5)));
        assert_eq!(m.pop_first(), Some((9, 9)));
        assert!(m.is_empty() && m.pop_first().is_none());
        assert_eq!(m.values.len(), 3);
    }
}
