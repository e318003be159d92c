//! `cargo xtask embed ROOT [-I DIR]… [-o OUT] [--rust NAME]`: flattens a
//! shader source with `cl-embed`.

use crate::args::{Args, Arity};
use anyhow::{bail, Context, Result};
use std::path::Path;

const FLAGS: &[(&str, Arity)] = &[
    ("include", Arity::Repeated),
    ("output", Arity::One),
    ("rust", Arity::One),
    ("base", Arity::One),
];

/// `-I DIR`, `-IDIR` and `-o OUT` as long options.
fn expand_short(argv: &[String]) -> Vec<String> {
    let mut out = Vec::new();
    for a in argv {
        match a.as_str() {
            "-I" => out.push("--include".into()),
            "-o" => out.push("--output".into()),
            s if s.starts_with("-I") => out.push(format!("--include={}", &s[2..])),
            s => out.push(s.to_string()),
        }
    }
    out
}

/// Runs `embed`.
pub fn run(argv: &[String]) -> Result<()> {
    let a = Args::parse(&expand_short(argv), FLAGS)?;
    let [root] = a.positional.as_slice() else {
        bail!("usage: cargo xtask embed ROOT [-I DIR]... [-o OUT] [--rust NAME]");
    };
    let root = Path::new(root);
    let mut f = cl_embed::Flattener::new();
    for d in a.all("include") {
        if !Path::new(&d).is_dir() {
            bail!("-I {d}: no such folder");
        }
        f = f.include_dir(d);
    }
    if let Some(b) = a.get("base") {
        f = f.base(b);
    }
    let flat = f.flatten(root)?;
    let text = match a.get("rust") {
        Some(name) => cl_embed::rust_source(name, root, &flat.text).map_err(anyhow::Error::msg)?,
        None => flat.text,
    };
    if let Some(out) = a.get("output") {
        // Overwriting a file the text was made of would lose it.
        let canon = |p: &Path| std::fs::canonicalize(p).ok();
        if let Some(o) = canon(Path::new(out)) {
            if flat.files.iter().any(|f| canon(f).as_ref() == Some(&o)) {
                bail!("-o {out}: that file is one of the inputs; write elsewhere");
            }
        }
    }
    match a.get("output") {
        Some(out) => grid::io::write_file(Path::new(out), text.as_bytes())
            .with_context(|| format!("writing {out}"))?,
        None => print!("{text}"),
    }
    for file in &flat.files {
        eprintln!("read {}", file.display());
    }
    Ok(())
}
