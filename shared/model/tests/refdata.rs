//! Conformance of the model with Corke's Robotics Toolbox (cross-checked against pinocchio).
//!
//! For every sample of the reference file and both variants (`rigid`, `full`) it checks fkine,
//! jacob0, inertia, coriolis_qd, gravload, rne, and forward dynamics (`accel` from `tau_fd`).
//! Tolerances: 1e-9 absolute for kinematics, M and torques; 1e-8 relative for forward dynamics.
//!
//! The default file is `shared/data/puma560_public.json` (a copy of the team's reference set,
//! see `data/PROVENANCE.md`). Set `PUMA_REFDATA=/path/to/other.json` to check another file of the
//! same format. A missing quantity or a sample count that disagrees with the header fails the
//! test: nothing is skipped.

use puma_model::dynamics::{
    coriolis_qd, forward_dynamics, gravity_torque, inverse_dynamics, mass_matrix,
};
use puma_model::kinematics::{fkine, jacobian};
use puma_model::{Mat4, Mat6, Puma560, Vec6};
use serde::Deserialize;
use std::path::{Path, PathBuf};

const ABS_TOL: f64 = 1e-9;
const REL_TOL_FD: f64 = 1e-8;

#[derive(Deserialize)]
struct RefFile {
    header: Header,
    samples: Vec<Sample>,
}

#[derive(Deserialize)]
struct Header {
    n_samples: usize,
}

#[derive(Deserialize)]
struct Sample {
    id: u64,
    q: [f64; 6],
    qd: [f64; 6],
    qdd: [f64; 6],
    fkine: [[f64; 4]; 4],
    jacob0: [[f64; 6]; 6],
    rigid: VariantData,
    full: VariantData,
}

#[derive(Deserialize)]
struct VariantData {
    inertia: [[f64; 6]; 6],
    coriolis_qd: [f64; 6],
    gravload: [f64; 6],
    rne: [f64; 6],
    tau_fd: [f64; 6],
    accel: [f64; 6],
}

/// One value that is out of tolerance.
#[derive(Debug, Clone, PartialEq)]
struct Mismatch {
    sample: u64,
    quantity: String,
    index: String,
    got: f64,
    expected: f64,
}

impl std::fmt::Display for Mismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "sample {} {}{}: got {:.17e}, expected {:.17e} (diff {:.3e})",
            self.sample,
            self.quantity,
            self.index,
            self.got,
            self.expected,
            self.got - self.expected
        )
    }
}

fn default_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/puma560_public.json")
}

fn reference_path() -> PathBuf {
    match std::env::var_os("PUMA_REFDATA") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => default_path(),
    }
}

fn load(path: &Path) -> Result<RefFile, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read reference file {}: {e}", path.display()))?;
    let file: RefFile = serde_json::from_str(&text).map_err(|e| {
        format!(
            "reference file {} is not in the expected format: {e}",
            path.display()
        )
    })?;
    if file.samples.len() != file.header.n_samples {
        return Err(format!(
            "reference file {}: header says {} samples, found {}",
            path.display(),
            file.header.n_samples,
            file.samples.len()
        ));
    }
    if file.samples.is_empty() {
        return Err(format!("reference file {} has no samples", path.display()));
    }
    Ok(file)
}

struct Checker {
    sample: u64,
    mismatches: Vec<Mismatch>,
    checked: usize,
}

impl Checker {
    fn abs(&mut self, quantity: &str, index: String, got: f64, expected: f64) {
        self.checked += 1;
        // Written so that a NaN fails.
        let within = (got - expected).abs() <= ABS_TOL;
        if !within {
            self.push(quantity, index, got, expected);
        }
    }

    fn rel(&mut self, quantity: &str, index: String, got: f64, expected: f64) {
        self.checked += 1;
        let within = (got - expected).abs() <= REL_TOL_FD * expected.abs().max(1.0);
        if !within {
            self.push(quantity, index, got, expected);
        }
    }

    fn push(&mut self, quantity: &str, index: String, got: f64, expected: f64) {
        self.mismatches.push(Mismatch {
            sample: self.sample,
            quantity: quantity.to_string(),
            index,
            got,
            expected,
        });
    }

    fn vec6(&mut self, quantity: &str, got: &Vec6, expected: &[f64; 6], relative: bool) {
        for i in 0..6 {
            let idx = format!("[{i}]");
            if relative {
                self.rel(quantity, idx, got[i], expected[i]);
            } else {
                self.abs(quantity, idx, got[i], expected[i]);
            }
        }
    }

    fn mat6(&mut self, quantity: &str, got: &Mat6, expected: &[[f64; 6]; 6]) {
        for (r, row) in expected.iter().enumerate() {
            for (c, e) in row.iter().enumerate() {
                self.abs(quantity, format!("[{r}][{c}]"), got[(r, c)], *e);
            }
        }
    }

    fn mat4(&mut self, quantity: &str, got: &Mat4, expected: &[[f64; 4]; 4]) {
        for (r, row) in expected.iter().enumerate() {
            for (c, e) in row.iter().enumerate() {
                self.abs(quantity, format!("[{r}][{c}]"), got[(r, c)], *e);
            }
        }
    }
}

