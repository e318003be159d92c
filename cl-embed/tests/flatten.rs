//! Golden tests (input tree → expected flattened text), the error cases,
//! and an end-to-end test through glslang.
//!
//! Golden cases live in `tests/golden/<case>/`: `main.glsl` is the root,
//! `include/` (if present) an include directory, `expected.glsl` the
//! output. `UPDATE_GOLDEN=1 cargo test -p cl-embed` rewrites the expected
//! files (review the diff before committing).

use cl_embed::{rust_source, EmbedError, Flattener};
use std::path::{Path, PathBuf};
use std::process::Command;

fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

fn flatten_case(dir: &Path) -> cl_embed::Flattened {
    let mut f = Flattener::new();
    if dir.join("include").is_dir() {
        f = f.include_dir(dir.join("include"));
    }
    f.flatten(&dir.join("main.glsl")).unwrap()
}

#[test]
fn golden_cases() {
    let mut cases: Vec<PathBuf> = std::fs::read_dir(golden_dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .collect();
    cases.sort();
    assert!(cases.len() >= 7);
    for dir in cases {
        let out = flatten_case(&dir);
        let expected = dir.join("expected.glsl");
        if std::env::var_os("UPDATE_GOLDEN").is_some() {
            std::fs::write(&expected, &out.text).unwrap();
        }
        let want = std::fs::read_to_string(&expected)
            .unwrap_or_else(|_| panic!("{} missing: run with UPDATE_GOLDEN=1", expected.display()));
        assert_eq!(out.text, want, "golden case {}", dir.display());
        assert!(!out.text.contains('\r'), "CRLF leaked: {}", dir.display());
    }
}

#[test]
fn files_read_are_listed_once_root_first() {
    let dir = golden_dir().join("repeated");
    let out = flatten_case(&dir);
    let names: Vec<String> = out
        .files
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        ["main.glsl", "once.glsl", "guard.glsl", "plain.glsl"]
    );
    // The pragma-once and guarded files appear once, the plain file twice.
    assert_eq!(out.text.matches("const float ONCE").count(), 1);
    assert_eq!(out.text.matches("const float GUARDED").count(), 1);
    assert_eq!(out.text.matches("ITEM(__LINE__)").count(), 2);
}

#[test]
fn once_files_inside_conditionals_reach_every_branch() {
    let out = flatten_case(&golden_dir().join("ifdef"));
    // Emitted in both branches (guarded), then skipped at top level? No:
    // the top-level include comes after conditional ones, so it is emitted
    // (guarded) again; the guard keeps one definition per compilation.
    assert_eq!(out.text.matches("const int ONCE").count(), 3);
    assert!(out.text.contains("#ifndef CL_EMBED_ONCE_"));
}

fn tree(name: &str, files: &[(&str, &[u8])]) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cl-embed-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    for (f, body) in files {
        let p = d.join(f);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, body).unwrap();
    }
    d
}

#[test]
fn missing_file_names_the_including_file_and_line() {
    let d = tree(
        "missing",
        &[("main.glsl", b"#version 450\n\n#include \"nope.glsl\"\n")],
    );
    let e = Flattener::new()
        .include_dir(d.join("inc"))
        .flatten(&d.join("main.glsl"))
        .unwrap_err();
    match &e {
        EmbedError::Missing { at, name, searched } => {
            assert_eq!(at.line, 3);
            assert!(at.file.ends_with("main.glsl"));
            assert_eq!(name, "nope.glsl");
            assert_eq!(searched.len(), 2);
        }
        other => panic!("{other:?}"),
    }
    assert!(e.to_string().contains("main.glsl:3"), "{e}");
}

