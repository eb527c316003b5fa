//! Issue 18: the ANSMC's feed-forward beyond the paper (`[controller.ansmc]
//! friction_feedforward`, `friction_epsilon`, `gravity_feedforward`; docs/paper.md, "Beyond the
//! paper"). Off, it is the paper's ANSMC bit for bit; the chosen variant beats the SMC on every
//! joint of the four cases without its chattering; the alternatives miss where the docs say.
//! In-process runs; results only, no wall-time assertion.

mod common;

use common::{supervisor, tmp};
use puma_analysis::metrics::RunSummary;
use puma_scenario::{parse_set, ControllerChoice, Scenario};
use puma_stack::inprocess;
use puma_stack::scenarios::BUILTIN;
use std::path::Path;

/// The variant docs/paper.md chooses, as `--variant` / `--set` texts.
const CHOSEN: [&str; 3] = [
    "controller.ansmc.friction_feedforward=desired",
    "controller.ansmc.friction_epsilon=0.005",
    "controller.ansmc.gravity_feedforward=desired",
];

fn scenario(name: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(format!("{name}.toml"));
    Scenario::load(&path).unwrap()
}

fn with(s: &Scenario, sets: &[&str]) -> Scenario {
    let sets: Vec<_> = sets
        .iter()
        .map(|t| parse_set(t, "--set").unwrap())
        .collect();
    s.with_overrides(&sets, "--set").unwrap()
}

fn run(s: &Scenario, c: ControllerChoice) -> RunSummary {
    let record = inprocess::run(s, c).unwrap();
    assert_eq!(record.ticks.len() as u64, s.ticks());
    RunSummary::of(&record, &s.nominal_model())
}

/// The committed ANSMC's numbers (before the keys existed), as f64 bits: 2 s in-process of
/// each uncertain case, computed by this test's code on a worktree of the commit before
/// issue 18 (11e233a). `vsum` folds every commanded voltage's bits.
struct Bits {
    name: &'static str,
    rms: [u64; 6],
    max: [u64; 6],
    tv: [u64; 6],
    energy: [u64; 6],
    vsum: u64,
}

const COMMITTED: [Bits; 2] = [
    Bits {
        name: "joint-uncertain",
        rms: [
            0x3f079a177b0a234f,
            0x3efe7e4ce51a114e,
            0x3ef1c59eec0614bd,
            0x3f0ea4efa693bd99,
            0x3f093739fdfd1c96,
            0x3f1534b23dedc346,
        ],
        max: [
            0x3f3042d25f6ed45e,
            0x3f21cc367c6a4dbd,
            0x3f09b789364b4d03,
            0x3f22a29875c4c0d3,
            0x3f20b4cd4150a429,
            0x3f2d1324f49794f2,
        ],
        tv: [
            0x402bf0911ca4d674,
            0x4027770bf57d9d5d,
            0x402df2721d83b04f,
            0x404435de08ffce00,
            0x4043123bc89aed1f,
            0x40475a0e55ee8309,
        ],
        energy: [
            0x40502ab399ab7652,
            0x405771fe583dac11,
            0x4038c8e8bf9f7832,
            0x4057a003ed4a46f5,
            0x4056ed2432de8f86,
            0x406290ea9ed6f0e4,
        ],
        vsum: 0xd10151e31b7ff69a,
    },
    Bits {
        name: "butterfly-uncertain",
        rms: [
            0x3f24cc0833e7f13e,
            0x3efe4b9eed078ab6,
            0x3ef55d95b5ea5b02,
            0x3f0fc4b7bc1d9fa2,
            0x3f0a7147c2d512e2,
            0x3f1512664877b54c,
        ],
        max: [
            0x3f42d743c1182c00,
            0x3f1e4b9cf18c0c00,
            0x3f1a4a3bd0dec800,
            0x3f22a7e22bc2672d,
            0x3f20bd725ae43e98,
            0x3f2d117523fb62bb,
        ],
        tv: [
            0x40420cffdb281eec,
            0x40283dab0f577766,
            0x40378a1eb3120069,
            0x4042ecc91b8f3f12,
            0x404248c3c95f3b49,
            0x4048e03727182f34,
        ],
        energy: [
            0x4054ed689742baae,
            0x40399c7ff5553aed,
            0x403c935b33880fe7,
            0x40604c902359dc56,
            0x405e11050ff3d6af,
            0x4067b01cc9198a5e,
        ],
        vsum: 0x6fe78d82cc893766,
    },
];

