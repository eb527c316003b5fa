//! Building and reading the messages of the 1 ms path does not allocate.

use puma_messages::{ControllerKind, State, Tick, TickMode, Voltage};
use puma_model::trajectory::{Butterfly, JointElliptic, Reference};
use puma_model::{Puma560, Vec6};
use puma_record::alloc_counter::{count_allocations, CountingAllocator};
use std::hint::black_box;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

#[test]
fn messages_do_not_allocate() {
    let model = Puma560::plant();
    let joint = Reference::JointElliptic(JointElliptic::default());
    let butterfly = Reference::Butterfly(Butterfly::default());
    let (_, n) = count_allocations(|| black_box(vec![1u8; 16]));
    assert_eq!(n, 1, "the counter counts");
    let (_, n) = count_allocations(|| {
        for k in 0..100u64 {
            let t = k as f64 * 0.01;
            let r = joint.sample(&model, t).unwrap();
            black_box(Tick::new(k, TickMode::Run, k * 1_000_000, &r).reference());
            let r = butterfly.sample(&model, t).unwrap();
            black_box(Tick::new(k, TickMode::Run, k * 1_000_000, &r).reference());
            black_box(State::zeroed(k));
            black_box(Voltage::zeroed(k, ControllerKind::Ansmc));
            black_box(Vec6::repeat(t));
        }
    });
    assert_eq!(n, 0, "the message functions allocated {n} times");
}
