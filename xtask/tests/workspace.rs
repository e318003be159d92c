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
        // Plane polygons: a level arc's union (gcode-job's sweeps).
        ("i_triangle", "gcode-job"),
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

/// A crate's modules bottom-up: each entry is one layer, the module paths
/// in it (`""` is the crate root, `a` a folder's `mod.rs`, `a::b` a file).
/// A file may import (`crate::…`, `super::…`) only modules of layers below
/// its own, never its own layer or one above. Test modules
/// (`#[cfg(test)]` to its closing brace in column 0) are not checked.
const LAYERS: &[(&str, &[&[&str]])] = &[
    (
        "cast-cpu",
        &[
            &["ray::tri"],
            &["ray::dda", "ray::records", "ray::simd"],
            &["ray"],
            &["count::events", "count::origin"],
            &["count::secondary"],
            &["count::walk"],
            &["count"],
            &["frame", "design"],
            &[
                "casters::bvh",
                "casters::counting",
                "casters::nearest",
                "casters::oracle",
                "casters::packet",
            ],
            &["casters"],
            &[""],
            &["verify::reference", "verify::stress"],
            &["verify::accuracy"],
            &["verify::tester"],
            &["verify"],
        ],
    ),
    (
        "grid",
        &[
            &["error", "geom", "real", "rng"],
            &["camera", "mesh", "io::read"],
            &["io::obj", "io::ply", "io::stl", "io::gltf"],
            &["io"],
            &["scene"],
            &["generate", "hits", "grid"],
            &["io::image", "io::scene_file"],
            &["flat"],
            &["split"],
            &[""],
        ],
    ),
    // The root defines `Class`, which both modules use.
    ("classify", &[&[""], &["volume", "refs"], &["classified"]]),
    (
        "gcode-job",
        &[
            &["error"],
            &["words", "tools"],
            &["program", "sweep"],
            &[""],
            &["envelope"],
        ],
    ),
    ("cl-embed", &[&["flatten"], &[""]]),
    (
        "cast-vulkan",
        &[
            &["glsl", "abi::variant", "abi::layout"],
            &["abi"],
            &["registry"],
            &["error"],
            &["vk::instance"],
            &["vk::buffer", "vk::commands"],
            &["vk::device"],
            &["vk::image"],
            &["vk"],
            &["shaders", "settings"],
            &["pipelines", "plan"],
            &["scene::live"],
            &["scene"],
            &["cast"],
            &[
                "cast::open",
                "cast::scene",
                "cast::live",
                "cast::design",
                "cast::record",
                "cast::frame",
                "cast::on_device",
                "cast::stats",
                "cast::selftest",
            ],
            &["multi", "present::params"],
            &["present"],
            &["present::setup", "present::frame"],
            &[""],
        ],
    ),
];

/// The module path of a source file under `src/` (`lib.rs` → `""`,
/// `a/mod.rs` → `a`, `a/b.rs` → `a::b`).
fn module_of(src: &Path, file: &Path) -> String {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if matches!(parts.last().map(String::as_str), Some("lib" | "mod")) {
        parts.pop();
    }
    parts.join("::")
}

/// A source text without comments and test items (`#[cfg(test)]` at the
/// start of a line, to the next closing brace in column 0).
fn code_of(text: &str) -> String {
    let mut out = Vec::new();
    let mut in_test = false;
    for l in text.lines() {
        if l.starts_with("#[cfg(test)]") {
            in_test = true;
        } else if in_test {
            // The test item ends at the first closing brace in column 0.
            in_test = l != "}";
        } else {
            out.push(l.find("//").map_or(l, |i| &l[..i]));
        }
    }
    out.join("\n")
}

