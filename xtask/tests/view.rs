//! `cargo xtask view` end to end: the viewer starts under Xvfb (lavapipe in
//! CI, the validation layer on), renders, answers console commands, and its
//! screenshot is what `cargo xtask render` writes for the same view.
//!
//! Needs `Xvfb` (Debian: xvfb); `.ci/run` installs it. Without it these
//! tests fail and say so.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("xtask-view-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Whether an X lock file names a process that no longer runs (Xvfb
/// takes such a display over).
fn stale_lock(lock: &Path) -> bool {
    std::fs::read_to_string(lock)
        .ok()
        .and_then(|s| s.trim().parse::<u32>().ok())
        .is_some_and(|pid| !Path::new(&format!("/proc/{pid}")).exists())
}

#[test]
fn a_lock_file_of_a_dead_x_server_is_stale_and_a_live_ones_is_not() {
    let d = tmp("locks");
    let mut dead = Command::new("true").spawn().unwrap();
    dead.wait().unwrap();
    let (a, b) = (d.join("dead-lock"), d.join("live-lock"));
    std::fs::write(&a, format!("{:>10}\n", dead.id())).unwrap();
    std::fs::write(&b, format!("{:>10}\n", std::process::id())).unwrap();
    assert!(stale_lock(&a));
    assert!(!stale_lock(&b));
}

/// A private X server, stopped on drop.
struct Xvfb {
    child: Child,
    display: String,
}

