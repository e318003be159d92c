//! Workspace rules checked by tests: the dependency direction of
//! ARCHITECTURE.md (over `cargo metadata`) and the `//!` header of every
//! crate root and module.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap()
}

/// Normal and build dependencies of each workspace crate on other
/// workspace crates, and which crates name a given external package.
fn metadata() -> (
    BTreeMap<String, BTreeSet<String>>,
    BTreeMap<String, BTreeSet<String>>,
) {
    let out = std::process::Command::new(env!("CARGO"))
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .current_dir(root())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let members: BTreeSet<String> = v["packages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap().to_string())
        .collect();
    let mut ours = BTreeMap::new();
    let mut external: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for p in v["packages"].as_array().unwrap() {
        let name = p["name"].as_str().unwrap().to_string();
        let mut deps = BTreeSet::new();
        for d in p["dependencies"].as_array().unwrap() {
            let dn = d["name"].as_str().unwrap().to_string();
            let kind = d["kind"].as_str().unwrap_or("normal");
            if members.contains(&dn) {
                if kind != "dev" {
                    deps.insert(dn);
                }
            } else {
                external.entry(dn).or_default().insert(name.clone());
            }
        }
        ours.insert(name, deps);
    }
    (ours, external)
}

#[test]
fn dependency_direction_follows_architecture() {
    let (deps, external) = metadata();
    let allowed: &[(&str, &[&str])] = &[
        ("cl-embed", &[]),
        ("grid", &[]),
        ("classify", &["grid"]),
        ("cast-cpu", &["grid"]),
        ("cast-vulkan", &["grid", "cl-embed"]),
        ("bench", &["grid", "classify", "cast-cpu", "cast-vulkan"]),
        (
            "xtask",
            &[
                "grid",
                "classify",
                "cast-cpu",
                "cast-vulkan",
                "cl-embed",
                "bench",
            ],
        ),
    ];
    for (name, ok) in allowed {
        let have = deps
            .get(*name)
            .unwrap_or_else(|| panic!("crate {name} missing"));
        for d in have {
            assert!(ok.contains(&d.as_str()), "{name} must not depend on {d}");
        }
    }
    assert_eq!(
        deps.len(),
        allowed.len(),
        "a new crate needs a rule here and in ARCHITECTURE.md"
    );
    for (pkg, only) in [
        ("ash", "cast-vulkan"),
        ("gpu-allocator", "cast-vulkan"),
        ("obvhs", "cast-cpu"),
        // Windows: the libraries see raw handles only; the event loop is
        // the command line's.
        ("ash-window", "cast-vulkan"),
        ("winit", "xtask"),
    ] {
        if let Some(users) = external.get(pkg) {
            assert!(
                users.iter().all(|u| u == only),
                "{pkg} is used by {users:?}, only {only} may"
            );
        }
    }
}

#[test]
fn every_source_file_opens_with_a_module_doc() {
    let mut missing = Vec::new();
    for krate in [
        "grid",
        "classify",
        "cast-cpu",
        "cast-vulkan",
        "cl-embed",
        "bench",
        "xtask",
    ] {
        let mut stack = vec![root().join(krate).join("src")];
        while let Some(dir) = stack.pop() {
            for e in std::fs::read_dir(&dir).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                } else if p.extension().is_some_and(|x| x == "rs") {
                    let text = std::fs::read_to_string(&p).unwrap();
                    if !text.trim_start().starts_with("//!") {
                        missing.push(p.display().to_string());
                    }
                }
            }
        }
    }
    assert!(
        missing.is_empty(),
        "files without a `//!` header: {missing:?}"
    );
}