#[test]
fn variant_off_reproduces_the_committed_ansmc_bit_for_bit() {
    let bits = |a: &[f64; 6]| a.map(f64::to_bits);
    for c in &COMMITTED {
        let file = scenario(c.name).with_duration(2.0, "test").unwrap();
        // The defaults, and the keys spelt out as `none` (epsilon is then unused).
        let spelt = with(
            &file,
            &[
                "controller.ansmc.friction_feedforward=none",
                "controller.ansmc.friction_epsilon=0.05",
                "controller.ansmc.gravity_feedforward=none",
            ],
        );
        for s in [&file, &spelt] {
            assert!(s.controller.ansmc.is_paper_law());
            let record = inprocess::run(s, ControllerChoice::Ansmc).unwrap();
            let m = RunSummary::of(&record, &s.nominal_model());
            let mut vsum = 0u64;
            for t in &record.ticks {
                for x in t.voltage.as_ref().unwrap().v {
                    vsum = vsum.rotate_left(7) ^ x.to_bits();
                }
            }
            assert_eq!(record.ticks.len(), 2000, "{}", c.name);
            assert_eq!(bits(&m.tracking.rms_rad), c.rms, "{}: rms", c.name);
            assert_eq!(bits(&m.tracking.max_rad), c.max, "{}: max", c.name);
            assert_eq!(
                bits(&m.control.total_variation_v_per_s),
                c.tv,
                "{}: total variation",
                c.name
            );
            assert_eq!(bits(&m.control.energy_v2s), c.energy, "{}: energy", c.name);
            assert_eq!(vsum, c.vsum, "{}: the voltages", c.name);
        }
    }
}

/// The goal of issue 18, per joint: RMS and max error <= the SMC's, total variation >= 100x
/// below the SMC's, no saturation, RMS and max error <= 1.1x the paper's ANSMC's. The failures.
fn misses(paper: &RunSummary, v: &RunSummary, smc: &RunSummary) -> Vec<String> {
    let mut out = Vec::new();
    for j in 0..6 {
        let (tr, tm) = (&v.tracking, &smc.tracking);
        let j1 = j + 1;
        if tr.rms_rad[j] > tm.rms_rad[j] {
            out.push(format!("j{j1} rms > SMC's"));
        }
        if tr.max_rad[j] > tm.max_rad[j] {
            out.push(format!("j{j1} max > SMC's"));
        }
        if tr.rms_rad[j] > 1.1 * paper.tracking.rms_rad[j] {
            out.push(format!("j{j1} rms > 1.1x the paper's"));
        }
        if tr.max_rad[j] > 1.1 * paper.tracking.max_rad[j] {
            out.push(format!("j{j1} max > 1.1x the paper's"));
        }
        if 100.0 * v.control.total_variation_v_per_s[j] > smc.control.total_variation_v_per_s[j] {
            out.push(format!("j{j1} total variation not 100x below the SMC's"));
        }
        if v.control.saturated_fraction[j] > 0.0 {
            out.push(format!("j{j1} saturates"));
        }
    }
    out
}

#[test]
fn the_chosen_variant_beats_the_smc_on_every_joint_of_the_four_cases() {
    for (name, _) in BUILTIN {
        let s = scenario(name);
        let paper = run(&s, ControllerChoice::Ansmc);
        let smc = run(&s, ControllerChoice::Smc);
        let v = run(&with(&s, &CHOSEN), ControllerChoice::Ansmc);
        let m = misses(&paper, &v, &smc);
        assert!(
            m.is_empty(),
            "{name}: {m:?}\n{}",
            puma_analysis::metrics::per_joint_table(&[
                ("ANSMC", &paper),
                ("variant", &v),
                ("SMC", &smc)
            ])
        );
        // The paper's ANSMC misses it (joint 1's friction), which is what the variant is for.
        assert!(!misses(&paper, &paper, &smc).is_empty(), "{name}");
    }
}

#[test]
fn the_alternatives_miss_the_goal_where_docs_paper_md_says() {
    let ju = scenario("joint-uncertain");
    let (paper, smc) = (
        run(&ju, ControllerChoice::Ansmc),
        run(&ju, ControllerChoice::Smc),
    );
    // Friction alone: joint 2 sags under gravity in the first few tens of ms, while the bias
    // weight learns it (max error at t ~ 0.036 s), as much as the paper's ANSMC and more than
    // the SMC, whose model term holds gravity from the first tick.
    let f = run(
        &with(&ju, &["controller.ansmc.friction_feedforward=desired"]),
        ControllerChoice::Ansmc,
    );
    assert!(f.tracking.max_rad[1] > smc.tracking.max_rad[1], "{f:?}");
    assert!(f.tracking.max_rad[1] >= 0.99 * paper.tracking.max_rad[1]);
    // The measured velocity's sign (`model`) or its steep smooth version (`smooth`) in the
    // command is a high-gain velocity feedback that chatters around the reversals of q1.
    for sets in [
        [
            "controller.ansmc.friction_feedforward=model",
            "controller.ansmc.gravity_feedforward=desired",
        ],
        [
            "controller.ansmc.friction_feedforward=smooth",
            "controller.ansmc.gravity_feedforward=desired",
        ],
    ] {
        let v = run(&with(&ju, &sets), ControllerChoice::Ansmc);
        assert!(
            100.0 * v.control.total_variation_v_per_s[0] > smc.control.total_variation_v_per_s[0],
            "{sets:?}: {:?}",
            v.control
        );
    }
    // A wide smooth sign at the desired velocity under-compensates the reversals: joint 1's
    // max error passes the SMC's on the butterfly.
    let bn = scenario("butterfly-nominal");
    let wide = run(
        &with(
            &bn,
            &[
                "controller.ansmc.friction_feedforward=desired",
                "controller.ansmc.friction_epsilon=0.03",
                "controller.ansmc.gravity_feedforward=desired",
            ],
        ),
        ControllerChoice::Ansmc,
    );
    let smc_bn = run(&bn, ControllerChoice::Smc);
    assert!(wide.tracking.max_rad[0] > smc_bn.tracking.max_rad[0]);
}

