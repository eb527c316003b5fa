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
        name: "puma-link",
        may_use: &["puma-model", "puma-messages"],
        never: &[IPC, "plotters", "mcap", "tungstenite", "rayon"],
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
            "puma-link",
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
        // Only `puma-controller` (its `remote` feature, through `puma-link`) links zenoh.
        never: &["zenoh"],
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
            "puma-link",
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

/// The top-level modules of a crate's `src` (a file `x.rs` or a folder `x/`), each with the
/// text of its files (comments and test modules left out).
fn modules(src: &std::path::Path) -> Vec<(String, String)> {
    fn text_of(path: &std::path::Path, out: &mut String) {
        if path.is_dir() {
            let mut entries: Vec<_> = std::fs::read_dir(path).unwrap().flatten().collect();
            entries.sort_by_key(|e| e.path());
            for e in entries {
                text_of(&e.path(), out);
            }
        } else if path.extension().is_some_and(|x| x == "rs") {
            let t = std::fs::read_to_string(path).unwrap();
            // The code before the first test module, without its comments.
            let code = t.split("#[cfg(test)]").next().unwrap_or("");
            for line in code.lines().filter(|l| !l.trim_start().starts_with("//")) {
                out.push_str(line);
                out.push('\n');
            }
        }
    }
    let mut mods = Vec::new();
    for e in std::fs::read_dir(src).unwrap().flatten() {
        let path = e.path();
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        if name == "lib" || name == "main" {
            continue;
        }
        let mut text = String::new();
        text_of(&path, &mut text);
        mods.push((name, text));
    }
    mods
}

#[test]
fn no_module_of_a_crate_imports_another_in_a_circle() {
    let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    let mut circles = Vec::new();
    for rule in RULES {
        let folder = match rule.name {
            "puma-model" | "puma-messages" | "puma-scenario" | "puma-record" | "puma-runtime" => {
                format!("shared/{}", &rule.name[5..])
            }
            other => other[5..].to_string(),
        };
        let mods = modules(&root.join(folder).join("src"));
        let names: Vec<&str> = mods.iter().map(|(n, _)| n.as_str()).collect();
        // Module -> the crate's other modules it names.
        let uses = |text: &str| -> Vec<usize> {
            (0..names.len())
                .filter(|&j| {
                    let pat = format!("crate::{}", names[j]);
                    text.match_indices(&pat).any(|(i, _)| {
                        let next = text[i + pat.len()..].chars().next();
                        !next.is_some_and(|c| c.is_alphanumeric() || c == '_')
                    })
                })
                .collect()
        };
        let edges: Vec<Vec<usize>> = mods.iter().map(|(_, t)| uses(t)).collect();
        // A module that reaches itself through the others is in a circle.
        for start in 0..names.len() {
            let mut seen = vec![false; names.len()];
            let mut todo: Vec<usize> = edges[start]
                .iter()
                .copied()
                .filter(|&j| j != start)
                .collect();
            while let Some(j) = todo.pop() {
                if j == start {
                    circles.push(format!("{}: {}", rule.name, names[start]));
                    break;
                }
                if !std::mem::replace(&mut seen[j], true) {
                    todo.extend(edges[j].iter().copied());
                }
            }
        }
    }
    assert!(
        circles.is_empty(),
        "modules that import each other in a circle:\n{}",
        circles.join("\n")
    );
}