/// Check every sample of `file`; returns the mismatches and how many values were compared.
fn check(file: &RefFile) -> (Vec<Mismatch>, usize) {
    let rigid = Puma560::rigid();
    let full = Puma560::toolbox();
    let mut checker = Checker {
        sample: 0,
        mismatches: Vec::new(),
        checked: 0,
    };
    for s in &file.samples {
        checker.sample = s.id;
        let q = Vec6::from(s.q);
        let qd = Vec6::from(s.qd);
        let qdd = Vec6::from(s.qdd);
        checker.mat4("fkine", &fkine(&full, &q), &s.fkine);
        checker.mat6("jacob0", &jacobian(&full, &q), &s.jacob0);
        for (name, model, data) in [("rigid", &rigid, &s.rigid), ("full", &full, &s.full)] {
            checker.mat6(
                &format!("{name}.inertia"),
                &mass_matrix(model, &q),
                &data.inertia,
            );
            checker.vec6(
                &format!("{name}.coriolis_qd"),
                &coriolis_qd(model, &q, &qd),
                &data.coriolis_qd,
                false,
            );
            checker.vec6(
                &format!("{name}.gravload"),
                &gravity_torque(model, &q),
                &data.gravload,
                false,
            );
            checker.vec6(
                &format!("{name}.rne"),
                &inverse_dynamics(model, &q, &qd, &qdd),
                &data.rne,
                false,
            );
            let accel = forward_dynamics(model, &q, &qd, &Vec6::from(data.tau_fd))
                .unwrap_or_else(|e| panic!("sample {}: {name} forward dynamics failed: {e}", s.id));
            checker.vec6(&format!("{name}.accel"), &accel, &data.accel, true);
        }
    }
    (checker.mismatches, checker.checked)
}

fn report(path: &Path, mismatches: &[Mismatch]) -> String {
    let mut msg = format!(
        "{} values out of tolerance in {}:\n",
        mismatches.len(),
        path.display()
    );
    for m in mismatches.iter().take(40) {
        msg.push_str(&format!("  {m}\n"));
    }
    if mismatches.len() > 40 {
        msg.push_str(&format!("  ... and {} more\n", mismatches.len() - 40));
    }
    msg
}

#[test]
fn model_matches_reference_file() {
    let path = reference_path();
    let file = load(&path).unwrap_or_else(|e| panic!("{e}"));
    let (mismatches, checked) = check(&file);
    // 16 fkine + 36 jacob0 + 2 x (36 + 4 x 6) per sample.
    assert_eq!(checked, file.samples.len() * (16 + 36 + 2 * (36 + 4 * 6)));
    assert!(mismatches.is_empty(), "{}", report(&path, &mismatches));
    eprintln!(
        "{}: {} samples, {checked} values within tolerance",
        path.display(),
        file.samples.len()
    );
}

/// The conformance check must fail for a file with one perturbed value, whichever quantity it is.
#[test]
fn one_perturbed_value_fails_the_check() {
    let text = std::fs::read_to_string(default_path()).expect("default reference file");
    let cases: [(&[&str], usize, usize, &str); 13] = [
        (&["fkine"], 0, 3, "fkine"),
        (&["jacob0"], 2, 1, "jacob0"),
        (&["rigid", "inertia"], 1, 2, "rigid.inertia"),
        (&["full", "inertia"], 4, 4, "full.inertia"),
        (&["rigid", "coriolis_qd"], 0, 2, "rigid.coriolis_qd"),
        (&["full", "coriolis_qd"], 0, 5, "full.coriolis_qd"),
        (&["rigid", "gravload"], 0, 1, "rigid.gravload"),
        (&["full", "gravload"], 0, 3, "full.gravload"),
        (&["rigid", "rne"], 0, 0, "rigid.rne"),
        (&["full", "rne"], 0, 4, "full.rne"),
        (&["rigid", "accel"], 0, 1, "rigid.accel"),
        (&["full", "accel"], 0, 5, "full.accel"),
        (&["full", "accel"], 0, 0, "full.accel"),
    ];
    for (n, (keys, row, col, quantity)) in cases.iter().enumerate() {
        let mut value: serde_json::Value = serde_json::from_str(&text).unwrap();
        let sample = (7 + 7 * n) % 100;
        let mut node = &mut value["samples"][sample];
        for k in keys.iter() {
            node = &mut node[*k];
        }
        // Vectors are indexed by `col` only; matrices by [row][col].
        let target = if node[0].is_array() {
            &mut node[*row][*col]
        } else {
            &mut node[*col]
        };
        let old = target.as_f64().unwrap();
        // Well beyond either tolerance, but small: 1e-6 absolute and relative.
        *target = serde_json::json!(old + 1e-6 * old.abs().max(1.0));
        let file: RefFile = serde_json::from_value(value).unwrap();
        let (mismatches, _) = check(&file);
        assert_eq!(
            mismatches.len(),
            1,
            "perturbing sample {sample} {quantity} must give exactly one mismatch, got {mismatches:?}"
        );
        assert_eq!(mismatches[0].quantity, *quantity);
        assert_eq!(mismatches[0].sample, sample as u64);
    }
}

#[test]
fn a_file_with_a_missing_quantity_is_an_error() {
    let text = std::fs::read_to_string(default_path()).unwrap();
    let mut value: serde_json::Value = serde_json::from_str(&text).unwrap();
    value["samples"][3]["full"]
        .as_object_mut()
        .unwrap()
        .remove("gravload");
    let dir = std::env::temp_dir().join(format!("puma-refdata-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("missing.json");
    std::fs::write(&path, serde_json::to_string(&value).unwrap()).unwrap();
    let err = load(&path)
        .err()
        .expect("a missing quantity must be an error");
    assert!(err.contains("gravload"), "{err}");
    value["samples"].as_array_mut().unwrap().pop();
    value["samples"][3]["full"]["gravload"] = serde_json::json!([0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    std::fs::write(&path, serde_json::to_string(&value).unwrap()).unwrap();
    let err = load(&path).err().expect("a short file must be an error");
    assert!(err.contains("header says 100 samples, found 99"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
