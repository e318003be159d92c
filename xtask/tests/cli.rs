//! End-to-end tests of `cargo xtask render` through the built binary.

use std::path::PathBuf;
use std::process::Command;

fn xtask() -> Command {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("xtask-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn render_writes_png_exr_and_json_with_the_contract_fields() {
    let d = tmp("render");
    let (png, exr) = (d.join("m.png"), d.join("m.exr"));
    let out = xtask()
        .args([
            "render", "menger:2", "--size", "96x64", "--frames", "3", "--json", "--grid",
            "12,12,12",
        ])
        .arg("--png")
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
    for key in [
        "scene",
        "caster",
        "precision",
        "device",
        "width",
        "height",
        "structures",
        "triangles",
        "grid",
        "cell_refs",
        "build_ms",
        "cast_ms",
        "cast_ms_min",
        "frames",
    ] {
        assert!(v.get(key).is_some(), "missing `{key}` in {v}");
    }
    assert_eq!(v["scene"], "menger:2");
    assert_eq!(v["caster"], "cpu-single");
    assert_eq!(v["classified"], true);
    assert!(v["cells_surface"].as_u64().unwrap() > 0);
    assert_eq!(v["precision"], "f32");
    assert_eq!(v["width"], 96);
    assert_eq!(v["structures"], 28);
    assert_eq!(v["triangles"], 336);
    assert_eq!(v["grid"], serde_json::json!([12, 12, 12]));
    assert_eq!(v["frames"], 3);
    assert!(v["cast_ms_min"].as_f64().unwrap() <= v["cast_ms"].as_f64().unwrap());
    picture_follows_its_parts(&v);
    let hits = grid::io::read_exr(&exr).unwrap();
    assert_eq!((hits.width, hits.height), (96, 64));
    assert!(hits.hit_count() > 1000);
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
}

#[test]
fn exr_round_trip_is_bitwise() {
    let d = tmp("exr");
    let mut h = grid::HitBuffer::new(5, 3);
    h.t[4] = 1.25;
    h.z[4] = 1.0;
    h.depth[4] = 0.5;
    h.u[4] = 0.25;
    h.v[4] = 0.125;
    h.triangle[4] = 77;
    h.structure[4] = 3;
    let p = d.join("h.exr");
    grid::io::write_exr(&p, &h).unwrap();
    assert_eq!(grid::io::read_exr(&p).unwrap(), h);
}

#[test]
fn render_options_are_honoured_and_bad_input_is_a_clear_error() {
    let ok = xtask()
        .args([
            "render",
            "random:5:2",
            "--precision",
            "f64",
            "--size",
            "31x17",
            "--json",
        ])
        .args([
            "--eye", "0,3,0.5", "--target", "0,0,0", "--up", "0,0,1", "--fovy", "60", "--near",
            "0.5", "--far", "9",
        ])
        .output()
        .unwrap();
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&ok.stdout).unwrap();
    assert_eq!(v["precision"], "f64");
    assert_eq!(v["height"], 17);
    // Every triangle test by name, `auto` (the Vulkan default) on the CPU
    // too: there it is the watertight test, pixel for pixel.
    let hits = |test: &str| {
        last_json(&run_ok(&[
            "render",
            "menger:2",
            "--size",
            "48x32",
            "--json",
            "--triangle-test",
            test,
        ]))["hit_pixels"]
            .clone()
    };
    assert_eq!(hits("auto"), hits("watertight"));
    assert!(hits("moller-trumbore").as_u64().unwrap() > 0);
    for (args, needle) in [
        (vec!["render", "--caster", "nope"], "unknown CPU caster"),
        (vec!["render", "menger:99"], "level"),
        (vec!["render", "--size", "10"], "WxH"),
        (
            vec!["render", "--eye", "0,0,0", "--target", "0,0,0"],
            "eye equals target",
        ),
        (vec!["render", "--grid", "1,2"], "NX,NY,NZ"),
        (vec!["render", "no/such/file.stl"], "neither a generator"),
        (vec!["render", "--subtract", "a.stl"], "needs --stock"),
        (vec!["render", "--bogus"], "unknown option"),
        // Gone: a counting caster rebuilds a cell's counter from the
        // volumes that cover it, which only classification knows (10 % of
        // `menger:3`'s pixels were wrong without it).
        (vec!["render", "--no-classify"], "unknown option"),
        (vec!["render", "--merge", "lines"], "this scene has no job"),
        (
            vec!["render", "--triangle-test", "fast"],
            "unknown triangle test",
        ),
        (vec!["frobnicate"], "unknown command"),
    ] {
        let out = xtask().args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

#[test]
fn render_from_stock_and_subtract_files() {
    let d = tmp("files");
    let stock = grid::Mesh::cuboid(grid::glam::DVec3::splat(-1.0), grid::glam::DVec3::ONE);
    let tool = grid::Mesh::cuboid(
        grid::glam::DVec3::splat(-0.3),
        grid::glam::DVec3::splat(1.3),
    );
    std::fs::write(d.join("stock.stl"), grid::io::to_binary_stl(&stock)).unwrap();
    std::fs::write(d.join("tool.stl"), grid::io::to_ascii_stl(&tool)).unwrap();
    let out = xtask()
        .args(["render", "--size", "40x30", "--json", "--stock"])
        .arg(d.join("stock.stl"))
        .arg("--subtract")
        .arg(d.join("tool.stl"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["structures"], 2);
    assert_eq!(v["triangles"], 24);
}

#[test]
fn list_casters_names_every_cpu_caster() {
    let out = xtask().args(["render", "--list-casters"]).output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for c in [
        "cpu-single",
        "cpu-cell",
        "cpu-boolean",
        "cpu-oracle",
        "cpu-nearest",
    ] {
        assert!(text.contains(c), "{c} missing in {text}");
    }
    // Each line says what the caster can do.
    let abilities = |name: &str| {
        let l = text.lines().find(|l| l.starts_with(name)).unwrap();
        l[15..35].trim().to_string()
    };
    assert_eq!(abilities("cpu-single "), "counting, adaptive");
    assert_eq!(abilities("vk-packet "), "counting, adaptive");
    assert_eq!(abilities("cpu-packet "), "counting");
    assert_eq!(abilities("cpu-nearest "), "");
}

#[test]
fn reference_and_compare_report_wrong_and_grazing_pixels() {
    let d = tmp("compare");
    let (a, b) = (d.join("single.exr"), d.join("nearest.exr"));
    let out = xtask()
        .args([
            "render",
            "menger:2",
            "--size",
            "64x48",
            "--json",
            "--reference",
            "exact",
            "--exr",
        ])
        .arg(&a)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["reference"], "menger-exact");
    assert!(v["wrong_pixels"].as_u64().unwrap() <= 2, "{v}");
    assert!(v.get("grazing_pixels").is_some());
    let out = xtask()
        .args([
            "render",
            "menger:2",
            "--size",
            "64x48",
            "--caster",
            "cpu-nearest",
            "--exr",
        ])
        .arg(&b)
        .output()
        .unwrap();
    assert!(out.status.success());
    let out = xtask()
        .arg("compare")
        .arg(&b)
        .arg(&a)
        .args(["--scene", "menger:2", "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let c: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(c["wrong_pixels"].as_u64().unwrap() > 50, "{c}");
    // The first wrong pixels by position (16 listed of the > 50).
    assert_eq!(c["wrong_at"].as_array().unwrap().len(), 16, "{c}");
    let out = xtask().arg("compare").arg(&a).arg(&a).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stdout).contains(" 0 wrong"));
    let out = xtask().args(["compare", "only-one.exr"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn embed_writes_flattened_text_and_rust() {
    let d = tmp("embed");
    std::fs::create_dir_all(d.join("inc")).unwrap();
    std::fs::write(
        d.join("main.comp"),
        "#version 450\n#include <lib.glsl>\nvoid main() {}\n",
    )
    .unwrap();
    std::fs::write(d.join("inc/lib.glsl"), "float lib() { return 1.0; }\n").unwrap();
    let out = xtask()
        .arg("embed")
        .arg(d.join("main.comp"))
        .arg("-I")
        .arg(d.join("inc"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.starts_with("#version 450\n") && text.contains("float lib()"),
        "{text}"
    );
    let rs = d.join("shader.rs");
    let out = xtask()
        .arg("embed")
        .arg(d.join("main.comp"))
        .arg(format!("-I{}", d.join("inc").display()))
        .arg("-o")
        .arg(&rs)
        .args(["--rust", "MAIN_COMP"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let src = std::fs::read_to_string(&rs).unwrap();
    assert!(src.contains("pub const MAIN_COMP: &str"));
    let out = xtask()
        .arg("embed")
        .arg(d.join("main.comp"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("main.comp:2"));
}

#[test]
fn bench_writes_results_table_and_charts() {
    let d = tmp("bench");
    let out = xtask()
        .args([
            "bench",
            "--scene",
            "menger:2",
            "drill:5",
            "--caster",
            "cpu-single",
            "cpu-bvh",
            "--precision",
            "f32",
        ])
        .args(["--size", "48x32", "--frames", "1", "--out"])
        .arg(&d)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("results.json")).unwrap()).unwrap();
    let runs = v["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 4);
    for r in runs {
        for key in [
            "scene",
            "caster",
            "precision",
            "machine",
            "build_ms",
            "frame_ms_median",
            "frame_ms_min",
            "rays_per_s",
            "host_bytes",
            "wrong_pixels",
            "grazing_pixels",
            "reference",
        ] {
            assert!(r.get(key).is_some(), "missing {key} in {r}");
        }
        assert_eq!(r["wrong_pixels"], 0, "{r}");
    }
    assert_eq!(runs[0]["reference"], "menger-exact");
    assert!(runs[2]["reference"]
        .as_str()
        .unwrap()
        .starts_with("cpu-oracle"));
    assert_eq!(v["updates"].as_array().unwrap().len(), 2);
    let md = std::fs::read_to_string(d.join("results.md")).unwrap();
    assert!(md.contains("| menger:2 | cpu-bvh | f32 |"), "{md}");
    for svg in ["time_vs_error.svg", "time_vs_volumes.svg"] {
        assert!(std::fs::read_to_string(d.join(svg))
            .unwrap()
            .contains("<svg"));
    }
    let bad = xtask()
        .args(["bench", "--caster", "cpu-nope"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
}

/// Every caster whose registry entry has the adaptive precision renders
/// with it, exact (regression: `render` kept its own list, without
/// `vk-packet`, whose adaptive frame the stress suite ran).
#[test]
fn adaptive_precision_in_render() {
    for caster in ["cpu-single", "vk-packet"] {
        let out = xtask()
            .args([
                "render",
                "menger:2",
                "--size",
                "48x36",
                "--caster",
                caster,
                "--precision",
                "adaptive",
                "--json",
                "--reference",
                "exact",
            ])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{caster}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["precision"], "adaptive");
        assert!(v["recast_rays"].as_u64().is_some(), "{caster}");
        assert_eq!(v["wrong_pixels"], 0, "{caster}");
    }
    let bad = xtask()
        .args([
            "render",
            "menger:1",
            "--precision",
            "adaptive",
            "--caster",
            "cpu-bvh",
        ])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("needs cpu-single, cpu-cell"));
}

#[test]
fn devices_lists_vulkan_devices_as_json() {
    let out = xtask().args(["devices", "--json"]).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let list = v.as_array().unwrap();
    assert!(!list.is_empty());
    assert!(list[0]["name"].as_str().is_some_and(|n| !n.is_empty()));
}

/// Runs xtask with `args`, asserts success, returns stdout.
fn run_ok(args: &[&str]) -> String {
    run_ok_in(args, &[])
}

/// [`run_ok`] with environment variables `env` set.
fn run_ok_in(args: &[&str], env: &[(&str, &str)]) -> String {
    let out = xtask()
        .args(args)
        .envs(env.iter().copied())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// `picture_ms` (the command's start to its first frame) holds the
/// load, the build, the upload and the first frame, and is not the whole
/// run's time by far.
fn picture_follows_its_parts(v: &serde_json::Value) {
    let ms = |k: &str| v[k].as_f64().unwrap_or(0.0);
    let parts = ms("load_ms") + ms("build_ms") + ms("upload_ms");
    let picture = v["picture_ms"].as_f64().expect("picture_ms");
    assert!(picture >= parts, "{picture} < {parts}: {v}");
    assert!(picture >= ms("cast_ms_min"), "{v}");
}

/// Runs xtask with `args`, asserts failure, returns stderr.
fn run_err(args: &[&str]) -> String {
    let out = xtask().args(args).output().unwrap();
    assert!(!out.status.success(), "{args:?} succeeded");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Every stdout line of a run, as JSON.
fn json_lines(stdout: &str) -> Vec<serde_json::Value> {
    stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// The last stdout line of a run, as JSON.
fn last_json(stdout: &str) -> serde_json::Value {
    serde_json::from_str(stdout.lines().last().expect("output")).unwrap()
}

#[test]
fn render_on_vulkan_reports_the_device_and_gpu_times() {
    let v = last_json(&run_ok(&[
        "render",
        "menger:2",
        "--caster",
        "vk-single",
        "--size",
        "40x30",
        "--frames",
        "2",
        "--json",
        "--reference",
        "exact",
    ]));
    assert!(v["device"].as_str().unwrap().starts_with("vulkan: "), "{v}");
    for k in ["cast_ms", "frame_ms", "upload_ms"] {
        assert!(v[k].as_f64().is_some_and(|x| x >= 0.0), "{k}: {v}");
    }
    assert_eq!(v["parts"], 1);
    assert_eq!(v["wrong_pixels"], 0);
    assert!(v["present_ms"].is_null(), "only with --present");
    picture_follows_its_parts(&v);
    // Warm-up frames fill --warmup-ms (default 250), one at least.
    // Mesa's shader cache off: each process compiles its pipelines in
    // its first frame (far longer than 1 ms on lavapipe).
    let warm = |ms: &str| {
        let args = [
            "render",
            "menger:2",
            "--caster",
            "vk-single",
            "--size",
            "16x12",
            "--frames",
            "2",
            "--json",
            "--warmup-ms",
            ms,
        ];
        last_json(&run_ok_in(&args, &[("MESA_SHADER_CACHE_DISABLE", "true")]))["warmup_frames"]
            .as_u64()
            .unwrap()
    };
    assert_eq!(warm("0"), 1);
    assert!(warm("400") >= 5, "frames of ~ms fill 400 ms");
    // Regression (a cold cache's compilation in the first frame counted
    // as warm-up, leaving one frame): the time counts after the first.
    assert!(
        warm("1") >= 2,
        "the first frame's compilation is not warm-up"
    );
    assert!(v["warmup_frames"].as_u64().unwrap() >= 1, "{v}");
    assert!(run_err(&["render", "menger:1", "--warmup-ms", "-1"]).contains("--warmup-ms"));
    // The viewer's presentation, off screen.
    let p = last_json(&run_ok(&[
        "render",
        "menger:2",
        "--caster",
        "vk-single",
        "--size",
        "40x30",
        "--frames",
        "2",
        "--json",
        "--present",
    ]));
    assert!(p["present_ms"].as_f64().is_some_and(|x| x > 0.0), "{p}");
    // The viewer's way (recast lists made on the device, the answers read
    // once at the end): the same image, adaptive precision too.
    for precision in ["f32", "adaptive"] {
        let d = last_json(&run_ok(&[
            "render",
            "menger:2",
            "--caster",
            "vk-single",
            "--size",
            "40x30",
            "--frames",
            "2",
            "--json",
            "--reference",
            "exact",
            "--precision",
            precision,
            "--no-readback",
        ]));
        assert_eq!(d["wrong_pixels"], 0, "{precision}: {d}");
        assert_eq!(d["hit_pixels"], v["hit_pixels"], "{precision}: {d}");
        // The list passes' share of cast_ms (at least the collection).
        let r = d["recast_ms"].as_f64().unwrap();
        assert!(
            r > 0.0 && r <= d["cast_ms"].as_f64().unwrap(),
            "{precision}: {d}"
        );
        assert_eq!(d["host_lists"], false, "{precision}: {d}");
    }
    // Out-of-core parts walked on the device: the same image, in one pass
    // (joined, adaptive too) or part by part (adaptive then goes the
    // host's lists), and says so.
    for (precision, joined, host) in [
        ("f32", "on", false),
        ("adaptive", "on", false),
        ("f32", "off", false),
        ("adaptive", "off", true),
    ] {
        let d = last_json(&run_ok(&[
            "render",
            "menger:2",
            "--caster",
            "vk-single",
            "--size",
            "40x30",
            "--json",
            "--reference",
            "exact",
            "--precision",
            precision,
            "--memory-budget",
            "20000",
            "--no-readback",
            "--set",
            &format!("joined={joined}"),
        ]));
        assert!(d["parts"].as_u64().unwrap() > 1, "{d}");
        assert_eq!(d["wrong_pixels"], 0, "{precision}: {d}");
        assert_eq!(d["hit_pixels"], v["hit_pixels"], "{precision}: {d}");
        assert_eq!(d["host_lists"], host, "{precision} {joined}: {d}");
        assert_eq!(d["joined"], joined == "on", "{precision} {joined}: {d}");
    }
    let err = run_err(&["render", "menger:1", "--no-readback"]);
    assert!(err.contains("a CPU caster has none"), "{err}");
    // Two drivers on the one device: the multi-device path.
    let m = last_json(&run_ok(&[
        "render",
        "menger:2",
        "--caster",
        "vk-single",
        "--size",
        "40x30",
        "--devices",
        "2",
        "--json",
        "--reference",
        "exact",
    ]));
    assert!(
        m["device"].as_str().unwrap().starts_with("vulkan x2: "),
        "{m}"
    );
    assert_eq!(m["wrong_pixels"], 0);
    assert_eq!(m["hit_pixels"], v["hit_pixels"]);
    // An unknown device is a clear error.
    let err = run_err(&[
        "render",
        "menger:1",
        "--caster",
        "vk-single",
        "--device",
        "no-such-gpu",
    ]);
    assert!(err.contains("no-such-gpu"), "{err}");
}

/// `render menger:2 --caster vk-single --size 32x24` with `extra`.
fn vk_menger2(extra: &[&str]) -> String {
    let base = [
        "render",
        "menger:2",
        "--caster",
        "vk-single",
        "--size",
        "32x24",
    ];
    run_ok(&[&base[..], extra].concat())
}

#[test]
fn animate_replays_the_volumes_with_a_json_line_per_batch() {
    let text = vk_menger2(&["--animate", "5"]);
    let lines = json_lines(&text);
    let summary = lines.last().unwrap();
    let volumes = summary["volumes"].as_f64().unwrap() as usize;
    assert!(volumes > 0);
    assert_eq!(lines.len() - 1, volumes.div_ceil(5), "one line per batch");
    assert!(summary["volumes_per_s_wall"].as_f64().unwrap() > 0.0);
    for l in &lines[..lines.len() - 1] {
        assert!(l["update_ms"].as_f64().is_some() && l["cast_ms"].as_f64().is_some());
    }
    let text = vk_menger2(&["--animate", "7", "--no-readback", "--animate-from", "3"]);
    let lines = json_lines(&text);
    let summary = lines.last().unwrap();
    assert_eq!(summary["readback"], false);
    // The next batch prepared while the device casts: every batch still
    // has its line, with the time between frames.
    assert_eq!(summary["overlapped"], true);
    assert_eq!(
        lines.len() - 1,
        summary["batches"].as_u64().unwrap() as usize
    );
    for l in &lines[..lines.len() - 1] {
        assert!(l["wall_ms"].as_f64().unwrap() > 0.0, "{l}");
        let parts = l["classify_ms"].as_f64().unwrap()
            + l["update_ms"].as_f64().unwrap()
            + l["frame_ms"].as_f64().unwrap();
        assert!(
            (l["latency_ms"].as_f64().unwrap() - parts).abs() < 1e-9,
            "{l}"
        );
    }
    assert_eq!(
        summary["volumes"].as_f64().unwrap() as usize,
        volumes + 1 - 3
    );
    // Prepared one batch ahead of its classification, the replay ends on
    // the static cast's frame.
    let fixed = last_json(&vk_menger2(&["--json"]));
    assert!(fixed["hit_pixels"].as_u64().unwrap() > 0);
    assert_eq!(
        summary["final_hit_pixels"], fixed["hit_pixels"],
        "{summary}"
    );
    let err = run_err(&[
        "render",
        "menger:1",
        "--caster",
        "cpu-oracle",
        "--animate",
        "5",
    ]);
    assert!(err.contains("caster of the classified grid"), "{err}");
    let err = run_err(&["render", "menger:1", "--animate", "5", "--no-readback"]);
    assert!(err.contains("a CPU caster has none"), "{err}");
    // The CPU casters replay too: the grid renewed after each batch; the
    // last frame is the static cast's.
    for caster in ["cpu-single", "cpu-packet"] {
        let text = run_ok(&[
            "render",
            "menger:2",
            "--caster",
            caster,
            "--size",
            "32x24",
            "--animate",
            "4",
        ]);
        let lines = json_lines(&text);
        let summary = lines.last().unwrap();
        assert_eq!(summary["volumes"], 27.0, "{summary}");
        assert_eq!(lines.len() - 1, 27usize.div_ceil(4), "one line per batch");
        let last = &lines[lines.len() - 2];
        let fixed = last_json(&run_ok(&[
            "render", "menger:2", "--caster", caster, "--size", "32x24", "--json",
        ]));
        assert_eq!(last["hit_pixels"], fixed["hit_pixels"], "{caster}: {last}");
        let first = &lines[0];
        assert!(
            first["hit_pixels"] != last["hit_pixels"] || first["cells"] != last["cells"],
            "the volumes change the frame: {first} / {last}"
        );
    }
    // A scene that outgrows the (emulated) binding limit on the automatic
    // grid goes on, classified again on coarser grids; the last frame is
    // the static cast of that grid's.
    let out = xtask()
        .args([
            "render",
            "menger:2",
            "--caster",
            "vk-single",
            "--size",
            "32x24",
            "--set",
            "max-binding=60000",
            "--animate",
            "5",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("continues on a coarser"), "{err}");
    let lines = json_lines(&String::from_utf8_lossy(&out.stdout));
    let summary = lines.last().unwrap();
    assert_eq!(summary["volumes"], 27.0, "{summary}");
    // Whole uploads and growths on the device are counted; every batch
    // line says which it was.
    assert!(
        summary["rebuilt_updates"].is_u64() && summary["grown_updates"].is_u64(),
        "{summary}"
    );
    assert!(lines[..lines.len() - 1]
        .iter()
        .all(|l| l["grown"].is_boolean()));
    let dims: Vec<u64> = summary["grid"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d.as_u64().unwrap())
        .collect();
    let last_batch = &lines[lines.len() - 2];
    let grid = format!("{},{},{}", dims[0], dims[1], dims[2]);
    let auto = last_json(&run_ok(&[
        "render",
        "menger:2",
        "--size",
        "32x24",
        "--json",
        "--caster",
        "vk-single",
    ]));
    assert!(dims[0] < auto["grid"][0].as_u64().unwrap(), "{summary}");
    let fixed = last_json(&run_ok(&[
        "render",
        "menger:2",
        "--size",
        "32x24",
        "--json",
        "--caster",
        "vk-single",
        "--grid",
        &grid,
    ]));
    assert_eq!(
        last_batch["hit_pixels"], fixed["hit_pixels"],
        "{last_batch}"
    );
    assert!(last_batch["hit_pixels"].as_u64().unwrap() > 0);
    // A grid the user chose stays: a clear error naming the way out.
    let err = run_err(&[
        "render",
        "menger:2",
        "--caster",
        "vk-single",
        "--size",
        "32x24",
        "--grid",
        "16,16,16",
        "--set",
        "max-binding=60000",
        "--animate",
        "5",
    ]);
    assert!(
        err.contains("more than the device binds") && err.contains("coarser --grid"),
        "{err}"
    );
}

/// Regression (a pool compacted within 1/8 of its binding was compacted
/// again a few volumes later, each a whole upload: 16 whole uploads in
/// lavapipe's `menger:5` replay): a replay whose compacted pool still
/// fills most of the binding goes on to a coarser grid at once, so every
/// whole upload is at a grid of its own.
#[test]
fn a_nearly_full_compacted_pool_goes_coarser_at_once() {
    let out = run_ok(&[
        "render",
        "menger:3",
        "--caster",
        "vk-single",
        "--size",
        "16x12",
        "--set",
        "max-binding=400000",
        "--animate",
        "1",
        "--no-readback",
        "--json",
    ]);
    let lines = json_lines(&out);
    let grids: Vec<u64> = lines
        .iter()
        .filter(|l| l["rebuilt"] == true)
        .map(|l| l["grid"][0].as_u64().unwrap())
        .collect();
    assert!(grids.len() >= 3, "{grids:?}");
    assert!(grids.windows(2).all(|w| w[1] < w[0]), "{grids:?}");
    // Whole uploads and coarser grids while a batch is classified ahead:
    // the replay still ends on the static cast of its last grid.
    let summary = lines.last().unwrap();
    let dims = &summary["grid"];
    let grid = format!("{},{},{}", dims[0], dims[1], dims[2]);
    let fixed = last_json(&run_ok(&[
        "render",
        "menger:3",
        "--caster",
        "vk-single",
        "--size",
        "16x12",
        "--grid",
        &grid,
        "--json",
    ]));
    assert!(fixed["hit_pixels"].as_u64().unwrap() > 0);
    assert_eq!(
        summary["final_hit_pixels"], fixed["hit_pixels"],
        "{summary}"
    );
}

#[test]
fn stats_report_the_work_per_ray() {
    let v = last_json(&run_ok(&[
        "render", "menger:2", "--size", "32x24", "--json", "--stats",
    ]));
    let st = &v["stats_per_ray"];
    for k in ["cells", "refs", "tests", "events", "secondary_groups"] {
        assert!(st[k].as_f64().is_some_and(|x| x >= 0.0), "{k}: {v}");
    }
    assert!(st["cells"].as_f64().unwrap() >= 1.0);
    assert!(
        v["gpu_stats_per_ray"].is_null(),
        "cpu-single has no device counters"
    );
    // vk-single: the instrumented build counts the same work on the device.
    let g = last_json(&run_ok(&[
        "render",
        "menger:2",
        "--size",
        "32x24",
        "--json",
        "--stats",
        "--caster",
        "vk-single",
        "--precision",
        "f64",
    ]));
    let (c, d) = (&g["stats_per_ray"], &g["gpu_stats_per_ray"]);
    for k in [
        "cells",
        "refs",
        "tests",
        "events",
        "secondary_groups",
        "secondary_refs",
    ] {
        let (a, b) = (c[k].as_f64().unwrap(), d[k].as_f64().unwrap());
        assert!((a - b).abs() <= 0.01 * a + 1e-9, "{k}: cpu {a}, gpu {b}");
    }
}

/// The help names every driver setting `--set` takes (the list is kept by
/// hand beside `Settings::KEYS`).
#[test]
fn help_names_every_driver_setting() {
    let help = run_ok(&["help"])
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ");
    for key in cast_vulkan::Settings::KEYS {
        assert!(help.contains(key), "help lacks --set {key}");
    }
}

#[test]
fn stress_holds_every_row_to_its_case_bound() {
    assert!(run_ok(&["stress", "--list"]).lines().any(|l| l == "thin"));
    let out = run_ok(&[
        "stress",
        "--case",
        "thin",
        "corner",
        "--caster",
        "cpu-cell,cpu-oracle",
        "--caster",
        "vk-single",
        "--json",
    ]);
    let lines = json_lines(&out);
    let (rows, summary) = lines.split_at(lines.len() - 1);
    // Two cases (thin, corner; "thin" holds no other name) × (cpu-cell:
    // f64, f32, adaptive both ways; cpu-oracle: f64, f32; vk-single: f64,
    // f32, adaptive auto and watertight).
    assert_eq!(rows.len(), 2 * (4 + 2 + 4), "{out}");
    assert_eq!(summary[0]["rows"], 20);
    assert_eq!(summary[0]["over"], 0);
    assert!(summary[0]["device"].as_str().is_some());
    for r in rows {
        let (wrong, allowed) = (r["wrong"].as_u64().unwrap(), r["allowed"].as_u64().unwrap());
        assert_eq!(r["ok"], wrong <= allowed, "{r}");
        let run = r["run"].as_str().unwrap();
        // f64 and adaptive are held exact everywhere (the cell caster's
        // adaptive and vk's on thin too, since the secondary rays' order
        // is checked); f32 to the case's bound, twice on vk.
        let exact = run == "f64" || run.starts_with("adaptive");
        assert_eq!(allowed == 0, exact, "{r}");
        assert!(r["pixels"].as_u64() == Some(40 * 30), "{r}");
    }
    let thin_f32 = |c: &str| {
        rows.iter()
            .find(|r| r["case"] == "thin" && r["caster"] == c && r["run"] == "f32")
            .unwrap()["allowed"]
            .as_u64()
            .unwrap()
    };
    assert_eq!(thin_f32("vk-single"), 2 * thin_f32("cpu-oracle"));
    // The viewer's path (recast lists on the device) gives the same rows.
    let dev = run_ok(&[
        "stress",
        "--case",
        "corner",
        "--caster",
        "vk-single",
        "--on-device",
        "--json",
    ]);
    let same: Vec<_> = rows
        .iter()
        .filter(|r| r["case"] == "corner" && r["caster"] == "vk-single")
        .collect();
    let dev = json_lines(&dev);
    assert_eq!(dev.len() - 1, same.len());
    for (a, b) in dev.iter().zip(same) {
        assert_eq!(a, b);
    }
    assert!(run_err(&["stress", "--case", "no such case"]).contains("no stress case matches"));
    assert!(run_err(&["stress", "--caster", "cpu-nearest"]).contains("counting casters"));
    assert!(run_err(&["stress", "menger:2"]).contains("no positional"));
}

/// The path of `name` in the repository's `scenes/jobs`.
fn example_job(name: &str) -> String {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap();
    root.join("scenes/jobs").join(name).display().to_string()
}

#[test]
fn render_gcode_job_reports_moves_and_frames_the_stock() {
    let [job, tools] = [example_job("bracket.nc"), example_job("tools.toml")];
    let out = run_ok(&[
        "render",
        "--gcode",
        &job,
        "--tools",
        &tools,
        "--stock-box",
        "0,0,-10,90,65,0",
        "--tolerance",
        "0.05",
        "--size",
        "64x48",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    for key in ["moves", "volumes", "gcode_ms", "sweep_ms", "program_lines"] {
        assert!(v.get(key).is_some(), "missing `{key}` in {v}");
    }
    assert_eq!(v["structures"], v["volumes"].as_u64().unwrap() + 1);
    assert_eq!(v["program_lines"], 54);
    // The framing camera sees the stock (a flat plate: an eighth of the
    // picture at least).
    assert!(v["hit_pixels"].as_u64().unwrap() > 64 * 48 / 8, "{v}");
    // Bad programs: the file and the line.
    let bad = tmp("gcode").join("bad.nc");
    std::fs::write(&bad, "G21\nT1 M6\nG0 X0 Y0 Z1\nG41 X1\n").unwrap();
    let bad = bad.display().to_string();
    let e = run_err(&["render", "--gcode", &bad, "--tools", &tools]);
    assert!(e.contains("bad.nc:4: `G41`: cutter compensation"), "{e}");
    let e = run_err(&["render", "--tools", "x.toml"]);
    assert!(e.contains("--tools needs --gcode"), "{e}");
}

#[test]
fn a_scene_files_job_and_its_replay_name_the_program_lines() {
    let file = example_job("bracket.toml");
    let out = run_ok(&["render", &file, "--size", "48x36", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["program_lines"], 54);
    assert_eq!(v["structures"], v["volumes"].as_u64().unwrap() + 1);
    // The replay's lines name the program line each batch reached, in
    // program order, ending at the last cutting line.
    let out = run_ok(&["render", &file, "--size", "24x18", "--animate", "10"]);
    let lines: Vec<u64> = out
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| v["line"].as_u64())
        .collect();
    assert!(lines.len() >= 4, "{out}");
    assert!(lines.windows(2).all(|w| w[0] <= w[1]), "{lines:?}");
    assert_eq!(*lines.last().unwrap(), 51, "{lines:?}");
}

#[test]
fn a_job_by_layers_is_the_picture_of_the_job_by_lines() {
    // A finished job's flat end mill runs at one height are one volume
    // each; `--pick` (a line to name) keeps a volume a line. The same
    // picture in f64, fewer volumes.
    let [job, tools] = [example_job("bracket.nc"), example_job("tools.toml")];
    let lines = tmp("gcode-layers").join("lines.exr").display().to_string();
    let base = [
        "render",
        "--gcode",
        &job,
        "--tools",
        &tools,
        "--size",
        "96x72",
        "--caster",
        "cpu-single",
        "--precision",
        "f64",
        "--json",
    ];
    let with = |extra: &[&str]| last_json(&run_ok(&[&base[..], extra].concat()));
    let by_lines = with(&["--pick", "48,36", "--exr", &lines]);
    let by_layers = with(&["--reference", &lines]);
    assert_eq!(by_layers["wrong_pixels"], 0, "{by_layers}");
    assert_eq!(by_layers["hit_pixels"], by_lines["hit_pixels"]);
    let volumes = |v: &serde_json::Value| v["volumes"].as_u64().unwrap();
    // T1's lines 60 to 90 at Z -2 and 100 to 105 at Z -4: 9 volumes by
    // lines (an arc one each), 2 by layers.
    assert_eq!(
        volumes(&by_lines),
        volumes(&by_layers) + 7,
        "{by_lines} {by_layers}"
    );
    // Asked for, layers are the default's; with what names lines, refused.
    assert_eq!(volumes(&with(&["--merge", "layers"])), volumes(&by_layers));
    for (extra, want) in [
        (
            &["--merge", "layers", "--pick", "1,1"][..],
            "--pick needs a volume a program line",
        ),
        (
            &["--merge", "layers", "--goto", "end"][..],
            "--goto needs a volume a program line",
        ),
        (&["--merge", "rows"][..], "--merge rows: layers or lines"),
    ] {
        let e = run_err(&[&base[..], extra].concat());
        assert!(e.contains(want), "{extra:?}: {e}");
    }
}

#[test]
fn vulkan_casts_a_gcode_job_as_the_cpu_casts_it_in_f64() {
    // cpu-single f64 matches the tools' lower envelope (gcode-job's
    // tests/cast.rs); vk-single in every precision matches it here.
    let [job, tools] = [example_job("bracket.nc"), example_job("tools.toml")];
    let reference = tmp("gcode-vk").join("ref.exr").display().to_string();
    let base = [
        "render",
        "--gcode",
        &job,
        "--tools",
        &tools,
        "--stock-box",
        "0,0,-10,90,65,0",
        "--size",
        "96x72",
        "--json",
    ];
    let with = |extra: &[&str]| last_json(&run_ok(&[&base[..], extra].concat()));
    with(&[
        "--caster",
        "cpu-single",
        "--precision",
        "f64",
        "--exr",
        &reference,
    ]);
    for p in ["f32", "adaptive", "f64"] {
        let v = with(&[
            "--caster",
            "vk-single",
            "--precision",
            p,
            "--reference",
            &reference,
        ]);
        assert!(v["device"].as_str().unwrap().starts_with("vulkan: "), "{v}");
        assert_eq!(v["wrong_pixels"], 0, "{p}: {v}");
    }
}

/// `--ortho H`: an orthographic view on the command line, exact against
/// the reference; a bad height is refused.
#[test]
fn render_orthographic_views_are_exact() {
    for caster in ["cpu-single", "cpu-packet", "cpu-boolean"] {
        let out = run_ok(&[
            "render",
            "menger:2",
            "--ortho",
            "2.6",
            "--eye",
            "0.3,0.2,4",
            "--target",
            "0,0,0",
            "--size",
            "64x48",
            "--caster",
            caster,
            "--reference",
            "exact",
            "--json",
        ]);
        let j = last_json(&out);
        assert_eq!(j["wrong_pixels"], 0, "{caster}: {j}");
        assert!(j["hit_pixels"].as_u64().unwrap() > 1000, "{caster}: {j}");
    }
    let e = run_err(&["render", "menger:1", "--ortho", "-1"]);
    assert!(e.contains("orthographic view's height"), "{e}");
}

/// `heightmap` of a pocket and a through hole, by their geometry: the
/// pocket floor at −2, the stock's top at 0, no material in the hole —
/// in the 16-bit PNG (read back, its scale from its tEXt chunks) and in
/// `--json`.
#[test]
fn heightmap_of_a_pocket_and_a_through_hole_by_their_geometry() {
    let d = tmp("heightmap");
    let job = d.join("pocket.nc");
    std::fs::write(
        &job,
        "%\n(POCKET)\nG21 G90 G17\nT1 M6\nG0 X5 Y5 Z2\nG1 Z-2 F100\nX15\nY15\nX5\nY5\nG0 Z2\n\
         (THROUGH HOLE)\nT2 M6\nG0 X17 Y3\nG1 Z-6\nG0 Z2\nM30\n%\n",
    )
    .unwrap();
    let tools = d.join("tools.toml");
    std::fs::write(
        &tools,
        "units = \"mm\"\n[[tool]]\nnumber = 1\nshape = \"flat\"\ndiameter = 4\nlength = 20\n\
         [[tool]]\nnumber = 2\nshape = \"flat\"\ndiameter = 2\nlength = 20\n",
    )
    .unwrap();
    let (png, exr) = (d.join("h.png"), d.join("h.exr"));
    for caster in ["cpu-single", "cpu-packet"] {
        let out = run_ok(&[
            "heightmap",
            "--gcode",
            job.to_str().unwrap(),
            "--tools",
            tools.to_str().unwrap(),
            "--stock-box",
            "0,0,-5,20,20,0",
            "--pixel",
            "0.25",
            "--caster",
            caster,
            "--png",
            png.to_str().unwrap(),
            "--exr",
            exr.to_str().unwrap(),
            "--json",
        ]);
        let j = last_json(&out);
        let h = &j["heightmap"];
        assert_eq!(
            (j["width"].as_u64(), j["height"].as_u64()),
            (Some(80), Some(80)),
            "{j}"
        );
        assert!(
            (h["height_min"].as_f64().unwrap() + 2.0).abs() < 1e-4,
            "{h}"
        );
        assert!(h["height_max"].as_f64().unwrap().abs() < 1e-4, "{h}");
        // The hole: about π·1² / 0.25² pixels.
        let holes = h["no_material_pixels"].as_u64().unwrap();
        assert!((40..=60).contains(&holes), "{holes}");
        assert!(std::fs::metadata(&exr).unwrap().len() > 0);

        let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()));
        let mut reader = dec.read_info().unwrap();
        let info = reader.info();
        assert_eq!(info.bit_depth, png::BitDepth::Sixteen);
        let text = |k: &str| -> f64 {
            let c = info
                .uncompressed_latin1_text
                .iter()
                .find(|c| c.keyword == k)
                .unwrap();
            c.text.parse().unwrap()
        };
        let (z0, z1, pixel, x0, y1) = (
            text("subcast:z0"),
            text("subcast:z1"),
            text("subcast:pixel"),
            text("subcast:x0"),
            text("subcast:y1"),
        );
        assert_eq!((z0, z1, pixel), (-5.0, 0.0, 0.25));
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        reader.next_frame(&mut buf).unwrap();
        let value = |i: usize, j: usize| {
            u16::from_be_bytes([buf[2 * (j * 80 + i)], buf[2 * (j * 80 + i) + 1]])
        };
        // The distance from (x, y) to the pocket's path (the square's sides).
        let to_square = |x: f64, y: f64| -> f64 {
            let seg = |ax: f64, ay: f64, bx: f64, by: f64| {
                let (dx, dy) = (bx - ax, by - ay);
                let s = (((x - ax) * dx + (y - ay) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
                (x - ax - s * dx).hypot(y - ay - s * dy)
            };
            seg(5.0, 5.0, 15.0, 5.0)
                .min(seg(15.0, 5.0, 15.0, 15.0))
                .min(seg(15.0, 15.0, 5.0, 15.0))
                .min(seg(5.0, 15.0, 5.0, 5.0))
        };
        let (mut floor, mut top, mut hole) = (0, 0, 0);
        for j in 0..80 {
            for i in 0..80 {
                let (x, y) = (x0 + (i as f64 + 0.5) * pixel, y1 - (j as f64 + 0.5) * pixel);
                let (sq, drill) = (to_square(x, y), (x - 17.0).hypot(y - 3.0));
                let z = |v: u16| z0 + (v as f64 - 1.0) * (z1 - z0) / 65534.0;
                let v = value(i, j);
                let margin = 0.05;
                if drill < 1.0 - margin {
                    assert_eq!(v, 0, "{caster} ({i}, {j}) in the hole");
                    hole += 1;
                } else if sq < 2.0 - margin && drill > 1.0 + margin {
                    assert!((z(v) + 2.0).abs() < 1e-3, "{caster} ({i}, {j}): {}", z(v));
                    floor += 1;
                } else if sq > 2.0 + margin && drill > 1.0 + margin {
                    assert!(z(v).abs() < 1e-3, "{caster} ({i}, {j}): {}", z(v));
                    top += 1;
                }
            }
        }
        assert!(
            floor > 1500 && top > 3000 && hole > 30,
            "{floor} {top} {hole}"
        );
    }
    // The top view's hit buffer, and another caster against it.
    let hits = d.join("hits.exr");
    let args = |caster: &'static str, extra: Vec<String>| -> Vec<String> {
        let mut v: Vec<String> = ["heightmap", "--gcode"].map(String::from).to_vec();
        v.push(job.display().to_string());
        v.push("--tools".into());
        v.push(tools.display().to_string());
        for x in [
            "--stock-box",
            "0,0,-5,20,20,0",
            "--pixel",
            "0.25",
            "--json",
            "--caster",
            caster,
        ] {
            v.push(x.into());
        }
        v.extend(extra);
        v
    };
    let a = args(
        "cpu-single",
        vec![
            "--precision".into(),
            "f64".into(),
            "--hits".into(),
            hits.display().to_string(),
        ],
    );
    run_ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let a = args(
        "cpu-packet",
        vec!["--reference".into(), hits.display().to_string()],
    );
    let j = last_json(&run_ok(&a.iter().map(String::as_str).collect::<Vec<_>>()));
    assert!(j["wrong_pixels"].as_u64().unwrap() <= 2, "{j}");
    // Against the tools' envelope, every pixel.
    let a = args("cpu-single", vec!["--truth".into(), "1".into()]);
    let j = last_json(&run_ok(&a.iter().map(String::as_str).collect::<Vec<_>>()));
    let t = &j["truth"];
    assert_eq!(t["wrong"], 0, "{t}");
    assert!(t["compared"].as_u64().unwrap() > 5000, "{t}");
    assert!(t["max_error_mm"].as_f64().unwrap() < 0.02, "{t}");
    let e = run_err(&["heightmap", "menger:1", "--truth", "1"]);
    assert!(e.contains("--truth compares with a machining job"), "{e}");
    let e = run_err(&["heightmap", "menger:1", "--eye", "1,1,1"]);
    assert!(e.contains("unknown option `--eye`"), "{e}");
    let e = run_err(&["heightmap", "menger:1", "--pixel", "0"]);
    assert!(e.contains("--pixel"), "{e}");
}

/// Regression: a part in millimetres rendered with no camera options gave a
/// black picture (the unit cube's benchmark camera sat inside it). A mesh
/// file, a stock with volumes and a scene file without a camera are now
/// framed: the part fills the picture, with the stock's faces and the
/// pocket's floor both seen.
#[test]
fn a_part_in_millimetres_is_framed_without_camera_options() {
    use grid::glam::DVec3;
    let d = tmp("framed");
    let stock = grid::Mesh::cuboid(
        DVec3::new(100.0, -40.0, 0.0),
        DVec3::new(303.0, 265.0, 12.0),
    );
    let pocket = grid::Mesh::cuboid(DVec3::new(150.0, 0.0, 6.0), DVec3::new(250.0, 200.0, 20.0));
    let (s, p) = (d.join("plate.stl"), d.join("pocket.stl"));
    std::fs::write(&s, grid::io::to_binary_stl(&stock)).unwrap();
    std::fs::write(&p, grid::io::to_binary_stl(&pocket)).unwrap();
    let scene = d.join("plate.toml");
    std::fs::write(
        &scene,
        "[stock]\nfile = \"plate.stl\"\n[[subtract]]\nfile = \"pocket.stl\"\n",
    )
    .unwrap();
    let (s, p, scene) = (
        s.to_str().unwrap(),
        p.to_str().unwrap(),
        scene.to_str().unwrap(),
    );
    for args in [
        vec!["render", s],
        vec!["render", "--stock", s, "--subtract", p],
        vec!["render", scene],
    ] {
        let mut a = args.clone();
        a.extend(["--size", "96x72", "--json"]);
        let j = last_json(&run_ok(&a));
        let hit = j["hit_pixels"].as_u64().unwrap();
        assert!(hit > 96 * 72 / 5, "{args:?}: {hit} pixels hit");
        assert!(hit < 96 * 72, "{args:?}: the part fills the whole picture");
        if args.len() > 2 {
            assert_eq!(j["structures"], 2, "{args:?}");
        }
    }
}

/// Input a new user can give by mistake, each once accepted, ignored,
/// crashing or eating the machine: now an error (exit 2) naming what is
/// wrong, before anything large is allocated.
#[test]
fn bad_input_is_a_clear_error_before_anything_is_allocated() {
    let d = tmp("bad-input");
    let file = |name: &str, text: &str| {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let stock = "[stock]\nbox = { min = [0, 0, 0], max = [1, 1, 1] }\n";
    let huge_camera = file(
        "huge.toml",
        &format!("{stock}[camera]\nwidth = 100000\nheight = 100000\n"),
    );
    let no_files = file(
        "nofiles.toml",
        &format!("{stock}[[subtract]]\nfiles = []\n"),
    );
    let shader = file("s.glsl", "void main() {}\n");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["render", "menger:1", "--frames", "5000000000"],
            "need 1 to 1000000",
        ),
        (vec!["render", "menger:7"], "level must be 0..=6"),
        (vec!["render", "drill:10000000"], "at most 200 000 holes"),
        (
            vec!["render", "menger:1", "--grid", "512,512,512"],
            "134217728 cells asked",
        ),
        (vec!["render", &huge_camera], "100000 x 100000 pixels"),
        (
            vec!["render", "menger:1", "--size", "100000x100000"],
            "8192 x 8192",
        ),
        (vec!["render", &no_files], "names no mesh"),
        (
            vec!["render", "menger:1", "--png", "-"],
            "not to standard output",
        ),
        (
            vec!["render", "menger:1", "--exr", "-"],
            "not to standard output",
        ),
        (
            vec!["render", "--stock", "a.stl", "--stock", "b.stl"],
            "`--stock` given twice",
        ),
        (
            vec!["render", "menger:1", "--memory-budget", "1000"],
            "--memory-budget is an option of the Vulkan casters",
        ),
        (
            vec!["render", "menger:1", "--device", "0"],
            "--device is an option",
        ),
        (
            vec!["render", "menger:1", "--workgroup", "64"],
            "--workgroup is an option",
        ),
        (
            vec!["render", "menger:1", "--set", "unknown=1"],
            "--set is an option",
        ),
        (
            vec!["render", "menger:1", "--distribution", "foo"],
            "--distribution is an option",
        ),
        (
            vec!["render", "menger:1", "--animate-from", "2"],
            "belongs to --animate",
        ),
        (
            vec![
                "render",
                "menger:1",
                "--animate",
                "1",
                "--animate-from",
                "99",
            ],
            "volumes are 1 to 3",
        ),
        (
            vec![
                "render",
                "menger:1",
                "--caster",
                "vk-single",
                "--animate",
                "1",
                "--memory-budget",
                "99999",
            ],
            "--animate's scene grows",
        ),
        (vec!["embed", &shader, "-o", &shader], "one of the inputs"),
        (vec!["embed", &shader, "--rust", "fn"], "Rust keyword"),
        (
            vec!["embed", &shader, "-I", "/no/such/folder"],
            "no such folder",
        ),
    ];
    for (args, needle) in cases {
        let out = xtask().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    assert_eq!(
        std::fs::read_to_string(&shader).unwrap(),
        "void main() {}\n"
    );
}

/// A missing mesh of a scene file was named three times ("X: …: X: …").
#[test]
fn an_error_names_its_file_and_cause_once() {
    let d = tmp("once");
    let scene = d.join("s.toml");
    std::fs::write(
        &scene,
        "[stock]\nbox = { min = [0, 0, 0], max = [1, 1, 1] }\n[[subtract]]\nfile = \"missing.stl\"\n",
    )
    .unwrap();
    let empty = d.join("empty.stl");
    std::fs::write(&empty, "solid e\nendsolid e\n").unwrap();
    for (args, needle) in [
        (vec!["render", scene.to_str().unwrap()], "missing.stl"),
        (
            vec!["render", empty.to_str().unwrap()],
            "no non-degenerate triangle",
        ),
    ] {
        let err = run_err(&args);
        assert_eq!(err.matches(needle).count(), 1, "{args:?}: {err}");
    }
}

/// A camera that sees nothing (inside the stock, or looking away) gave an
/// empty picture without a word.
#[test]
fn a_picture_without_a_hit_is_a_warning() {
    let out = xtask()
        .args(["render", "menger:0", "--size", "16x12"])
        .args(["--eye", "0.1,0.1,0.1", "--target", "0.2,0.2,0.2"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("warning: no pixel sees the part"), "{err}");
    assert!(err.contains("inside the stock's box"), "{err}");
    let ok = xtask()
        .args(["render", "menger:1", "--size", "16x12"])
        .output()
        .unwrap();
    assert!(!String::from_utf8_lossy(&ok.stderr).contains("no pixel"));
}

/// Beyond ~7e12 scene units f32 and adaptive gave an empty picture where
/// f64 had 119 hits: f32 is an error naming the reach, adaptive warns and
/// casts in f64.
#[test]
fn a_scene_beyond_f32_reach_is_refused_in_f32_and_cast_in_f64_by_adaptive() {
    let d = tmp("far");
    let scene = d.join("far.toml");
    std::fs::write(
        &scene,
        "[stock]\nbox = { min = [0, 0, 0], max = [1e13, 1e13, 1e13] }\n[[subtract]]\nbox = { min = [2e12, 2e12, 5e12], max = [6e12, 6e12, 2e13] }\n",
    )
    .unwrap();
    let s = scene.to_str().unwrap();
    let err = run_err(&["render", s, "--size", "32x24"]);
    assert!(err.contains("f32 casts are exact up to"), "{err}");
    let f64 = last_json(&run_ok(&[
        "render",
        s,
        "--size",
        "32x24",
        "--json",
        "--precision",
        "f64",
    ]));
    let out = xtask()
        .args([
            "render",
            s,
            "--size",
            "32x24",
            "--json",
            "--precision",
            "adaptive",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("adaptive casts every ray in f64"));
    let adaptive = last_json(&String::from_utf8_lossy(&out.stdout));
    assert!(f64["hit_pixels"].as_u64().unwrap() > 50);
    assert_eq!(adaptive["hit_pixels"], f64["hit_pixels"]);
}

/// A self-intersecting subtraction mesh was accepted without a word while
/// the casters disagreed on it.
#[test]
fn a_volume_that_overlaps_itself_is_a_warning() {
    use grid::glam::DVec3;
    let d = tmp("overlap");
    let mut twice = grid::Mesh::cuboid(DVec3::new(0.1, 0.1, 0.5), DVec3::new(0.6, 0.6, 1.5));
    let other = grid::Mesh::cuboid(DVec3::new(0.3, 0.3, 0.3), DVec3::new(0.8, 0.8, 1.5));
    twice.append(&other);
    std::fs::write(d.join("twice.stl"), grid::io::to_binary_stl(&twice)).unwrap();
    let scene = d.join("s.toml");
    std::fs::write(
        &scene,
        "[stock]\nbox = { min = [0, 0, 0], max = [1, 1, 1] }\n[[subtract]]\nfile = \"twice.stl\"\n",
    )
    .unwrap();
    let out = xtask()
        .args(["render", scene.to_str().unwrap(), "--size", "16x12"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("structure 1") && err.contains("overlaps itself"),
        "{err}"
    );
}

/// The build's scaling against threads and volumes, as the bench writes
/// it: a row per thread count up to the cores and per volume count, their
/// charts, and more volumes costing more references.
#[test]
fn bench_scaling_writes_build_against_threads_and_volumes() {
    let d = tmp("scaling");
    let out = xtask()
        .args([
            "bench",
            "--scaling",
            "--quick",
            "--out",
            d.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("scaling.json")).unwrap()).unwrap();
    let threads: Vec<u64> = j["by_threads"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["threads"].as_u64().unwrap())
        .collect();
    let cores = std::thread::available_parallelism().unwrap().get() as u64;
    assert_eq!(threads[0], 1);
    assert_eq!(*threads.last().unwrap(), cores);
    let vols = j["by_volumes"].as_array().unwrap();
    assert_eq!(vols.len(), 3);
    for w in vols.windows(2) {
        assert!(w[1]["structures"].as_u64() > w[0]["structures"].as_u64());
        assert!(w[1]["cell_refs"].as_u64() > w[0]["cell_refs"].as_u64());
    }
    for r in j["by_threads"].as_array().unwrap().iter().chain(vols) {
        assert!(r["build_ms"].as_f64().unwrap() > 0.0, "{r}");
    }
    for f in ["scaling.md", "build_vs_threads.svg", "build_vs_volumes.svg"] {
        assert!(std::fs::metadata(d.join(f)).unwrap().len() > 100, "{f}");
    }
    assert!(String::from_utf8_lossy(&out.stdout).contains("| `random:1000:1` |"));
}

/// The PNG at `path` as R, G, B bytes and its colour type.
fn read_png(path: &std::path::Path) -> (Vec<u8>, png::ColorType) {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (buf, info.color_type)
}

/// Renders the bracket job at 160×120 with cpu-single and `extra`; the
/// JSON summary.
fn render_bracket(extra: &[&str], png: &std::path::Path) -> serde_json::Value {
    let out = xtask()
        .args(["render", &example_job("bracket.toml"), "--size", "160x120"])
        .args(["--caster", "cpu-single", "--json", "--png"])
        .arg(png)
        .args(extra)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// `--color-by tool`, pixel by pixel against the hit buffer's structure
/// ids: each pixel is the gray picture's value times its structure's
/// colour (the stock's faces and the background gray); the bracket's
/// three tools show in three colours, the legend's.
#[test]
fn color_by_tool_is_the_gray_picture_times_each_structures_colour() {
    let d = tmp("color-by");
    let (gray_png, color_png, exr) = (d.join("g.png"), d.join("c.png"), d.join("h.exr"));
    render_bracket(&["--exr", exr.to_str().unwrap()], &gray_png);
    let v = render_bracket(&["--color-by", "tool"], &color_png);
    let (gray, gt) = read_png(&gray_png);
    let (color, ct) = read_png(&color_png);
    assert_eq!((gt, ct), (png::ColorType::Grayscale, png::ColorType::Rgb));
    let hits = grid::io::read_exr(&exr).unwrap();
    let c = &v["color_by"];
    assert_eq!(c["by"], "tool");
    let colors: Vec<[f32; 3]> = serde_json::from_value(c["colors"].clone()).unwrap();
    assert_eq!(colors.len() as u64, v["structures"].as_u64().unwrap());
    let legend: Vec<[f32; 3]> = c["legend"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| serde_json::from_value(e["rgb"].clone()).unwrap())
        .collect();
    assert_eq!(legend.len(), 3, "{}", c["legend"]);
    let mut seen = vec![0usize; legend.len()];
    for (i, &g) in gray.iter().enumerate() {
        let s = hits.structure[i];
        let rgb = colors.get(s as usize).copied().unwrap_or([1.0; 3]);
        let want = rgb.map(|x| (f32::from(g) * x).round() as u8);
        assert_eq!(color[3 * i..3 * i + 3], want, "pixel {i}, structure {s}");
        if let Some(k) = legend.iter().position(|&l| l == rgb && s != 0) {
            seen[k] += 1;
        }
        if s == 0 || s == u32::MAX {
            assert_eq!(want, [g, g, g]);
        }
    }
    assert!(seen.iter().all(|&n| n > 0), "pixels of each tool: {seen:?}");
}

/// `--pick` names the move that cut the point it sees: its structure is
/// the hit buffer's there, the volume's label names the same first line
/// and tool, and the point lies within the tool's radius of the move (the
/// bracket's tools are 6, 4 and 6 mm across); the stock's face names no
/// line, and a miss says so.
#[test]
fn pick_names_the_move_that_cut_the_point() {
    let d = tmp("pick");
    let exr = d.join("h.exr");
    // A volume a line, as `--pick` takes the job.
    render_bracket(
        &["--merge", "lines", "--exr", exr.to_str().unwrap()],
        &d.join("g.png"),
    );
    let hits = grid::io::read_exr(&exr).unwrap();
    let w = hits.width as usize;
    let at = |want: &dyn Fn(u32) -> bool| {
        let i = hits.structure.iter().position(|&s| want(s)).unwrap();
        ((i % w) as u32, (i / w) as u32)
    };
    let picks = [
        at(&|s| s != 0 && s != u32::MAX),
        at(&|s| s == 0),
        at(&|s| s == u32::MAX),
    ];
    for (k, (x, y)) in picks.into_iter().enumerate() {
        let v = render_bracket(&["--pick", &format!("{x},{y}")], &d.join("p.png"));
        let p = &v["pick"];
        let i = y as usize * w + x as usize;
        match k {
            0 => {
                assert_eq!(
                    p["structure"].as_u64().unwrap(),
                    u64::from(hits.structure[i])
                );
                let (line, tool) = (&p["lines"][0], &p["tool"]);
                let label = p["name"].as_str().unwrap();
                assert!(label.ends_with(&format!(":{line} T{tool}")), "{p}");
                let f = |k: &str| -> [f64; 3] { serde_json::from_value(p[k].clone()).unwrap() };
                let (a, b, q) = (f("from"), f("to"), f("point"));
                // The XY distance from the point to the move.
                let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                let len2 = dx * dx + dy * dy;
                let t = if len2 > 0.0 {
                    (((q[0] - a[0]) * dx + (q[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let dist = (q[0] - a[0] - t * dx).hypot(q[1] - a[1] - t * dy);
                assert!(dist <= 3.0 + 0.05, "{dist} mm from the move: {p}");
                assert!(["rapid", "feed", "arc"].contains(&p["move"].as_str().unwrap()));
            }
            1 => {
                assert_eq!(p["structure"], 0);
                assert!(p.get("lines").is_none(), "{p}");
            }
            _ => assert_eq!(p["hit"], false),
        }
    }
}

/// `--color-by` and `--pick` refuse what they cannot do, naming it.
#[test]
fn color_by_and_pick_refuse_what_they_cannot_do() {
    let d = tmp("color-refuse");
    let png = d.join("x.png");
    let cases: [(&[&str], &str); 5] = [
        (&["--color-by", "tool"], "no machining job"),
        (&["--color-by", "blue"], "expected one of volume, tool"),
        (&["--pick", "1000,1"], "outside the 64x48 picture"),
        (&["--pick", "3"], "expected a pixel as X,Y"),
        (
            &["--color-by", "volume", "--animate", "1"],
            "does not go with --animate",
        ),
    ];
    for (extra, want) in cases {
        let out = xtask()
            .args(["render", "menger:1", "--size", "64x48", "--png"])
            .arg(&png)
            .args(extra)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(want),
            "{extra:?}: {err}"
        );
    }
    let out = xtask()
        .args([
            "render",
            "menger:1",
            "--size",
            "64x48",
            "--color-by",
            "volume",
        ])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("give --png FILE"));
    // Any scene's volumes: every hit of a volume coloured, none gray.
    let out = xtask()
        .args([
            "render",
            "menger:1",
            "--size",
            "64x48",
            "--color-by",
            "volume",
            "--png",
        ])
        .arg(&png)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (rgb, ct) = read_png(&png);
    assert_eq!(ct, png::ColorType::Rgb);
    assert!(rgb.chunks(3).any(|p| p[0] != p[1] || p[1] != p[2]));
}

/// Writes the box `lo`–`hi` as an ASCII STL at `path`.
fn box_stl(path: &std::path::Path, lo: [f64; 3], hi: [f64; 3]) {
    let m = grid::Mesh::cuboid(lo.into(), hi.into());
    std::fs::write(path, grid::io::to_ascii_stl(&m)).unwrap();
}

/// `--design`: a 10 mm cube with a 6 × 6 pocket 5 deep, against a
/// design whose top is at 5.5: the pocket's floor (z = 5) is a 0.5 gouge,
/// the stock's top (z = 10) 4.5 of excess, the sides below 5.5 on the
/// design. The JSON's extremes are those, at points of those faces; the
/// PNG's red and blue pixels are the ones counted; a sample of pixels
/// equals the brute force bitwise; `--pick` at the gouge says so.
#[test]
fn design_deviation_finds_the_gouge_and_the_excess_where_they_are() {
    let d = tmp("design");
    let (stock, pocket, design) = (d.join("s.stl"), d.join("p.stl"), d.join("d.stl"));
    box_stl(&stock, [0.0; 3], [10.0; 3]);
    box_stl(&pocket, [2.0, 2.0, 5.0], [8.0, 8.0, 11.0]);
    box_stl(&design, [0.0; 3], [10.0, 10.0, 5.5]);
    let png = d.join("dev.png");
    let run_with = |caster: &str, extra: &[&str]| -> serde_json::Value {
        let out = xtask()
            .arg("render")
            .arg("--stock")
            .arg(&stock)
            .arg("--subtract")
            .arg(&pocket)
            .args(["--size", "160x120", "--eye", "9,-2,24", "--target", "5,5,5"])
            .args(["--caster", caster, "--json", "--design"])
            .arg(&design)
            .args(extra)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let run = |extra: &[&str]| run_with("cpu-single", extra);
    let v = run(&["--png", png.to_str().unwrap(), "--design-check", "400"]);
    let dev = &v["deviation"];
    assert_eq!(dev["on"], "host");
    // A Vulkan caster finds the nearest triangles on the device: each
    // sampled pixel the brute force's; the extremes and counts those of
    // the host (the two casts' hit distances differ by rounding).
    let vk = run_with("vk-single", &["--design-check", "400"]);
    let on = &vk["deviation"];
    assert!(on["on"] != "host" && on["upload_ms"].is_number(), "{on}");
    assert_eq!(on["check"]["equal"], 400, "{on}");
    for k in ["gouge", "excess"] {
        let (a, b) = (&on[k]["distance"], &dev[k]["distance"]);
        assert!(
            (a.as_f64().unwrap() - b.as_f64().unwrap()).abs() < 1e-5,
            "{k}: {on}"
        );
    }
    for k in ["gouge", "excess", "within"] {
        let (a, b) = (&on["pixels"][k], &dev["pixels"][k]);
        assert!(
            a.as_i64().unwrap().abs_diff(b.as_i64().unwrap()) <= 5,
            "{k}: {on}"
        );
    }
    assert_eq!(
        v["color_by"]["by"], "deviation",
        "--design alone colours by it"
    );
    assert_eq!(dev["triangles"], 12);
    let near = |x: &serde_json::Value, want: f64| (x.as_f64().unwrap() - want).abs() < 1e-4;
    let (g, e) = (&dev["gouge"], &dev["excess"]);
    assert!(
        near(&g["distance"], 0.5) && near(&g["point"][2], 5.0),
        "{g}"
    );
    assert!(
        near(&e["distance"], 4.5) && near(&e["point"][2], 10.0),
        "{e}"
    );
    let check = &dev["check"];
    assert_eq!(check["pixels"], 400);
    assert_eq!(check["equal"], 400, "{check}");
    let counts = &dev["pixels"];
    let n = |k: &str| counts[k].as_u64().unwrap() as usize;
    assert!(
        n("gouge") > 50 && n("excess") > 1000 && n("within") > 100,
        "{counts}"
    );
    assert_eq!(
        n("gouge") + n("excess") + n("within"),
        v["hit_pixels"].as_u64().unwrap() as usize
    );
    // The picture: red where gouged, blue where in excess, gray else.
    let (rgb, _) = read_png(&png);
    let (mut red, mut blue) = (0, 0);
    for p in rgb.chunks(3) {
        if p[0] > p[2] {
            red += 1;
        } else if p[2] > p[0] {
            blue += 1;
        }
    }
    // A pixel shaded almost black shows no colour: a few fewer than counted.
    assert!(
        red <= n("gouge") && red * 10 >= n("gouge") * 9,
        "{red} red, {counts}"
    );
    assert!(
        blue <= n("excess") && blue * 10 >= n("excess") * 9,
        "{blue} blue, {counts}"
    );
    // Picking the gouge's pixel: the pocket's floor, 0.5 deep.
    let (x, y) = (&g["pixel"][0], &g["pixel"][1]);
    let p = run(&["--pick", &format!("{x},{y}")]);
    assert_eq!(p["pick"]["structure"], 1, "{}", p["pick"]);
    assert!(near(&p["pick"]["deviation"], -0.5), "{}", p["pick"]);
    // Refusals, each naming what is wrong.
    let open = d.join("open.stl");
    let full = std::fs::read_to_string(&design).unwrap();
    let facet = full.find("facet").unwrap();
    let end = full[facet..].find("endfacet").unwrap() + facet + "endfacet".len();
    std::fs::write(&open, format!("{}{}", &full[..facet], &full[end..])).unwrap();
    let cases: [(Vec<&str>, &str); 4] = [
        (vec!["--color-by", "deviation"], "give --design PART"),
        (vec!["--band", "0.1"], "belongs to --design"),
        (
            vec!["--design", open.to_str().unwrap(), "--json"],
            "must be a closed",
        ),
        (
            vec![
                "--design",
                design.to_str().unwrap(),
                "--band",
                "-1",
                "--json",
            ],
            "--band -1",
        ),
    ];
    let x = d.join("x.png");
    for (extra, want) in cases {
        let base = [
            "render",
            "menger:1",
            "--size",
            "64x48",
            "--png",
            x.to_str().unwrap(),
        ];
        let err = run_err(&[&base[..], &extra].concat());
        assert!(err.contains(want), "{extra:?}: {err}");
    }
}

/// `--goto`: each jump along `scenes/jobs/zigzag.nc` (240 moves: more
/// volumes than a recorded delta holds) lands on the volumes of its line
/// (all of them at `end`), forward by redoing and back by undoing the
/// recorded merges, a frame after each; nonsense is refused.
#[test]
fn goto_jumps_along_a_job_by_its_recorded_merges() {
    let (prog, tools) = (example_job("zigzag.nc"), example_job("tools.toml"));
    let job = ["--gcode", prog.as_str(), "--tools", tools.as_str()];
    let base = [
        &["render"][..],
        &job[..],
        &["--size", "64x48", "--caster", "cpu-single", "--json"],
    ]
    .concat();
    // The finished job by lines, as `--goto` takes it.
    let whole = last_json(&run_ok(&[&base[..], &["--merge", "lines"]].concat()));
    let total = whole["volumes"].as_u64().unwrap();
    assert!(total > 200, "{whole}");
    let rows = json_lines(&run_ok(&[&base[..], &["--goto", "10,end,150,0"]].concat()));
    assert_eq!(rows.len(), 5, "four jumps and the summary");
    let v: Vec<u64> = rows[..4]
        .iter()
        .map(|r| r["volumes"].as_u64().unwrap())
        .collect();
    assert_eq!(v[1], total, "end: every volume");
    assert!(v[0] < v[2] && v[2] < v[1] && v[3] == 0, "{v:?}");
    let how: Vec<&str> = rows[..4]
        .iter()
        .map(|r| r["how"].as_str().unwrap())
        .collect();
    assert!(
        how[1].contains("redone") && how[2].contains("undone"),
        "{how:?}"
    );
    assert!(
        how[3].contains("undone") && !how[3].contains("merged"),
        "{how:?}"
    );
    for r in &rows[..4] {
        let (frame, flat) = (r["frame_ms"].as_f64().unwrap(), r["flat_ms"].as_f64());
        assert!(frame > 0.0 && flat.is_some_and(|f| f <= frame), "{r}");
    }
    assert_eq!(rows[4]["jumps"], 4);
    for (extra, want) in [
        (vec!["menger:1", "--goto", "3"], "machining job"),
        (
            [&job[..], &["--goto", "3,x"]].concat(),
            "expected program lines",
        ),
        ([&job[..], &["--goto", "120%"]].concat(), "from 0 to 100"),
        (
            [&job[..], &["--goto", "3", "--animate", "1"]].concat(),
            "give one",
        ),
    ] {
        let err = run_err(&[&["render"][..], &extra].concat());
        assert!(err.contains(want), "{extra:?}: {err}");
    }
}