impl Xvfb {
    fn start(seed: u32) -> Self {
        for k in 0..20 {
            let n = 100 + (std::process::id() + seed * 7 + k) % 400;
            let display = format!(":{n}");
            let lock = format!("/tmp/.X{n}-lock");
            let sock = format!("/tmp/.X11-unix/X{n}");
            if Path::new(&lock).exists() {
                if !stale_lock(Path::new(&lock)) {
                    continue;
                }
                // A dead server's files: its socket would pass for ours.
                let _ = std::fs::remove_file(&lock);
                let _ = std::fs::remove_file(&sock);
            }
            let child = Command::new("Xvfb")
                .args([
                    display.as_str(),
                    "-screen",
                    "0",
                    "640x480x24",
                    "-nolisten",
                    "tcp",
                ])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn();
            let mut child = match child {
                Ok(c) => c,
                Err(e) => {
                    panic!("cannot start Xvfb ({e}): install xvfb (Debian) to test the viewer")
                }
            };
            // Up when its socket exists.
            let t = Instant::now();
            while t.elapsed() < Duration::from_secs(10) {
                if Path::new(&sock).exists() {
                    return Self { child, display };
                }
                if let Ok(Some(_)) = child.try_wait() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            let _ = child.kill();
        }
        panic!("no free X display for Xvfb");
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        // SIGTERM first: a killed Xvfb leaves its lock file behind, and
        // enough of those left no display free (regression).
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        let t = Instant::now();
        while t.elapsed() < Duration::from_secs(2) {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A running viewer with its console.
struct Viewer {
    child: Child,
    lines: mpsc::Receiver<String>,
    stdin: std::process::ChildStdin,
    _x: Xvfb,
}

impl Viewer {
    fn start(seed: u32, args: &[&str]) -> Self {
        Self::start_env(seed, args, &[])
    }

    fn start_env(seed: u32, args: &[&str], env: &[(&str, &str)]) -> Self {
        let x = Xvfb::start(seed);
        let mut child = Command::new(env!("CARGO_BIN_EXE_xtask"))
            .arg("view")
            .args(args)
            .args(["--validation", "--threads", "2"])
            .envs(env.iter().copied())
            .env("DISPLAY", &x.display)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let (tx, rx) = mpsc::channel();
        for out in [
            Box::new(child.stdout.take().unwrap()) as Box<dyn std::io::Read + Send>,
            Box::new(child.stderr.take().unwrap()),
        ] {
            let tx = tx.clone();
            std::thread::spawn(move || {
                for l in BufReader::new(out).lines().map_while(Result::ok) {
                    if tx.send(l).is_err() {
                        break;
                    }
                }
            });
        }
        let stdin = child.stdin.take().unwrap();
        Self {
            child,
            lines: rx,
            stdin,
            _x: x,
        }
    }

    fn send(&mut self, line: &str) {
        writeln!(self.stdin, "{line}").unwrap();
        self.stdin.flush().unwrap();
    }

    /// The first output line containing `needle` (within two minutes).
    fn wait_for(&self, needle: &str) -> String {
        let end = Instant::now() + Duration::from_secs(120);
        let mut seen = Vec::new();
        while let Some(left) = end.checked_duration_since(Instant::now()) {
            match self.lines.recv_timeout(left) {
                Ok(l) if l.contains(needle) => return l,
                Ok(l) => seen.push(l),
                Err(_) => break,
            }
        }
        panic!(
            "no line with `{needle}`; the viewer said:\n{}",
            seen.join("\n")
        );
    }

    /// Runs xdotool on this viewer's X server (mouse, keys, window size).
    fn xdotool(&self, args: &[&str]) -> String {
        let out = Command::new("xdotool")
            .args(args)
            .env("DISPLAY", &self._x.display)
            .output()
            .unwrap_or_else(|e| panic!("cannot run xdotool ({e}): install xdotool (Debian)"));
        assert!(
            out.status.success(),
            "xdotool {args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).trim().to_string()
    }

    /// The first status line that satisfies `ok` (polled for 20 s).
    fn status_until(&mut self, what: &str, ok: impl Fn(&str) -> bool) -> String {
        let mut last = String::new();
        for _ in 0..400 {
            self.send("status");
            last = self.wait_for("casts");
            if ok(&last) {
                return last;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        panic!("never {what}; last status: {last}");
    }

    /// A screenshot with this stem, waited for.
    fn shoot(&mut self, stem: &Path) {
        self.send(&format!("screenshot {}", stem.display()));
        self.wait_for("screenshot ");
    }

    /// Sends quit and waits for a clean exit.
    fn quit(mut self) {
        self.send("quit");
        let end = Instant::now() + Duration::from_secs(60);
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                let rest: Vec<String> = self.lines.try_iter().collect();
                assert!(s.success(), "the viewer failed: {}", rest.join("\n"));
                return;
            }
            assert!(Instant::now() < end, "the viewer did not quit");
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

/// The first difference between two hit buffers (channel, pixel, values).
fn difference(a: &grid::HitBuffer, b: &grid::HitBuffer) -> Option<String> {
    if (a.width, a.height) != (b.width, b.height) {
        return Some(format!(
            "sizes {}x{} / {}x{}",
            a.width, a.height, b.width, b.height
        ));
    }
    macro_rules! chan {
        ($($c:ident),*) => {$(
            for i in 0..a.$c.len() {
                if a.$c[i].to_bits() != b.$c[i].to_bits() {
                    return Some(format!("{} at pixel {i}: {} / {}", stringify!($c), a.$c[i], b.$c[i]));
                }
            }
        )*};
    }
    chan!(t, z, depth, u, v);
    for i in 0..a.triangle.len() {
        if a.triangle[i] != b.triangle[i] || a.structure[i] != b.structure[i] {
            return Some(format!(
                "triangle/structure at pixel {i}: {}/{} vs {}/{}",
                a.triangle[i], a.structure[i], b.triangle[i], b.structure[i]
            ));
        }
    }
    None
}

/// The hit buffers are bitwise equal (same caster, precision, camera and
/// grid: the viewer's cast is render's).
fn same_hits(a: &Path, b: &Path) {
    let (x, y) = (
        grid::io::read_exr(a).unwrap(),
        grid::io::read_exr(b).unwrap(),
    );
    if let Some(d) = difference(&x, &y) {
        panic!("{} and {} differ: {d}", a.display(), b.display());
    }
}

/// The cast count of a status line.
fn casts_of(s: &str) -> u64 {
    s.rsplit('|')
        .next()
        .unwrap()
        .trim()
        .trim_end_matches(" casts")
        .parse()
        .unwrap()
}

/// The eye of a status line.
fn eye_of(s: &str) -> [f64; 3] {
    let e = s.split("eye ").nth(1).unwrap().split(' ').next().unwrap();
    let v: Vec<f64> = e.split(',').map(|x| x.parse().unwrap()).collect();
    [v[0], v[1], v[2]]
}

fn render(args: &[&str], png: &Path, exr: &Path) {
    let out = Command::new(env!("CARGO_BIN_EXE_xtask"))
        .arg("render")
        .args(args)
        .arg("--png")
        .arg(png)
        .arg("--exr")
        .arg(exr)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `render` of `args` (a CPU caster) writes the PNG `shot` is, byte for
/// byte; returns render's PNG.
fn png_is_renders(shot: &Path, dir: &Path, args: &[&str]) -> PathBuf {
    let (png, exr) = (dir.join("r.png"), dir.join("r.exr"));
    render(args, &png, &exr);
    assert_eq!(
        std::fs::read(shot).unwrap(),
        std::fs::read(&png).unwrap(),
        "{} is not render's {args:?}",
        shot.display()
    );
    png
}

/// The decoded pixels of a PNG (gray or RGB) as RGB.
fn rgb(path: &Path) -> (u32, u32, Vec<u8>) {
    let d = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut r = d.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    let px = &buf[..info.buffer_size()];
    let v = match info.color_type {
        png::ColorType::Grayscale => px.iter().flat_map(|&g| [g, g, g]).collect(),
        png::ColorType::Rgb => px.to_vec(),
        c => panic!("unexpected PNG colour type {c:?}"),
    };
    (info.width, info.height, v)
}

#[test]
fn a_console_screenshot_is_what_render_writes_for_the_same_view() {
    let d = tmp("shot");
    let mut v = Viewer::start(
        1,
        &[
            "menger:2",
            "--size",
            "160x120",
            "--eye",
            "2.5,1.2,2.0",
            "--caster",
            "vk-single",
        ],
    );
    v.send("overlay off");
    v.send("tool off");
    let stem = d.join("a");
    v.shoot(&stem);
    // Another caster and precision, then the same for render.
    v.send("caster vk-cell");
    v.send("precision f64");
    let stem_b = d.join("b");
    v.shoot(&stem_b);
    v.quit();
    let view = ["menger:2", "--size", "160x120", "--eye", "2.5,1.2,2.0"];
    for (stem, extra) in [
        (&stem, &["--caster", "vk-single"][..]),
        (&stem_b, &["--caster", "vk-cell", "--precision", "f64"][..]),
    ] {
        let (png, exr) = (d.join("r.png"), d.join("r.exr"));
        let args: Vec<&str> = view.iter().chain(extra).copied().collect();
        render(&args, &png, &exr);
        let shot = |ext: &str| PathBuf::from(format!("{}{ext}", stem.display()));
        assert_eq!(
            std::fs::read(shot(".png")).unwrap(),
            std::fs::read(&png).unwrap(),
            "{extra:?}: the screenshot PNG is render's"
        );
        same_hits(&shot(".exr"), &exr);
        // The window's image: the device shading of the same cast.
        let (w, h, want) = rgb(&png);
        let (vw, vh, got) = rgb(&shot("-view.png"));
        assert_eq!((vw, vh), (w, h));
        let worst = want
            .iter()
            .zip(&got)
            .map(|(a, b)| a.abs_diff(*b))
            .max()
            .unwrap();
        assert!(
            worst <= 1,
            "{extra:?}: the window differs by {worst} levels"
        );
    }
}

#[test]
fn bad_console_input_is_reported_and_the_viewer_goes_on() {
    let d = tmp("bad");
    let mut v = Viewer::start(2, &["menger:1", "--size", "64x48"]);
    v.send("frobnicate");
    v.wait_for("unknown command `frobnicate`");
    v.send("precision f16");
    v.wait_for("unknown precision `f16` (expected f32, f64 or adaptive)");
    v.send("caster cpu-oracle");
    v.wait_for("the viewer casts with");
    v.send("load no-such-generator:9");
    v.wait_for("error:");
    v.send(&format!("subtract {}", d.join("missing.stl").display()));
    v.wait_for("error:");
    v.send("set device=1");
    v.wait_for("fixed for the window's life");
    v.send("eye 0,0,0");
    v.send("target 0,0,0");
    v.wait_for("camera unchanged");
    v.send("status");
    let s = v.wait_for("casts");
    // No --caster: vk-single on a GPU, cpu-single on a CPU device (faster).
    let want = if s.contains("llvmpipe") {
        "cpu-single f32"
    } else {
        "vk-single f32"
    };
    assert!(s.contains(want), "{s}");
    v.quit();
}

#[test]
fn an_idle_viewer_does_not_cast_and_the_cpu_casters_show_through_it() {
    let d = tmp("idle");
    let mut v = Viewer::start(
        3,
        &["menger:2", "--size", "96x72", "--caster", "cpu-single"],
    );
    let casts = casts_of;
    // Until the first frame is there.
    let mut first = String::new();
    for _ in 0..200 {
        v.send("status");
        first = v.wait_for("casts");
        if casts(&first) > 0 {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(1500));
    v.send("status");
    let again = v.wait_for("casts");
    assert_eq!(casts(&first), casts(&again), "{first} / {again}");
    assert!(casts(&again) >= 1);
    v.send("overlay off");
    v.send("tool off");
    let stem = d.join("cpu");
    v.shoot(&stem);
    // Mouse-like motion, then a screenshot: taken at full resolution once
    // the motion settles.
    v.send("orbit 30 10");
    v.send("zoom 1");
    v.send("pan 5 5");
    let moved = d.join("moved");
    v.shoot(&moved);
    assert_eq!(
        grid::io::read_exr(&d.join("moved.exr")).unwrap().width,
        96,
        "full resolution"
    );
    // A camera change casts again; bench casts N frames and reports.
    v.send("fovy 30");
    v.send("bench 3");
    let b = v.wait_for("bench {");
    let j: serde_json::Value = serde_json::from_str(b.trim_start_matches("bench ")).unwrap();
    assert_eq!(j["frames"], 3, "{j}");
    assert_eq!(j["caster"], "cpu-single");
    for k in ["cast_ms", "present_ms", "window_frame_ms"] {
        assert!(j[k].as_f64().is_some_and(|x| x > 0.0), "{k}: {j}");
    }
    v.send("status");
    let after = v.wait_for("casts");
    assert!(casts(&after) >= casts(&again) + 3, "{after}");
    v.quit();
    let png = png_is_renders(
        &d.join("cpu.png"),
        &d,
        &["menger:2", "--size", "96x72", "--caster", "cpu-single"],
    );
    let (_, _, want) = rgb(&png);
    let (_, _, got) = rgb(&d.join("cpu-view.png"));
    assert!(want.iter().zip(&got).all(|(a, b)| a.abs_diff(*b) <= 1));
}

#[test]
fn the_replay_adds_every_volume_and_ends_with_the_full_scene() {
    let d = tmp("replay");
    let mut v = Viewer::start(4, &["menger:2", "--size", "64x48", "--animate", "4"]);
    let done = v.wait_for("replay done");
    assert!(done.contains("27 volumes"), "{done}");
    v.send("overlay off");
    v.send("tool off");
    let stem = d.join("end");
    v.shoot(&stem);
    // A second replay from the console, one volume per frame.
    v.send("animate 1");
    v.wait_for("replay done");
    // The caster the viewer chose (none given: cpu-single on a CPU
    // device, vk-single on a GPU) is the one render must use: the CPU and
    // device casts differ in the last bits of f32 distances (regression:
    // comparing against vk-single made a lavapipe run differ bitwise).
    v.send("status");
    let status = v.wait_for("casts");
    let head = status.split(" | cast ").next().unwrap();
    let words: Vec<&str> = head.split_whitespace().collect();
    let (caster, precision) = (words[words.len() - 2], words[words.len() - 1]);
    v.quit();
    let (png, exr) = (d.join("r.png"), d.join("r.exr"));
    render(
        &[
            "menger:2",
            "--size",
            "64x48",
            "--caster",
            caster,
            "--precision",
            precision,
        ],
        &png,
        &exr,
    );
    same_hits(&d.join("end.exr"), &exr);
}

/// A box sticking out of `menger:2`'s top face, as `dir/box.stl` (an
/// overlay mesh; the same box subtracted cuts a new volume).
fn box_stl(dir: &Path) -> PathBuf {
    let stl = dir.join("box.stl");
    let m = grid::Mesh::cuboid(
        grid::glam::DVec3::new(-0.4, 0.2, -0.2),
        grid::glam::DVec3::new(0.6, 1.3, 0.6),
    );
    std::fs::write(&stl, grid::io::to_binary_stl(&m)).unwrap();
    stl
}

#[test]
fn an_overlay_mesh_is_drawn_into_the_window_and_not_into_the_cast() {
    let d = tmp("overlay");
    let stl = box_stl(&d);
    let mut v = Viewer::start(
        5,
        &[
            "menger:2",
            "--size",
            "96x72",
            "--caster",
            "vk-single",
            "--overlay",
            stl.to_str().unwrap(),
        ],
    );
    v.send("overlay off");
    let stem = d.join("with");
    v.shoot(&stem);
    v.send("tool off");
    let stem2 = d.join("without");
    let stem3 = d.join("cut");
    v.shoot(&stem2);
    // The same box subtracted from the console: a new volume, a new image.
    v.send(&format!("subtract {}", stl.display()));
    v.wait_for("subtracted");
    v.shoot(&stem3);
    v.send("load menger:1");
    v.wait_for("loaded menger:1");
    v.send("status");
    let s = v.wait_for("casts");
    assert!(s.contains("3/3 volumes"), "{s}");
    v.quit();
    let cut = grid::io::read_exr(&d.join("cut.exr")).unwrap();
    let before = grid::io::read_exr(&d.join("without.exr")).unwrap();
    let changed = (0..cut.len())
        .filter(|&i| cut.triangle[i] != before.triangle[i])
        .count();
    assert!(changed > 50, "the subtraction shows ({changed} pixels)");
    let coloured = |p: &Path| rgb(p).2.chunks_exact(3).filter(|c| c[0] != c[1]).count();
    let with = coloured(&d.join("with-view.png"));
    assert!(with > 200, "the box shows ({with} pixels)");
    assert_eq!(coloured(&d.join("without-view.png")), 0);
    // The cast itself is the same either way.
    assert_eq!(
        std::fs::read(d.join("with.png")).unwrap(),
        std::fs::read(d.join("without.png")).unwrap()
    );
}

#[test]
fn without_vulkan_the_viewer_shows_the_cpu_caster_in_software() {
    let d = tmp("soft");
    // The loader finds no driver.
    let none = [
        ("VK_ICD_FILENAMES", "/nonexistent/icd.json"),
        ("VK_DRIVER_FILES", "/nonexistent/icd.json"),
    ];
    let stl = box_stl(&d);
    let args = [
        "menger:2",
        "--size",
        "96x72",
        "--caster",
        "vk-single",
        "--overlay",
        stl.to_str().unwrap(),
    ];
    let mut v = Viewer::start_env(6, &args, &none);
    v.wait_for("in software");
    v.send("caster vk-cell");
    v.wait_for("the viewer casts with the CPU casters here");
    v.send("overlay off");
    // The overlay mesh drawn by the host, depth-merged with the cast.
    let tool = d.join("tool");
    v.shoot(&tool);
    v.send("tool off");
    let stem = d.join("soft");
    v.shoot(&stem);
    v.send("status");
    let s = v.wait_for("casts");
    assert!(
        s.contains("cpu-single f32") && s.contains("software"),
        "{s}"
    );
    v.quit();
    let png = png_is_renders(
        &d.join("soft.png"),
        &d,
        &["menger:2", "--size", "96x72", "--caster", "cpu-single"],
    );
    // The window shows exactly the cast's shading (host-drawn).
    assert_eq!(rgb(&d.join("soft-view.png")).2, rgb(&png).2);
    // The mesh covers the pixels the device's rasteriser gives it
    // (lavapipe), but for a few along its edges.
    let mut dev = Viewer::start(16, &args);
    dev.send("overlay off");
    let on_device = d.join("device");
    dev.shoot(&on_device);
    dev.quit();
    let mask = |p: &Path| -> Vec<bool> { rgb(p).2.chunks_exact(3).map(|c| c[0] != c[1]).collect() };
    let (soft, device) = (
        mask(&d.join("tool-view.png")),
        mask(&d.join("device-view.png")),
    );
    let both = soft.iter().zip(&device).filter(|(a, b)| **a && **b).count();
    let either = soft.iter().zip(&device).filter(|(a, b)| **a || **b).count();
    assert!(both > 200, "the box shows ({both} pixels)");
    assert!(
        either - both <= either / 20,
        "{both} pixels of {either} in both"
    );
}

#[test]
fn the_mouse_orbits_and_zooms_keys_switch_and_the_window_resizes() {
    let mut v = Viewer::start(7, &["menger:2", "--size", "96x72", "--caster", "vk-single"]);
    let first = v.status_until("a first frame", |s| casts_of(s) > 0);
    let wid = v.xdotool(&["search", "--sync", "--name", "subcast"]);
    let wid = wid.lines().next().unwrap().to_string();
    let r = |e: [f64; 3]| (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
    let e0 = eye_of(&first);
    // A left drag to the right: the eye turns about +y at the same height
    // and distance.
    v.xdotool(&["mousemove", "--window", &wid, "20", "36"]);
    v.xdotool(&["mousedown", "1"]);
    v.xdotool(&["mousemove", "--window", &wid, "70", "36"]);
    v.xdotool(&["mouseup", "1"]);
    let turned = v.status_until("turned by the drag", |s| {
        let e = eye_of(s);
        (e0[0] - e[0]).abs() + (e0[2] - e[2]).abs() > 0.1
    });
    let e1 = eye_of(&turned);
    assert!(
        (e0[1] - e1[1]).abs() < 1e-3 && (r(e0) - r(e1)).abs() < 1e-3,
        "{turned}"
    );
    // The wheel zooms in: the eye comes closer.
    // (XTEST events: winit's XInput2 ignores the synthetic ones that
    // `--window` sends.)
    v.xdotool(&["click", "4"]);
    v.status_until("closer after the wheel", |s| r(eye_of(s)) < r(e1) - 1e-3);
    // P switches precision.
    v.xdotool(&["windowfocus", "--sync", &wid]);
    v.xdotool(&["key", "p"]);
    v.status_until("f64 after P", |s| s.contains("vk-single f64"));
    // A new window size: the next cast has it.
    v.xdotool(&["windowsize", &wid, "120", "90"]);
    v.status_until("120x90 after the resize", |s| s.contains("120x90"));
    v.quit();
}

#[test]
fn a_scene_too_large_for_a_live_upload_is_cast_from_out_of_core_parts() {
    // A binding limit below the 93 KB of reference points (16³ cells):
    // the live upload, one part, cannot fit; the viewer says so once and
    // casts from out-of-core parts (the 32 KB cell array fits each).
    let mut v = Viewer::start(
        8,
        &[
            "menger:2",
            "--size",
            "64x48",
            "--caster",
            "vk-single",
            "--grid",
            "16,16,16",
            "--set",
            "max-binding=60000",
        ],
    );
    let out = v.wait_for("out-of-core parts");
    assert!(out.contains("more than the device binds"), "{out}");
    let s = v.status_until("a frame from the parts", |s| casts_of(s) > 0);
    assert!(s.contains("vk-single f32"), "{s}");
    v.quit();
}

/// `color-by tool` on a machining job: the screenshot's PNG is `render
/// --color-by tool`'s byte for byte, the window shows the same colours
/// within a level; `color-by off` is gray again.
#[test]
fn color_by_in_the_viewer_is_renders_color_by() {
    let d = tmp("color");
    let job = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenes/jobs/bracket.toml");
    let args = [job, "--size", "160x120", "--caster", "vk-single"];
    let mut v = Viewer::start(9, &args);
    v.send("overlay off");
    v.send("tool off");
    v.send("color-by tool");
    let a = d.join("a");
    v.shoot(&a);
    v.send("color-by off");
    let b = d.join("b");
    v.shoot(&b);
    v.quit();
    let (png, exr) = (d.join("r.png"), d.join("r.exr"));
    let with: Vec<&str> = args.iter().copied().chain(["--color-by", "tool"]).collect();
    render(&with, &png, &exr);
    let shot = |s: &Path, ext: &str| PathBuf::from(format!("{}{ext}", s.display()));
    assert_eq!(
        std::fs::read(shot(&a, ".png")).unwrap(),
        std::fs::read(&png).unwrap(),
        "the screenshot PNG is render's"
    );
    let (_, _, want) = rgb(&png);
    let (_, _, got) = rgb(&shot(&a, "-view.png"));
    let worst = want
        .iter()
        .zip(&got)
        .map(|(x, y)| x.abs_diff(*y))
        .max()
        .unwrap();
    assert!(worst <= 1, "the window differs by {worst} levels");
    assert!(
        got.chunks(3).any(|p| p[0] != p[2]),
        "no colour in the window"
    );
    let (_, _, gray) = rgb(&shot(&b, "-view.png"));
    assert!(gray.chunks(3).all(|p| p[0] == p[1] && p[1] == p[2]));
}

/// `pick X Y` on the console says what `render --pick X,Y` says of the
/// same view (a machining job's volume: its lines, tool and move), and a
/// left click without motion picks the pixel under the mouse.
#[test]
fn pick_in_the_viewer_is_renders_pick_and_a_click_picks() {
    let d = tmp("pick");
    let job = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenes/jobs/bracket.toml");
    let args = [job, "--size", "160x120", "--caster", "vk-single"];
    let (png, exr) = (d.join("r.png"), d.join("r.exr"));
    render(&args, &png, &exr);
    let hits = grid::io::read_exr(&exr).unwrap();
    let i = hits
        .structure
        .iter()
        .position(|&s| s != 0 && s != u32::MAX)
        .unwrap();
    let (x, y) = (i as u32 % hits.width, i as u32 / hits.width);
    let out = Command::new(env!("CARGO_BIN_EXE_xtask"))
        .arg("render")
        .args(args)
        .args(["--pick", &format!("{x},{y}")])
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&out.stderr);
    let want = said
        .lines()
        .find(|l| l.starts_with("pick "))
        .unwrap_or_else(|| panic!("render said no pick: {said}"))
        .to_string();
    assert!(want.contains(", lines "), "{want}");
    let mut v = Viewer::start(10, &args);
    v.send(&format!("pick {x} {y}"));
    assert_eq!(v.wait_for("pick "), want);
    let wid = v.xdotool(&["search", "--sync", "--name", "subcast"]);
    let wid = wid.lines().next().unwrap().to_string();
    v.xdotool(&["mousemove", "--window", &wid, "40", "30"]);
    v.xdotool(&["click", "1"]);
    let clicked = v.wait_for("pick ");
    assert!(clicked.starts_with("pick 40,30"), "{clicked}");
    v.quit();
}

/// Playback by program line: `goto end` shows the whole job (render's
/// picture, byte for byte); a line reached going back (deltas undone,
/// the rest merged forward) and the same line reached going forward give
/// the same hit buffer; `step` moves a line and says where it
/// is; goto refuses what is not a line.
#[test]
fn goto_and_step_play_the_program_forward_and_back_exactly() {
    // On the CPU grid kept by its changed cells, and on the device
    // (lavapipe; on a grid this coarse each jump changes more than an
    // eighth of the cells: the device gets the CPU grid uploaded as it is).
    for (seed, caster) in [(11, "cpu-single"), (17, "vk-single")] {
        goto_and_step_on(seed, caster);
    }
}

fn goto_and_step_on(seed: u32, caster: &str) {
    let d = tmp(&format!("goto-{caster}"));
    let job = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenes/jobs/bracket.toml");
    let args = [
        job, "--size", "120x90", "--caster", caster, "--grid", "20,16,6",
    ];
    let mut v = Viewer::start(seed, &args);
    v.send("overlay off");
    v.send("tool off");
    let end = d.join("end");
    v.shoot(&end);
    v.send("goto 30");
    assert!(v.wait_for("at line ").starts_with("at line 30 ("));
    let back = d.join("back");
    v.shoot(&back);
    v.send("goto 10");
    v.wait_for("at line 10");
    v.send("goto 30");
    v.wait_for("at line 30");
    let fwd = d.join("fwd");
    v.shoot(&fwd);
    v.send("step");
    assert!(v.wait_for("at line ").starts_with("at line 31 ("));
    v.send("step -2");
    assert!(v.wait_for("at line ").starts_with("at line 29 ("));
    v.send("goto end");
    v.wait_for("at line ");
    let end2 = d.join("end2");
    v.shoot(&end2);
    v.send("goto 150%");
    v.wait_for("a percentage from 0 to 100");
    v.quit();
    let exr = |s: &Path| PathBuf::from(format!("{}.exr", s.display()));
    let png = |s: &Path| PathBuf::from(format!("{}.png", s.display()));
    same_hits(&exr(&fwd), &exr(&back));
    same_hits(&exr(&end), &exr(&end2));
    let (rpng, rexr) = (d.join("r.png"), d.join("r.exr"));
    render(&args, &rpng, &rexr);
    assert_eq!(
        std::fs::read(png(&end2)).unwrap(),
        std::fs::read(&rpng).unwrap(),
        "goto end is the whole job"
    );
    // Line 30 shows fewer volumes than the end.
    let (a, b) = (
        grid::io::read_exr(&exr(&fwd)).unwrap(),
        grid::io::read_exr(&exr(&end)).unwrap(),
    );
    assert!(difference(&a, &b).is_some());
}

/// `play` runs the job from the start to its end at the speed set (here
/// fast enough to end at once) and stops there: the picture is the whole
/// job's, with the tool drawn where the program ends; `pause` stops; a
/// scene without a job refuses to play.
#[test]
fn play_runs_the_job_to_its_end_and_pause_stops() {
    let d = tmp("play");
    let job = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenes/jobs/bracket.toml");
    let args = [job, "--size", "120x90", "--caster", "vk-single"];
    let mut v = Viewer::start(12, &args);
    v.send("overlay off");
    v.send("tool off");
    v.send("speed 2");
    v.send("goto 20");
    v.wait_for("at line 20");
    v.send("play");
    v.wait_for("playing");
    v.send("pause");
    let paused = v.wait_for("paused at line ");
    let at: usize = paused
        .trim_start_matches("paused at line ")
        .trim()
        .parse()
        .unwrap();
    assert!((20..=30).contains(&at), "{paused}");
    v.send("speed 1000000");
    v.send("play");
    v.wait_for("play done at line ");
    let end = d.join("end");
    v.shoot(&end);
    v.send("tool on");
    let tool = d.join("tool");
    v.shoot(&tool);
    v.quit();
    let (png, exr) = (d.join("r.png"), d.join("r.exr"));
    // The viewer plays the job by lines; render shows the finished part by
    // layers unless asked (the same picture, other structure ids).
    render(&[&args[..], &["--merge", "lines"]].concat(), &png, &exr);
    same_hits(&PathBuf::from(format!("{}.exr", end.display())), &exr);
    // The tool is drawn into the window, not into the cast.
    let view = |s: &Path| rgb(&PathBuf::from(format!("{}-view.png", s.display()))).2;
    assert_ne!(view(&end), view(&tool), "no tool drawn");
    same_hits(&PathBuf::from(format!("{}.exr", tool.display())), &exr);
    let mut m = Viewer::start(13, &["menger:1", "--size", "64x48"]);
    m.send("play");
    m.wait_for("no machining job");
    m.quit();
}

/// `--design` in the viewer (the device's presentation colouring by
/// pixel): the screenshot's PNG is `render --design`'s byte for byte and
/// the window shows the same colours within a level; `pick` at the gouge
/// says how deep it is; `color-by off` is gray again and `color-by
/// deviation` colours again.
#[test]
fn deviation_in_the_viewer_is_renders_deviation() {
    let d = tmp("design");
    let stl = |name: &str, lo: [f64; 3], hi: [f64; 3]| {
        let p = d.join(name);
        let m = grid::Mesh::cuboid(lo.into(), hi.into());
        std::fs::write(&p, grid::io::to_ascii_stl(&m)).unwrap();
        p.display().to_string()
    };
    let stock = stl("s.stl", [0.0; 3], [10.0; 3]);
    let pocket = stl("p.stl", [2.0, 2.0, 5.0], [8.0, 8.0, 11.0]);
    let design = stl("d.stl", [0.0; 3], [10.0, 10.0, 5.5]);
    let args = [
        "--stock",
        &stock,
        "--subtract",
        &pocket,
        "--design",
        &design,
        "--size",
        "160x120",
        "--eye",
        "9,-2,24",
        "--target",
        "5,5,5",
        "--caster",
        "vk-single",
    ];
    let (png, exr) = (d.join("r.png"), d.join("r.exr"));
    let out = Command::new(env!("CARGO_BIN_EXE_xtask"))
        .arg("render")
        .args(args)
        .args(["--json", "--png"])
        .arg(&png)
        .arg("--exr")
        .arg(&exr)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let g = &v["deviation"]["gouge"]["pixel"];
    let mut view = Viewer::start(14, &args);
    view.send("overlay off");
    view.send("tool off");
    let a = d.join("a");
    view.shoot(&a);
    view.send(&format!("pick {} {}", g[0], g[1]));
    let picked = view.wait_for("pick ");
    assert!(picked.contains("gouge 0.5000 from the design"), "{picked}");
    let s = view.status_until("the deviation's extremes", |s| s.contains("gouge"));
    assert!(s.contains("gouge 0.5000 excess 4.5000"), "{s}");
    view.send("color-by tool");
    let refused = view.wait_for("error");
    assert!(refused.contains("no machining job"), "{refused}");
    // Refused, it changed nothing.
    let a2 = d.join("a2");
    view.shoot(&a2);
    view.send("color-by off");
    let b = d.join("b");
    view.shoot(&b);
    view.send("color-by deviation");
    let c = d.join("c");
    view.shoot(&c);
    view.quit();
    let shot = |s: &Path, ext: &str| PathBuf::from(format!("{}{ext}", s.display()));
    let want_png = std::fs::read(&png).unwrap();
    assert_eq!(std::fs::read(shot(&a, ".png")).unwrap(), want_png);
    assert_eq!(std::fs::read(shot(&c, ".png")).unwrap(), want_png);
    assert_eq!(std::fs::read(shot(&a2, ".png")).unwrap(), want_png);
    let (_, _, want) = rgb(&png);
    let (_, _, got) = rgb(&shot(&a, "-view.png"));
    let worst = want
        .iter()
        .zip(&got)
        .map(|(x, y)| x.abs_diff(*y))
        .max()
        .unwrap();
    assert!(worst <= 1, "the window differs by {worst} levels");
    assert!(
        got.chunks(3).any(|p| p[0] > p[2] + 20),
        "no gouge red in the window"
    );
    assert!(
        got.chunks(3).any(|p| p[2] > p[0] + 20),
        "no excess blue in the window"
    );
    let (_, _, gray) = rgb(&shot(&b, "-view.png"));
    assert!(gray.chunks(3).all(|p| p[0] == p[1] && p[1] == p[2]));
}

/// Steps back from the whole job (`scenes/jobs/zigzag.nc`: more volumes
/// than a recorded delta holds) undo the last merges on the device's live scene
/// (no upload): the picture equals the one reached going forward from the
/// stock to the same line by redoing them, and going forward again equals
/// the whole job.
#[test]
fn a_step_back_undoes_the_last_volumes_on_the_device_exactly() {
    let d = tmp("undo");
    let prog = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenes/jobs/zigzag.nc");
    let tools = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenes/jobs/tools.toml");
    let args = [
        "--gcode",
        prog,
        "--tools",
        tools,
        "--size",
        "120x90",
        "--caster",
        "vk-single",
    ];
    let mut v = Viewer::start(15, &args);
    v.send("overlay off");
    v.send("tool off");
    let end = d.join("end");
    v.shoot(&end);
    v.send("step -3");
    let said = v.wait_for("at line ");
    assert!(said.contains("deltas undone"), "{said}");
    let line: usize = said["at line ".len()..]
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    let back = d.join("back");
    v.shoot(&back);
    v.send("goto 0");
    let said = v.wait_for("at line ");
    assert!(
        said.contains("deltas undone") && !said.contains("merged"),
        "{said}"
    );
    v.send(&format!("goto {line}"));
    let said = v.wait_for("at line ");
    assert!(said.contains("deltas redone"), "{said}");
    let fwd = d.join("fwd");
    v.shoot(&fwd);
    v.send("goto end");
    v.wait_for("at line ");
    let end2 = d.join("end2");
    v.shoot(&end2);
    v.quit();
    let exr = |s: &Path| PathBuf::from(format!("{}.exr", s.display()));
    same_hits(&exr(&back), &exr(&fwd));
    same_hits(&exr(&end), &exr(&end2));
    let (a, b) = (
        grid::io::read_exr(&exr(&back)).unwrap(),
        grid::io::read_exr(&exr(&end)).unwrap(),
    );
    assert!(difference(&a, &b).is_some(), "three lines back shows less");
}
