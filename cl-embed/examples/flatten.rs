//! Flattens a shader file and prints the result.
//!
//! ```text
//! cargo run -p cl-embed --example flatten -- shaders/main.comp shaders/include
//! ```

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(root) = args.first() else {
        return Err("usage: flatten ROOT [INCLUDE_DIR]...".into());
    };
    let mut f = cl_embed::Flattener::new();
    for dir in &args[1..] {
        f = f.include_dir(dir);
    }
    let out = f.flatten(std::path::Path::new(root))?;
    print!("{}", out.text);
    for file in out.files {
        // What a build script would pass to cargo:rerun-if-changed.
        eprintln!("cargo:rerun-if-changed={}", file.display());
    }
    Ok(())
}
