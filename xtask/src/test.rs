//! `cargo xtask test`: the whole test suite with its own set-up. The
//! Vulkan tests run on Mesa's CPU driver with the validation layer and the
//! viewer's tests under Xvfb; the system packages they need are installed
//! first where this process may (root with apt-get), otherwise the one
//! command to run is printed and nothing else happens. Then `cargo test
//! --workspace` runs with the remaining arguments.

use anyhow::{bail, Context, Result};
use std::process::Command;

/// The Debian packages the suite needs beyond Rust, and what for.
pub const PACKAGES: &[(&str, &str)] = &[
    ("libvulkan1", "the Vulkan loader (cast-vulkan's tests)"),
    ("mesa-vulkan-drivers", "lavapipe, Mesa's CPU Vulkan driver"),
    ("vulkan-validationlayers", "the Khronos validation layer"),
    ("xvfb", "a virtual X server for the viewer's tests"),
    ("xdotool", "mouse and keys for the viewer's tests"),
    ("libx11-6", "X11, loaded by the viewer at run time"),
    ("libx11-xcb1", "X11, loaded by the viewer at run time"),
    ("libxcursor1", "X11, loaded by the viewer at run time"),
    ("libxrandr2", "X11, loaded by the viewer at run time"),
    ("libxi6", "X11, loaded by the viewer at run time"),
    (
        "libxkbcommon-x11-0",
        "X11 keyboards, loaded by the viewer at run time",
    ),
    (
        "glslang-tools",
        "glslangValidator, for cl-embed's test of its #line mapping",
    ),
];

/// Runs the command.
pub fn run(args: &[String]) -> Result<()> {
    let (install, rest) = match args.first().map(String::as_str) {
        Some("--no-install") => (false, &args[1..]),
        _ => (true, args),
    };
    let missing = missing_packages();
    if !missing.is_empty() {
        let list = missing.join(" ");
        let may_install = install && is_root() && has("apt-get");
        if !may_install {
            eprintln!("the test suite needs these Debian packages:");
            for p in PACKAGES.iter().filter(|p| missing.contains(&p.0)) {
                eprintln!("  {:<24} {}", p.0, p.1);
            }
            eprintln!(
                "install them with:\n  sudo apt-get install -y --no-install-recommends {list}"
            );
            bail!("missing system packages");
        }
        eprintln!("[test] installing {list}");
        let update = Command::new("apt-get").args(["update", "-qq"]).status()?;
        if !update.success() {
            bail!("apt-get update failed");
        }
        let status = Command::new("apt-get")
            .args(["install", "-y", "-qq", "--no-install-recommends"])
            .args(&missing)
            .env("DEBIAN_FRONTEND", "noninteractive")
            .status()
            .context("running apt-get")?;
        if !status.success() {
            bail!("apt-get install {list} failed");
        }
    }
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let status = Command::new(cargo)
        .args(["test", "--workspace"])
        .args(rest)
        .status()
        .context("running cargo test")?;
    if !status.success() {
        bail!("cargo test failed");
    }
    Ok(())
}

/// The packages of [`PACKAGES`] dpkg does not list as installed; none where
/// the machine has no dpkg (not Debian: the tests say what they lack).
fn missing_packages() -> Vec<&'static str> {
    if !has("dpkg-query") {
        eprintln!("[test] no dpkg here: install the Vulkan loader, lavapipe, the validation layer, Xvfb and xdotool by hand");
        return Vec::new();
    }
    PACKAGES
        .iter()
        .map(|p| p.0)
        .filter(|p| {
            let out = Command::new("dpkg-query")
                .args(["-W", "-f=${Status}", p])
                .output();
            !out.is_ok_and(|o| String::from_utf8_lossy(&o.stdout).contains("install ok installed"))
        })
        .collect()
}

fn has(program: &str) -> bool {
    Command::new(program)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| o.stdout.trim_ascii() == b"0")
}
