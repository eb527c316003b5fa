//! Criterion benchmark of a full in-process scenario run (controllers issue, point 8): 10 s of
//! simulated time, RK4 plant + controller + reference, tick by tick, recording every sample.
//!
//! `cargo bench -p puma-bench --bench inprocess`

use criterion::{criterion_group, criterion_main, Criterion};
use puma_scenario::{ControllerChoice, Scenario};
use puma_stack::inprocess;
use std::path::Path;

fn scenario(name: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(format!("{name}.toml"));
    Scenario::load(&path)
        .unwrap()
        .with_duration(10.0, "bench")
        .unwrap()
}

fn bench_runs(c: &mut Criterion) {
    let mut g = c.benchmark_group("inprocess_10s");
    g.sample_size(20);
    for name in ["joint-uncertain", "butterfly-uncertain"] {
        let s = scenario(name);
        for ctl in [ControllerChoice::Ansmc, ControllerChoice::Smc] {
            g.bench_function(format!("{name}/{}", ctl.kind().name()), |b| {
                b.iter(|| inprocess::run(&s, ctl).unwrap())
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench_runs);
criterion_main!(benches);
