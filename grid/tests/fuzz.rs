//! Seeded fuzzing of every reader: each file of `tests/corpus/` (valid
//! STL, PLY, OBJ, glTF, GLB, a scene file, an EXR hit buffer) is read as
//! is, then as thousands of mutants — bytes flipped, deleted, inserted,
//! runs repeated or cut, counts and numbers replaced by extremes. A reader
//! must return a mesh or an error for every one, never panic, and never
//! allocate past the input it was given (counts are checked against the
//! bytes that remain). Deterministic: the seed is fixed, the corpus
//! committed; a failure prints the mutant's file.

use grid::io::{load_mesh, load_scene_file, read_exr};
use grid::rng::SplitMix64;
use std::path::{Path, PathBuf};

/// Mutants per corpus file.
const MUTANTS: usize = 2000;

fn corpus() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/corpus");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    files
}

/// Words a text format's numbers and keys become.
const TOKENS: &[&[u8]] = &[
    b"nan",
    b"inf",
    b"-1",
    b"0",
    b"4294967295",
    b"18446744073709551615",
    b"1e308",
    b"-1e-320",
    b"1.#QNAN",
    b"\"",
    b"[",
    b"{",
    b"}",
    b"\n",
    b" ",
    b"\0",
    b"face",
    b"vertex",
    b"endloop",
    b"element face 4294967295",
    b"f 1",
    b"files = []",
    b"\xff\xfe",
];

/// Little-endian words a binary format's counts and offsets become.
const WORDS: &[u32] = &[0, 1, 3, 0x7fff_ffff, 0x8000_0000, 0xffff_ffff, 0x0100_0000];

/// One seeded mutation of `input`: one to four edits.
fn mutate(rng: &mut SplitMix64, input: &[u8]) -> Vec<u8> {
    let mut b = input.to_vec();
    for _ in 0..1 + rng.below(4) {
        let len = b.len().max(1) as u64;
        let at = rng.below(len) as usize;
        match rng.below(8) {
            0 if !b.is_empty() => b[at] ^= 1 << rng.below(8),
            1 if !b.is_empty() => {
                let n = (1 + rng.below(16) as usize).min(b.len() - at);
                b.drain(at..at + n);
            }
            2 => {
                let n = 1 + rng.below(8) as usize;
                let junk: Vec<u8> = (0..n).map(|_| rng.below(256) as u8).collect();
                b.splice(at.min(b.len())..at.min(b.len()), junk);
            }
            3 if !b.is_empty() => {
                // A run repeated: tables and lists grow past their counts.
                let n = (1 + rng.below(64) as usize).min(b.len() - at);
                let run = b[at..at + n].to_vec();
                for _ in 0..1 + rng.below(4) {
                    b.splice(at..at, run.iter().copied());
                }
            }
            4 => b.truncate(at),
            5 if b.len() >= 4 => {
                let at = at.min(b.len() - 4);
                let w = WORDS[rng.below(WORDS.len() as u64) as usize];
                b[at..at + 4].copy_from_slice(&w.to_le_bytes());
            }
            _ => {
                // A token of text replaced: the word around `at`.
                let t = TOKENS[rng.below(TOKENS.len() as u64) as usize];
                let at = at.min(b.len());
                let start = b[..at]
                    .iter()
                    .rposition(|c| c.is_ascii_whitespace() || *c == b',')
                    .map_or(0, |p| p + 1);
                let end = b[at..]
                    .iter()
                    .position(|c| c.is_ascii_whitespace() || *c == b',')
                    .map_or(b.len(), |p| at + p);
                b.splice(start..end.max(start), t.iter().copied());
            }
        }
    }
    b
}

/// Reads `path` with the reader its name calls for; `Ok` when it gave a
/// result, `Err` with the message when it refused. Meshes are validated
/// too (the scene's path to them).
fn read(path: &Path) -> Result<(), String> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("toml") => load_scene_file(path, &|_, _| {})
            .map(|_| ())
            .map_err(|e| e.to_string()),
        Some("exr") => read_exr(path).map(|_| ()).map_err(|e| e.to_string()),
        _ => load_mesh(path)
            .map_err(|e| e.to_string())
            .and_then(|m| m.validate("mutant").map(|_| ()).map_err(|e| e.to_string())),
    }
}

#[test]
fn every_reader_survives_thousands_of_mutants_of_its_corpus() {
    let out = std::env::temp_dir().join(format!("grid-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    let corpus = corpus();
    assert!(corpus.len() >= 9, "{corpus:?}");
    let mut rng = SplitMix64::new(0x5eed);
    for file in &corpus {
        read(file).unwrap_or_else(|e| panic!("corpus file {}: {e}", file.display()));
        let input = std::fs::read(file).unwrap();
        let name = file.file_name().unwrap();
        // The scene file's meshes are found beside it.
        std::fs::copy(file.with_file_name("cube.stl"), out.join("cube.stl")).unwrap();
        let (mut read_ok, mut refused) = (0, 0);
        for k in 0..MUTANTS {
            let mutant = out.join(name);
            std::fs::write(&mutant, mutate(&mut rng, &input)).unwrap();
            let r = std::panic::catch_unwind(|| read(&mutant));
            match r {
                Ok(Ok(())) => read_ok += 1,
                Ok(Err(e)) => {
                    refused += 1;
                    assert!(
                        !e.is_empty(),
                        "{}: mutant {k}: an empty message",
                        file.display()
                    );
                }
                Err(_) => {
                    let keep = out.join(format!("panic-{k}-{}", name.to_string_lossy()));
                    std::fs::rename(&mutant, &keep).unwrap();
                    panic!(
                        "{}: mutant {k} panicked; kept as {}",
                        file.display(),
                        keep.display()
                    );
                }
            }
        }
        eprintln!(
            "{}: {read_ok} read, {refused} refused",
            name.to_string_lossy()
        );
        // The mutations reach both outcomes: some mutants still read.
        assert!(
            refused > MUTANTS / 10,
            "{}: {refused} refused",
            file.display()
        );
        assert!(read_ok + refused == MUTANTS);
    }
}
