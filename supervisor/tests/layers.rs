//! The dependency rule of the workspace (docs/architecture.md, "Crates"): each crate depends
//! only on the layers below it, and the real-time processes link nothing of the tools around
//! a run. Read from cargo itself: `cargo metadata` lists the workspace's crates (a crate this
//! table does not know fails the test, so the rule is kept up to date), and `cargo tree -e
//! normal` gives each crate's normal dependencies with the features that crate alone turns on
//! (so `puma-campaign`, which runs the stack without its `processes` feature, is judged
//! without iceoryx2).

use std::collections::BTreeSet;
use std::process::Command;

/// A crate, the puma crates it may depend on (directly or not), and the external crates it
/// must not depend on.
struct Rule {
    name: &'static str,
    may_use: &'static [&'static str],
    never: &'static [&'static str],
}

const IPC: &str = "iceoryx2";
const TOOLS: [&str; 4] = ["plotters", "mcap", "tungstenite", "rayon"];

const RULES: &[Rule] = &[
    Rule {
        name: "puma-model",
        may_use: &[],
        never: &[IPC, "libc", "clap", "signal-hook", "core_affinity"],
    },
    Rule {
        name: "puma-messages",
        may_use: &["puma-model"],
        never: &[IPC, "plotters", "mcap", "tungstenite", "rayon", "clap"],
    },
    Rule {
        name: "puma-scenario",
        may_use: &["puma-model", "puma-messages"],
        never: &[IPC, "plotters", "mcap", "tungstenite", "rayon"],
    },
    Rule {
        name: "puma-record",
        may_use: &["puma-model", "puma-messages", "puma-scenario"],
        never: &[IPC, "plotters", "mcap", "tungstenite", "rayon"],
    },
    Rule {
        name: "puma-runtime",
        may_use: &["puma-model", "puma-messages", "puma-scenario"],
        never: &["plotters", "mcap", "tungstenite", "rayon"],
    },
    Rule {
        name: "puma-plant",
        may_use: &[
            "puma-model",
            "puma-messages",
            "puma-scenario",
            "puma-runtime",
        ],
        never: &TOOLS,
    },
    Rule {
        name: "puma-controller",
        may_use: &[
            "puma-model",
            "puma-messages",
            "puma-scenario",
            "puma-runtime",
        ],
        never: &TOOLS,
    },
    Rule {
        name: "puma-stack",
        may_use: &[
            "puma-model",
            "puma-messages",
            "puma-scenario",
            "puma-record",
            "puma-runtime",
            "puma-plant",
            "puma-controller",
        ],
        never: &["plotters", "tungstenite", "mcap", "rayon"],
    },
    Rule {
        name: "puma-recording",
        may_use: &[
            "puma-model",
            "puma-messages",
            "puma-scenario",
            "puma-record",
            "puma-runtime",
        ],
        never: &["plotters", "rayon"],
    },
    Rule {
        name: "puma-analysis",
        may_use: &[
            "puma-model",
            "puma-messages",
            "puma-scenario",
            "puma-record",
        ],
        never: &[IPC, "mcap", "tungstenite", "rayon"],
    },
    Rule {
        name: "puma-campaign",
        may_use: &[
            "puma-model",
            "puma-messages",
            "puma-scenario",
            "puma-record",
            "puma-plant",
            "puma-controller",
            "puma-stack",
            "puma-analysis",
        ],
        never: &[IPC, "mcap", "tungstenite"],
    },
    Rule {
        name: "puma-supervisor",
        may_use: &[
            "puma-model",
            "puma-messages",
            "puma-scenario",
            "puma-record",
            "puma-runtime",
            "puma-plant",
            "puma-controller",
            "puma-stack",
            "puma-recording",
            "puma-analysis",
            "puma-campaign",
        ],
        never: &[],
    },
    Rule {
        name: "puma-bench",
        may_use: &[
            "puma-model",
            "puma-messages",
            "puma-scenario",
            "puma-record",
            "puma-runtime",
            "puma-plant",
            "puma-controller",
            "puma-stack",
            "puma-recording",
            "puma-analysis",
            "puma-campaign",
            "puma-supervisor",
        ],
        never: &[],
    },
];

fn cargo() -> Command {
    let mut c = Command::new(option_env!("CARGO").unwrap_or("cargo"));
    c.current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    c
}

/// Every crate `package` depends on (normal dependencies, its own features), itself included.
fn normal_dependencies(package: &str) -> BTreeSet<String> {
    let out = cargo()
        .args([
            "tree",
            "--offline",
            "-e",
            "normal",
            "--prefix",
            "none",
            "-p",
            package,
        ])
        .output()
        .expect("cargo runs");
    assert!(
        out.status.success(),
        "cargo tree -p {package}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(str::to_string)
        .collect()
}

#[test]
fn every_crate_of_the_workspace_has_its_rule() {
    let out = cargo()
        .args([
            "metadata",
            "--offline",
            "--no-deps",
            "--format-version",
            "1",
        ])
        .output()
        .expect("cargo runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let members: BTreeSet<String> = meta["packages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap().to_string())
        .collect();
    let known: BTreeSet<String> = RULES.iter().map(|r| r.name.to_string()).collect();
    assert_eq!(
        members, known,
        "the workspace's crates and the rules of this test (and docs/architecture.md) differ"
    );
}

#[test]
fn each_crate_depends_only_on_the_layers_below_it() {
    let mut broken = Vec::new();
    for rule in RULES {
        let deps = normal_dependencies(rule.name);
        assert!(deps.contains(rule.name), "{}: {deps:?}", rule.name);
        for d in &deps {
            let puma = d.starts_with("puma-") && d != rule.name;
            if puma && !rule.may_use.contains(&d.as_str()) {
                broken.push(format!(
                    "{} depends on {d} (a layer it may not use)",
                    rule.name
                ));
            }
            if rule.never.contains(&d.as_str()) {
                broken.push(format!("{} depends on {d}", rule.name));
            }
        }
    }
    assert!(
        broken.is_empty(),
        "the dependency rule is broken:\n{}",
        broken.join("\n")
    );
}

#[test]
fn the_real_time_processes_link_no_plotting_recording_websocket_or_thread_pool() {
    for process in ["puma-plant", "puma-controller"] {
        let deps = normal_dependencies(process);
        for tool in TOOLS {
            assert!(!deps.contains(tool), "{process} depends on {tool}");
        }
        // It is the IPC process it is meant to be.
        assert!(deps.contains(IPC), "{process}: {deps:?}");
    }
}
