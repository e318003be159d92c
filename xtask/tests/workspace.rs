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
        ("gcode-job", &["grid"]),
        ("bench", &["grid", "classify", "cast-cpu", "cast-vulkan"]),
        (
            "xtask",
            &[
                "grid",
                "classify",
                "cast-cpu",
                "cast-vulkan",
                "cl-embed",
                "gcode-job",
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
        "gcode-job",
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

/// The files a tidy check reads: the tracked (and new, not ignored) files
/// with these extensions, outside test fixtures.
fn tidy_files() -> Vec<std::path::PathBuf> {
    let out = std::process::Command::new("git")
        .args(["ls-files", "--cached", "--others", "--exclude-standard"])
        .current_dir(root())
        .output();
    let listed: Vec<String> = match out {
        Ok(o) if o.status.success() => String::from_utf8_lossy(&o.stdout)
            .lines()
            .map(str::to_string)
            .collect(),
        // Not a git checkout (a source archive): walk the tree.
        _ => {
            let mut all = Vec::new();
            let mut stack = vec![root().to_path_buf()];
            while let Some(dir) = stack.pop() {
                for e in std::fs::read_dir(&dir).unwrap() {
                    let p = e.unwrap().path();
                    let name = p.file_name().unwrap().to_string_lossy().to_string();
                    if p.is_dir() {
                        if !name.starts_with('.') && name != "target" {
                            stack.push(p);
                        }
                    } else {
                        all.push(p.strip_prefix(root()).unwrap().display().to_string());
                    }
                }
            }
            all
        }
    };
    listed
        .into_iter()
        .filter(|p| {
            [".md", ".rs", ".glsl", ".comp", ".sh"]
                .iter()
                .any(|x| p.ends_with(x))
                && !p.split('/').any(|c| c == "fixtures")
        })
        .map(|p| root().join(p))
        .filter(|p| p.is_file())
        .collect()
}

/// The words and phrases the tidy check refuses, joined from halves so that
/// this file does not itself hold them (other checks grep the tree for
/// them too): (what a line says, its name in the report).
fn refused() -> [(String, &'static str); 7] {
    let w = |a: &str, b: &str| format!("{a}{b}");
    [
        (w("sess", "ion"), "S-word"),
        (w("sess", "ions"), "S-word"),
        (w("lea", "se"), "L-word"),
        (w("fresh h", "100"), "fresh card"),
        (w("fresh h", "200"), "fresh card"),
        (w("development b", "ox"), "the developer's machine"),
        (w("device mach", "ine"), "the GPU machine"),
    ]
}

/// What a line says of how the work was organised rather than of the
/// product, if anything: words for the people and the schedule behind a
/// change, and `#N` references to an issue tracker a clone does not have.
fn organisational(line: &str) -> Option<&'static str> {
    let l = line.to_lowercase();
    let words: Vec<&str> = l
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .collect();
    // One word: a whole word; phrases: the words apart by spaces only
    // (`"device": machine` is code).
    let phrase = |p: &str| {
        l.match_indices(p).any(|(i, _)| {
            let before = l[..i].chars().next_back();
            let after = l[i + p.len()..].chars().next();
            !before.is_some_and(char::is_alphanumeric) && !after.is_some_and(char::is_alphanumeric)
        })
    };
    for (p, what) in refused() {
        let hit = if p.contains(' ') {
            phrase(&p)
        } else {
            words.contains(&p.as_str())
        };
        if hit {
            return Some(what);
        }
    }
    let call = ["ca", "ll "].concat();
    let call_n = l.match_indices(call.as_str()).any(|(i, _)| {
        !l[..i]
            .chars()
            .next_back()
            .is_some_and(char::is_alphanumeric)
            && l[i + 5..]
                .chars()
                .next()
                .is_some_and(|c| c.is_ascii_digit())
    });
    if call_n {
        return Some("call N");
    }
    let b = l.as_bytes();
    for i in 0..b.len() {
        let issue_ref = b[i] == b'#'
            && b.get(i + 1).is_some_and(u8::is_ascii_digit)
            && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'&'));
        if issue_ref {
            return Some("#N issue number");
        }
    }
    None
}

#[test]
fn tidy_organisational_words_fail_the_check() {
    let r = refused().map(|x| x.0);
    let call = ["ca", "ll 12"].concat();
    for bad in [
        format!("measured in the seventeenth {}", r[0]),
        format!("{} differ", r[1].to_uppercase()),
        format!("the {} ran out", r[2]),
        format!("on a {}", r[3].to_uppercase()),
        format!("timed on the {}", r[5]),
        format!("the {} has no Rust", r[6]),
        format!("see {call}"),
        "fixes #8".to_string(),
        "(#10's target)".to_string(),
    ] {
        assert!(organisational(&bad).is_some(), "{bad}");
    }
    for good in [
        "#[derive(Debug)]",
        "#line 12 \"cell.glsl\"",
        "a call to cast()",
        "the H100 (commit abc1234, 2026-12-23)",
        "&#8212;",
        "format!(\"{x:#?}\")",
        "a called function",
        "\"device\": machine,",
        "recall 3 times",
    ] {
        assert!(organisational(good).is_none(), "{good}");
    }
}

#[test]
fn tidy_no_words_about_how_the_work_was_organised() {
    let this = Path::new(file!()).file_name().unwrap().to_owned();
    let mut found = Vec::new();
    for path in tidy_files() {
        if path.file_name() == Some(&this) {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap_or_default();
        for (n, line) in text.lines().enumerate() {
            if let Some(what) = organisational(line) {
                found.push(format!(
                    "{}:{}: {what}: {}",
                    path.strip_prefix(root()).unwrap().display(),
                    n + 1,
                    line.trim()
                ));
            }
        }
    }
    assert!(
        found.is_empty(),
        "{} lines speak of how the work was organised, not of the product (name commit, device and date instead):\n{}",
        found.len(),
        found.join("\n")
    );
}