/// The length of the path at the start of `s` (`a::b::C`).
fn path_len(s: &str) -> usize {
    s.find(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
        .unwrap_or(s.len())
}

/// The paths `prefix` starts in `code`, each joined to `base`; a group
/// `prefix{a, b::c}` gives each of its members.
fn paths_after(code: &str, prefix: &str, base: &str) -> Vec<String> {
    items_after(code, prefix, base)
        .iter()
        .map(|i| i[..path_len(i)].trim_end_matches("::").to_string())
        .collect()
}

/// [`paths_after`]'s items as written (`a::B as C`).
fn items_after(code: &str, prefix: &str, base: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(i) = rest.find(prefix) {
        let before = rest[..i].chars().last();
        rest = &rest[i + prefix.len()..];
        if !before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
            use_tree(rest, base, &mut out);
        }
    }
    out
}

/// The items of the use tree at the start of `s` (`a::{b, c::{d, e as f}}`),
/// each joined to `base`, into `out`; returns the length it read.
fn use_tree(s: &str, base: &str, out: &mut Vec<String>) -> usize {
    let join = |p: &str| {
        [base, p.trim_end_matches("::")]
            .into_iter()
            .filter(|s| !s.is_empty())
            .collect::<Vec<_>>()
            .join("::")
    };
    let head = path_len(s);
    let Some(group) = s[head..].strip_prefix('{') else {
        let end = s.find([';', ',', '}', '\n']).unwrap_or(s.len());
        out.push(join(s[..end].trim()));
        return end;
    };
    let base = join(&s[..head]);
    let mut k = 0;
    loop {
        let skip = group[k..].len() - group[k..].trim_start().len();
        k += skip;
        match group[k..].chars().next() {
            None => return head + 1 + k,
            Some('}') => return head + 2 + k,
            Some(',') => k += 1,
            Some(_) => k += use_tree(&group[k..], &base, out),
        }
    }
}

/// The module paths a source text of module `me` imports: through
/// `crate::` and `super::`, and, in a crate root or `mod.rs`, a `use` of
/// one of its own child modules (`use child::…`; a `pub use` there is a
/// re-export, not an import). Comments and test modules are skipped.
fn imported_paths(text: &str, me: &str) -> Vec<String> {
    let code = code_of(text);
    let mut parent: Vec<&str> = me.split("::").filter(|s| !s.is_empty()).collect();
    parent.pop();
    let mut out = paths_after(&code, "crate::", "");
    out.extend(paths_after(&code, "super::", &parent.join("::")));
    // A root or `mod.rs` naming a child module (`child::f()`, `use
    // child::T`) imports it; its `pub use` re-exports do not.
    let children: Vec<&str> = code
        .lines()
        .filter_map(|l| {
            let l = l.trim();
            let l = l.strip_prefix("pub ").unwrap_or(l);
            let l = l.strip_prefix("pub(crate) ").unwrap_or(l);
            l.strip_prefix("mod ")?.strip_suffix(';')
        })
        .collect();
    let own: String = code
        .split_inclusive(';')
        .filter(|st| !st.trim().starts_with("pub use "))
        .collect();
    for c in children {
        let base = [me, c]
            .iter()
            .filter(|s| !s.is_empty())
            .copied()
            .collect::<Vec<_>>()
            .join("::");
        out.extend(paths_after(&own, &format!("{c}::"), &base));
    }
    out
}

/// The crate root's re-exports: item name → the path it names
/// (`pub use scene::{Scene, StructureInfo};` gives `Scene` → `scene::Scene`).
fn reexports(root_text: &str) -> BTreeMap<String, String> {
    let mut map = BTreeMap::new();
    for stmt in code_of(root_text).split(';') {
        let Some(rest) = stmt.trim().strip_prefix("pub use ") else {
            continue;
        };
        let mut items = Vec::new();
        use_tree(rest, "", &mut items);
        for item in items {
            let (path, alias) = match item.split_once(" as ") {
                Some((p, a)) => (p.trim(), a.trim()),
                None => (item.as_str(), item.rsplit("::").next().unwrap_or("")),
            };
            map.insert(alias.to_string(), path.to_string());
        }
    }
    map
}

