//! The plant's per-tick path allocates nothing after start-up: receiving voltages (valid,
//! non-finite, stale), handling ticks (normal, skipped, safe stop) and disturbances.

use puma_messages::{ControllerKind, Tick, TickMode, Voltage};
use puma_model::disturbance::DisturbanceEntry;
use puma_plant::{Plant, VoltageVerdict};
use puma_record::alloc_counter::{count_allocations, CountingAllocator};
use puma_scenario::Scenario;
use std::path::Path;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

#[test]
fn plant_tick_handling_does_not_allocate() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/butterfly-uncertain.toml");
    let scenario = Scenario::load(&path).unwrap();
    let model = scenario.nominal_model();
    let reference = scenario.reference();
    let mut plant = Plant::from_scenario(&scenario);
    let ticks: Vec<Tick> = (0..300u64)
        .map(|k| {
            let r = reference.sample(&model, k as f64 * 1e-3).unwrap();
            let mode = match k {
                0 => TickMode::Hello,
                290.. => TickMode::SafeStop,
                _ => TickMode::Run,
            };
            Tick::new(k, mode, k * 1_000_000, &r)
        })
        .collect();
    let (_, n) = count_allocations(|| {
        let mut verdicts = [0u32; 4];
        for (i, t) in ticks.iter().enumerate() {
            // Skip a few ticks (the supervisor's late release) now and then.
            if i % 50 == 25 {
                continue;
            }
            let s = plant.on_tick(t, 0, || 0);
            assert_eq!(s.seq, t.seq);
            let mut v = Voltage::zeroed(t.seq, ControllerKind::Ansmc);
            v.v = [1.0, -1.0, 0.5, 0.1, -0.1, 0.2];
            if i % 40 == 7 {
                v.v[2] = f64::NAN;
            }
            let verdict = plant.receive_voltage(&v, 0);
            verdicts[verdict as usize] += 1;
            // A duplicate and a stale one.
            plant.receive_voltage(&v, 0);
            if t.seq > 1 {
                plant.receive_voltage(&Voltage::zeroed(t.seq - 2, ControllerKind::Ansmc), 0);
            }
            if i == 100 {
                plant
                    .add_disturbance(DisturbanceEntry::paper_all_joints())
                    .unwrap();
            }
        }
        assert!(verdicts[VoltageVerdict::Rejected as usize] > 0);
    });
    assert_eq!(n, 0, "the plant allocated {n} times in its tick path");
    assert!(plant.braked());
    assert!(plant.state().is_finite());
}
