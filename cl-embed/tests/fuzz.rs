//! Seeded fuzzing of the flattener: the golden trees (`tests/golden/`, the
//! corpus) with their files mutated — directives broken, includes added,
//! repeated or pointed back at their own file, guards and conditionals cut,
//! bytes that are not UTF-8. Every mutant flattens or gives an error; none
//! panics, hangs or grows without bound. The generator is a few lines of
//! SplitMix64 here: this crate depends on nothing, not even in its tests.

use cl_embed::Flattener;
use std::path::{Path, PathBuf};

/// Mutants per golden case.
const MUTANTS: usize = 300;

struct Rng(u64);

impl Rng {
    fn below(&mut self, n: usize) -> usize {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        (((z ^ (z >> 31)) as u128 * n as u128) >> 64) as usize
    }
}

/// Lines a mutant may gain.
const LINES: &[&str] = &[
    "#include \"main.glsl\"",
    "#include <include/none.glsl>",
    "#include \"",
    "#include",
    "#if 1",
    "#ifdef X",
    "#else",
    "#endif",
    "#pragma once",
    "#version 460",
    "#extension GL_EXT_x : enable",
    "#define G",
    "/*",
    "*/",
    "#line 7 \"x\"",
    "\u{feff}#include \"a.glsl\"",
];

fn files_of(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(files_of(&p));
        } else if p.file_name().is_some_and(|n| n != "expected.glsl") {
            out.push(p);
        }
    }
    out.sort();
    out
}

fn mutate(rng: &mut Rng, text: &[u8], names: &[String]) -> Vec<u8> {
    let mut lines: Vec<Vec<u8>> = text.split(|&b| b == b'\n').map(<[u8]>::to_vec).collect();
    for _ in 0..1 + rng.below(4) {
        if lines.is_empty() {
            lines.push(Vec::new());
        }
        let at = rng.below(lines.len() + 1);
        match rng.below(6) {
            0 => lines.insert(at, LINES[rng.below(LINES.len())].as_bytes().to_vec()),
            1 if !names.is_empty() => {
                // An include of a file of the tree (a cycle or a repeat).
                let n = &names[rng.below(names.len())];
                lines.insert(at, format!("#include \"{n}\"").into_bytes());
            }
            2 if at < lines.len() => {
                lines.remove(at);
            }
            3 if at < lines.len() => {
                let l = lines[at].clone();
                let cut = rng.below(l.len() + 1);
                lines[at] = l[..cut].to_vec();
            }
            4 if at < lines.len() => lines[at].push([0xff, 0xc3, b'\r', b'\t'][rng.below(4)]),
            _ => {
                let l = lines[rng.below(lines.len())].clone();
                lines.insert(at, l);
            }
        }
    }
    lines.join(&b'\n')
}

#[test]
fn mutated_include_trees_flatten_or_give_an_error() {
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden");
    let out = std::env::temp_dir().join(format!("cl-embed-fuzz-{}", std::process::id()));
    let mut rng = Rng(0x5eed);
    let (mut flattened, mut refused) = (0, 0);
    let mut cases: Vec<PathBuf> = std::fs::read_dir(&golden)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    cases.sort();
    for case in cases {
        let files = files_of(&case);
        let rel: Vec<String> = files
            .iter()
            .map(|f| {
                f.strip_prefix(&case)
                    .unwrap()
                    .to_string_lossy()
                    .into_owned()
            })
            .collect();
        let names: Vec<String> = files
            .iter()
            .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        for k in 0..MUTANTS {
            let dir = out.join(format!(
                "{}-{k}",
                case.file_name().unwrap().to_string_lossy()
            ));
            let _ = std::fs::remove_dir_all(&dir);
            for (f, r) in files.iter().zip(&rel) {
                let text = std::fs::read(f).unwrap();
                let body = if rng.below(2) == 0 {
                    mutate(&mut rng, &text, &names)
                } else {
                    text
                };
                let p = dir.join(r);
                std::fs::create_dir_all(p.parent().unwrap()).unwrap();
                std::fs::write(p, body).unwrap();
            }
            let mut fl = Flattener::new();
            if dir.join("include").is_dir() {
                fl = fl.include_dir(dir.join("include"));
            }
            let r = std::panic::catch_unwind(|| fl.flatten(&dir.join("main.glsl")));
            match r {
                Ok(Ok(f)) => {
                    flattened += 1;
                    assert!(f.text.lines().count() <= cl_embed::MAX_OUTPUT_LINES + 64);
                    let _ = std::fs::remove_dir_all(&dir);
                }
                Ok(Err(e)) => {
                    refused += 1;
                    assert!(!e.to_string().is_empty());
                    let _ = std::fs::remove_dir_all(&dir);
                }
                Err(_) => panic!("mutant kept in {} panicked", dir.display()),
            }
        }
    }
    assert!(
        flattened > 100 && refused > 100,
        "{flattened} flattened, {refused} refused"
    );
}