/// The layer of an imported path: that of the longest listed module it
/// starts with (an item of the crate root is the root's).
fn layer_of(layers: &[&[&str]], path: &str) -> Option<(usize, String)> {
    let segs: Vec<&str> = path.split("::").collect();
    (0..=segs.len()).rev().find_map(|n| {
        let m = segs[..n].join("::");
        layers
            .iter()
            .position(|l| l.contains(&m.as_str()))
            .map(|i| (i, m))
    })
}

/// The edges a crate's files break, each (file's module, imported module,
/// a line saying so): `file → module` where the module's layer is not
/// below the file's, and the modules the table does not list.
fn layer_violations(krate: &str, layers: &[&[&str]]) -> Vec<(String, String, String)> {
    let src = root().join(krate).join("src");
    let mut files = Vec::new();
    let mut stack = vec![src.clone()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                files.push(p);
            }
        }
    }
    files.sort();
    let root_text = std::fs::read_to_string(src.join("lib.rs")).unwrap();
    let reexported = reexports(&root_text);
    let mut bad = Vec::new();
    for f in &files {
        let me = module_of(&src, f);
        let Some(mine) = layers.iter().position(|l| l.contains(&me.as_str())) else {
            bad.push((
                me.clone(),
                String::new(),
                format!("{krate}: module `{me}` is in no layer"),
            ));
            continue;
        };
        let text = std::fs::read_to_string(f).unwrap();
        for path in imported_paths(&text, &me) {
            // `crate::Scene` is the module the root re-exports it from.
            let (first, rest) = path.split_once("::").unwrap_or((&path, ""));
            let path = match reexported.get(first) {
                Some(full) if rest.is_empty() => full.clone(),
                Some(full) => format!("{full}::{rest}"),
                None => path.clone(),
            };
            match layer_of(layers, &path) {
                Some((theirs, m)) if theirs >= mine && m != me => bad.push((
                    me.clone(),
                    m.clone(),
                    format!(
                        "{krate}: `{me}` (layer {mine}) imports `{path}` (`{m}`, layer {theirs})"
                    ),
                )),
                None => bad.push((
                    me.clone(),
                    path.clone(),
                    format!("{krate}: `{me}` imports `{path}`, in no layer"),
                )),
                _ => {}
            }
        }
    }
    bad
}

#[test]
fn modules_import_only_layers_below_their_own() {
    let bad: Vec<String> = LAYERS
        .iter()
        .flat_map(|(krate, layers)| layer_violations(krate, layers))
        .map(|(.., line)| line)
        .collect();
    assert!(
        bad.is_empty(),
        "layer edges broken:\n{}",
        bad.iter()
            .map(|s| s.as_str())
            .collect::<Vec<_>>()
            .join("\n")
    );
}

/// The check sees an upward import, a sideways one inside a group, and
/// one through `super::`; a comment or a test module is not an import.
#[test]
fn layer_check_finds_upward_and_sideways_imports() {
    let layers: &[&[&str]] = &[&["a::x", "a::y"], &["a"], &[""]];
    let text = "use crate::{a::y::Thing, frame};\nuse super::x;\n// crate::a::z\n#[cfg(test)]\nmod tests {\n    use crate::a;\n}\n";
    let got = imported_paths(text, "a::x");
    assert_eq!(got, ["a::y::Thing", "frame", "a::x"]);
    let after = "#[cfg(test)]\nmod tests {\n}\nuse crate::a::y;\n";
    assert_eq!(imported_paths(after, "a::x"), ["a::y"]);
    let root = "mod a;\npub use a::x::{One, Two as Three};\nuse a::y::{self, Four};\nfn f() { a::z::g() }\n";
    assert_eq!(
        imported_paths(root, ""),
        ["a::y::self", "a::y::Four", "a::z::g"]
    );
    let map = reexports(root);
    assert_eq!(map["Three"], "a::x::Two");
    assert_eq!(map["One"], "a::x::One");
    assert_eq!(layer_of(layers, "a::y::Thing"), Some((0, "a::y".into())));
    assert_eq!(layer_of(layers, "frame"), Some((2, String::new())));
    assert_eq!(layer_of(layers, "a::q"), Some((1, "a".into())));
}
