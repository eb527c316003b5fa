use puma_shared::scenario::{ControllerChoice, Scenario};
use puma_supervisor::{inprocess, metrics::RunSummary};
fn main() {
    for name in std::env::args().skip(1) {
        let s = Scenario::load(std::path::Path::new(&name)).unwrap();
        let model = s.nominal_model();
        for c in [ControllerChoice::Ansmc, ControllerChoice::Smc] {
            let t = std::time::Instant::now();
            let r = inprocess::run(&s, c).unwrap();
            let el = t.elapsed();
            let sum = RunSummary::of(&r, &model);
            println!(
                "{}({:?})\nsum TV {:.1}  sum energy {:.1}",
                sum.table(),
                el,
                sum.control.total_variation_sum(),
                sum.control.energy_sum()
            );
        }
    }
}
