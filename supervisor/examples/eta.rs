use puma_shared::scenario::{ControllerChoice, JointGains, Scenario};
use puma_supervisor::{inprocess, metrics::RunSummary};
fn main() {
    let path = std::env::args().nth(1).unwrap();
    let mut s = Scenario::load(std::path::Path::new(&path)).unwrap();
    let model = s.nominal_model();
    spectral(&s);
    let lim = s.learning_rate_limit(&model);
    println!("h_max {:?}\neta_max {:?}", lim.h_max, lim.eta_max);
    for eta in [31.0, 32.0, 33.0, 34.0] {
        s.controller.ansmc.eta = JointGains::uniform(eta);
        let r = inprocess::run(&s, ControllerChoice::Ansmc);
        match r {
            Ok(r) => {
                let sum = RunSummary::of(&r, &model);
                println!(
                    "eta {eta}: worst rms {:.3e} max {:.3e} TV {:.1} peak {:.1}",
                    sum.worst_rms(),
                    sum.worst_max(),
                    sum.control.total_variation_sum(),
                    sum.control.peak_abs_v.iter().fold(0.0f64, |m, x| m.max(*x))
                );
            }
            Err(e) => println!("eta {eta}: {e}"),
        }
    }
}
#[allow(dead_code)]
fn spectral(s: &Scenario) {
    use puma_shared::dynamics::mass_matrix;
    let model = s.nominal_model();
    let r = s.reference();
    let mut worst = 0.0f64;
    for k in (0..s.ticks()).step_by(20) {
        let q = r.sample(&model, k as f64 * s.dt_s).unwrap().q;
        let m = mass_matrix(&model, &q);
        let gb = m.try_inverse().unwrap() * nalgebra::Matrix6::from_diagonal(model.input_gain());
        let d = nalgebra::Matrix6::from_diagonal(
            &(s.controller.ansmc.d.vector() * s.dt_s + puma_shared::Vec6::repeat(1.0)),
        );
        let a = gb.transpose() * d * gb;
        let l = a.symmetric_eigenvalues().max();
        worst = worst.max(l);
    }
    println!("uniform eta limit (spectral): {}", 2.0 / (s.dt_s * worst));
}