#[test]
fn include_cycle_reports_the_chain() {
    let d = tree(
        "cycle",
        &[
            ("main.glsl", b"#version 450\n#include \"a.glsl\"\n"),
            ("a.glsl", b"// a\n#include \"b.glsl\"\n"),
            ("b.glsl", b"\n\n#include \"a.glsl\"\n"),
        ],
    );
    let e = Flattener::new().flatten(&d.join("main.glsl")).unwrap_err();
    match &e {
        EmbedError::Cycle { chain, file } => {
            let lines: Vec<usize> = chain.iter().map(|a| a.line).collect();
            assert_eq!(lines, [2, 3], "{e}");
            assert!(file.ends_with("a.glsl"));
        }
        other => panic!("{other:?}"),
    }
    let m = e.to_string();
    assert!(m.contains("a.glsl:2") && m.contains("b.glsl:3"), "{m}");
}

#[test]
fn malformed_directives_and_non_utf8_are_errors() {
    for (body, line, needle) in [
        (
            &b"#version 450\n#include nope.glsl\n"[..],
            2,
            "expected #include",
        ),
        (b"#version 450\n#include \"x.glsl\n", 2, "unterminated"),
        (b"#version 450\n#include \"\"\n", 2, "empty include"),
        (
            b"#version 450\n#include \"x.glsl\" junk\n",
            2,
            "unexpected text",
        ),
        (b"#version 450\n#endif\n", 2, "#endif without #if"),
        (b"#version 450\n#ifdef A\nfloat x;\n", 3, "not closed"),
    ] {
        let d = tree("malformed", &[("main.glsl", body), ("x.glsl", b"\n")]);
        let e = Flattener::new().flatten(&d.join("main.glsl")).unwrap_err();
        match &e {
            EmbedError::Malformed { at, message, .. } => {
                assert_eq!(at.line, line, "{e}");
                assert!(message.contains(needle), "{e}");
            }
            other => panic!("{other:?}"),
        }
    }
    let d = tree(
        "utf8",
        &[
            ("main.glsl", b"#version 450\n#include \"bad.glsl\"\n"),
            ("bad.glsl", b"ok\n\xff\xfe\n"),
        ],
    );
    let e = Flattener::new().flatten(&d.join("main.glsl")).unwrap_err();
    match &e {
        EmbedError::NotUtf8 {
            byte,
            included_from,
            ..
        } => {
            assert_eq!(*byte, 3);
            assert_eq!(included_from.as_ref().unwrap().line, 2);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn rust_source_is_a_const_with_a_safe_raw_string() {
    let s = rust_source("SHADER", Path::new("x.comp"), "a \"# b \"## c").unwrap();
    assert!(s.starts_with("// @generated"));
    assert!(s.contains("pub const SHADER: &str = r###\""));
    assert!(rust_source("1BAD", Path::new("x"), "").is_err());
}

#[test]
fn rust_source_refuses_keywords_and_keeps_a_strange_path_on_one_line() {
    for name in ["fn", "type", "self", "_"] {
        assert!(rust_source(name, Path::new("x"), "").is_err(), "{name}");
    }
    let s = rust_source("OK", Path::new("a\nb.comp"), "x").unwrap();
    assert!(s.contains("embed a?b.comp`"), "{s}");
    assert_eq!(s.lines().filter(|l| l.starts_with("pub const")).count(), 1);
}

/// A chain of includes far deeper than the limit (it overflowed the stack)
/// is an error naming the line one level too deep.
#[test]
fn an_include_chain_ten_thousand_deep_is_an_error_not_a_stack_overflow() {
    let files: Vec<(String, Vec<u8>)> = (0..10_000)
        .map(|i| {
            (
                format!("f{i}.glsl"),
                format!("#include \"f{}.glsl\"\n", i + 1).into_bytes(),
            )
        })
        .chain([("f10000.glsl".to_string(), b"x\n".to_vec())])
        .collect();
    let refs: Vec<(&str, &[u8])> = files.iter().map(|(n, b)| (n.as_str(), &b[..])).collect();
    let d = tree("deep", &refs);
    match Flattener::new().flatten(&d.join("f0.glsl")) {
        Err(EmbedError::TooDeep { at }) => {
            let want = format!("f{}.glsl", cl_embed::MAX_INCLUDE_DEPTH - 1);
            assert!(at.file.ends_with(&want) && at.line == 1, "{at}");
        }
        other => panic!("{other:?}"),
    }
    // At the limit it still flattens.
    let ok = cl_embed::MAX_INCLUDE_DEPTH - 1;
    std::fs::write(d.join(format!("f{ok}.glsl")), "y\n").unwrap();
    let flat = Flattener::new().flatten(&d.join("f0.glsl")).unwrap();
    assert!(flat.text.contains("\ny\n"));
}

/// Each file includes the next twice: 2^40 copies. It stops at the
/// output limit instead of running for ever.
#[test]
fn an_include_diamond_is_stopped_at_the_output_limit() {
    let files: Vec<(String, Vec<u8>)> = (0..40)
        .map(|i| {
            let inc = format!("#include \"d{}.glsl\"\n", i + 1);
            (format!("d{i}.glsl"), format!("{inc}{inc}").into_bytes())
        })
        .chain([("d40.glsl".to_string(), b"z\n".to_vec())])
        .collect();
    let refs: Vec<(&str, &[u8])> = files.iter().map(|(n, b)| (n.as_str(), &b[..])).collect();
    let d = tree("diamond", &refs);
    let e = Flattener::new().flatten(&d.join("d0.glsl")).unwrap_err();
    assert!(matches!(e, EmbedError::TooLong { .. }), "{e:?}");
    assert!(e.to_string().contains("lines"), "{e}");
}

/// A planted error in an included file, compiled by glslang from the
/// flattened text, is reported at the original file and line.
#[test]
fn glslang_reports_errors_at_the_original_file_and_line() {
    let d = tree(
        "glslang",
        &[
            (
                "main.comp",
                b"#version 450\n// the root\n#include \"inc/helpers.glsl\"\nlayout(local_size_x = 8) in;\nvoid main() { float y = helper(1.0); }\n",
            ),
            ("inc/helpers.glsl", b"#pragma once\n#include \"consts.glsl\"\nfloat helper(float x) {\n    return x * SCALE + planted_error;\n}\n"),
            ("inc/consts.glsl", b"#ifndef CONSTS\n#define CONSTS\nconst float SCALE = 2.0;\n#endif\n"),
        ],
    );
    let out = Flattener::new().flatten(&d.join("main.comp")).unwrap();
    let flat = d.join("flat.comp");
    std::fs::write(&flat, &out.text).unwrap();
    let run = Command::new("glslangValidator")
        .arg("-V")
        .arg(&flat)
        .arg("-o")
        .arg(d.join("out.spv"))
        .output();
    // The command-line tool's own `#line` handling is what this test
    // checks; without it (a machine with Rust alone) it says so and
    // passes, except under CI, which installs it.
    let run = match run {
        Ok(run) => run,
        Err(e) if std::env::var_os("CI").is_none() => {
            eprintln!(
                "skipped: glslangValidator not found ({e}); Debian: apt-get install glslang-tools"
            );
            return;
        }
        Err(e) => panic!("glslangValidator not found under CI ({e}): install glslang-tools"),
    };
    let log =
        String::from_utf8_lossy(&run.stdout).to_string() + &String::from_utf8_lossy(&run.stderr);
    assert!(
        !run.status.success(),
        "the planted error must fail compilation:\n{log}"
    );
    assert!(
        log.contains("inc/helpers.glsl:4"),
        "error not at the original line:\n{log}\n--- flattened ---\n{}",
        out.text
    );
    // Without the error the flattened text compiles.
    std::fs::write(d.join("inc/helpers.glsl"), b"#pragma once\n#include \"consts.glsl\"\nfloat helper(float x) {\n    return x * SCALE;\n}\n").unwrap();
    let out = Flattener::new().flatten(&d.join("main.comp")).unwrap();
    std::fs::write(&flat, &out.text).unwrap();
    let run = Command::new("glslangValidator")
        .arg("-V")
        .arg(&flat)
        .arg("-o")
        .arg(d.join("out.spv"))
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stdout)
    );
}
