//! The constants in `src/params.rs` are the numbers of the data files they were taken from.

use puma_model::params::{PUMA560_LINKS, PUMA560_MOTORS, V_MAX};
use puma_model::Puma560;
use serde_json::Value;

fn load(name: &str) -> Value {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("data")
        .join(name);
    serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

#[test]
fn link_constants_match_puma560_params_json() {
    let p = load("puma560_params.json");
    let links = p["links"].as_array().unwrap();
    assert_eq!(links.len(), 6);
    for (i, (l, c)) in links.iter().zip(PUMA560_LINKS.iter()).enumerate() {
        let ctx = format!("link {}", i + 1);
        assert_eq!(f(&l["d"]), c.d, "{ctx} d");
        assert_eq!(f(&l["a"]), c.a, "{ctx} a");
        assert_eq!(f(&l["alpha"]), c.alpha, "{ctx} alpha");
        assert_eq!(f(&l["offset"]), c.offset, "{ctx} offset");
        assert_eq!(f(&l["m"]), c.m, "{ctx} m");
        assert_eq!(f(&l["Jm"]), c.jm, "{ctx} Jm");
        assert_eq!(f(&l["B"]), c.b, "{ctx} B");
        assert_eq!(f(&l["G"]), c.g, "{ctx} G");
        for k in 0..2 {
            assert_eq!(f(&l["Tc"][k]), c.tc[k], "{ctx} Tc");
            assert_eq!(f(&l["qlim"][k]), c.qlim[k], "{ctx} qlim");
        }
        for r in 0..3 {
            assert_eq!(f(&l["r"][r]), c.r[r], "{ctx} r");
            for col in 0..3 {
                assert_eq!(f(&l["I"][r][col]), c.inertia[r][col], "{ctx} I");
            }
        }
    }
    let g: Vec<f64> = p["gravity"].as_array().unwrap().iter().map(f).collect();
    assert_eq!(g, puma_model::params::GRAVITY.to_vec());
}

#[test]
fn motor_constants_match_puma560_motors_json() {
    let m = load("puma560_motors.json");
    for i in 0..6 {
        assert_eq!(f(&m["Km_Nm_per_A"]["value"][i]), PUMA560_MOTORS.km[i]);
        assert_eq!(f(&m["Ke_V_s_per_rad"]["value"][i]), PUMA560_MOTORS.ke[i]);
        assert_eq!(f(&m["Ra_ohm"]["value"][i]), PUMA560_MOTORS.ra[i]);
    }
    assert_eq!(f(&m["V_max"]["value"]), V_MAX);
    // The derived link-side constants (rounded in the file) agree with the model's.
    let model = Puma560::plant();
    for i in 0..6 {
        let k = f(&m["derived_link_side"]["K_Nm_per_V = |G| Km / Ra"][i]);
        let b = f(&m["derived_link_side"]["back_emf_damping_Nms_per_rad = G^2 Km Ke / Ra"][i]);
        assert!((model.actuators.gain[i] - k).abs() < 1e-3, "K{}", i + 1);
        assert!(
            (model.actuators.back_emf[i] - b).abs() < 1e-2,
            "back-EMF {}",
            i + 1
        );
    }
}

#[test]
fn reflected_drivetrain_matches_the_toolbox() {
    let p = load("puma560_params.json");
    let model = Puma560::toolbox();
    for i in 0..6 {
        let l = &p["links"][i];
        assert!((model.actuators.armature[i] - f(&l["reflected_inertia_G2Jm"])).abs() < 1e-12);
        assert!((model.actuators.viscous[i] - f(&l["reflected_viscous_G2B"])).abs() < 1e-12);
        assert!(
            (model.actuators.coulomb_pos[i] - f(&l["reflected_coulomb_absG_Tc"][0])).abs() < 1e-12
        );
        assert!(
            (model.actuators.coulomb_neg[i] - f(&l["reflected_coulomb_absG_Tc"][1])).abs() < 1e-12
        );
    }
}