#[test]
fn compare_prints_the_three_controllers_per_joint() {
    let out = tmp("friction", "compare");
    let mut args = vec![
        "compare",
        "joint-nominal",
        "--mode",
        "inprocess",
        "--duration",
        "1",
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ];
    for c in CHOSEN {
        args.extend(["--variant", c]);
    }
    let (code, stdout, stderr) = supervisor(&args);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(
        stdout.contains(
            "variant: ANSMC with friction_feedforward = desired, friction_epsilon = 0.005, \
             gravity_feedforward = desired"
        ),
        "{stdout}"
    );
    for block in [
        "rms error (mrad)       ANSMC",
        "max error (mrad)       ANSMC",
        "total variation (V/s)  ANSMC",
        "saturated steps (%)    ANSMC",
    ] {
        assert!(stdout.contains(block), "{block}: {stdout}");
    }
    assert_eq!(
        stdout.matches("\n                       variant ").count(),
        5
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("compare.json")).unwrap()).unwrap();
    assert_eq!(json["ansmc"]["controller"], "ansmc");
    assert_eq!(json["ansmc_variant"]["controller"], "ansmc");
    assert_eq!(
        json["variant"]["controller_ansmc"]["friction_feedforward"],
        "desired"
    );
    assert_eq!(
        json["variant"]["set"].as_array().unwrap().len(),
        CHOSEN.len()
    );
    for d in ["ansmc", "ansmc-variant", "smc"] {
        assert!(out.join(d).join("summary.json").is_file(), "{d}");
    }
    // The variant's numbers are those of the same scenario run with --set.
    let s = with(
        &scenario("joint-nominal")
            .with_duration(1.0, "test")
            .unwrap(),
        &CHOSEN,
    );
    let v = run(&s, ControllerChoice::Ansmc);
    let rms: Vec<f64> = json["ansmc_variant"]["tracking"]["rms_rad"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert_eq!(rms, v.tracking.rms_rad.to_vec());
    // The paper's ANSMC column is the paper's law, also when the scenario file goes beyond it.
    let file = out.with_extension("toml");
    let text = BUILTIN[0].1.replace(
        "[controller.ansmc]\n",
        "[controller.ansmc]\nfriction_feedforward = \"desired\"\n",
    );
    assert_ne!(text, BUILTIN[0].1);
    std::fs::write(&file, text).unwrap();
    let out2 = tmp("friction", "compare-file");
    let (code, stdout, stderr) = supervisor(&[
        "compare",
        file.to_str().unwrap(),
        "--mode",
        "inprocess",
        "--duration",
        "0.5",
        "--no-plots",
        "--out",
        out2.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(stdout.contains("variant: ANSMC with friction_feedforward = desired"));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out2.join("compare.json")).unwrap()).unwrap();
    assert_eq!(json["variant"]["set"].as_array().unwrap().len(), 0);
    let _ = std::fs::remove_file(&file);
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&out2);
}

#[test]
fn a_bad_variant_is_refused_naming_the_key_and_what_is_accepted() {
    for (arg, needle) in [
        (
            "controller.ansmc.friction_feedforward=magic",
            "controller.ansmc.friction_feedforward: unknown variant `magic`, expected one of \
             `none`, `model`, `smooth`, `desired`",
        ),
        (
            "controller.ansmc.friction_epsilon=-1",
            "controller.ansmc.friction_epsilon: joint 1 = -1 is out of range: accepted a finite \
             number > 0",
        ),
        (
            "plant.delta_m=0.2",
            "plant.delta_m is not a key of the ANSMC; accepted: controller.ansmc.KEY=VALUE",
        ),
        ("friction_feedforward", "no `=`"),
    ] {
        let out = tmp("friction", "bad");
        let (code, stdout, stderr) = supervisor(&[
            "compare",
            "joint-nominal",
            "--mode",
            "inprocess",
            "--variant",
            arg,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(code, 2, "{arg}: {stdout}\n{stderr}");
        assert!(stderr.contains(needle), "{arg}: {stderr}");
        assert!(!out.exists(), "{arg}: wrote {}", out.display());
    }
}
