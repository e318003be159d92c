//! `cargo xtask`: the project's command line.
//!
//! Commands: `render` (cast a scene to PNG / EXR / JSON), `view` (the
//! interactive viewer), `compare` (the accuracy measure between two hit
//! buffers), `embed` (shader flattening), `bench`, `devices`, `stress`
//! (the numerical stress suite on this machine's casters), `test` (the
//! whole suite with its system packages).
//! Run `cargo xtask help`.

mod args;
mod bench;
mod casters;
mod color;
mod compare;
mod deviation;
mod devices;
mod embed;
mod heightmap;
mod job;
mod pick;
mod progress;
mod render;
mod scaling;
mod stress;
mod test;
mod view;
mod world;

use anyhow::Result;

const USAGE: &str = "\
usage: cargo xtask <command> [options]

commands:
  render [SCENE] [--stock FILE --subtract FILE...] [options]
      Casts SCENE (a generator such as menger:5, drill:1000, random:500:7,
      menger-flush:3, a scene file .toml, or a mesh file used as the stock;
      default menger:4) and writes the picture and hit buffer.
      --gcode JOB --tools TABLE
                             a machining job as the scene: the program's
                             moves swept by its tools (TABLE: .toml, or
                             LinuxCNC .tbl with --tbl-units mm|in); the
                             stock --stock-box x0,y0,z0,x1,y1,z1 (mm),
                             --stock FILE, or the toolpath's box below Z 0;
                             --tolerance MM (default 0.01) for arcs and
                             round tools; the camera frames the stock
                             (Z up). --json adds moves, volumes,
                             program_lines, moves_skipped, moves_merged,
                             gcode_ms, sweep_ms
      --merge layers|lines   a flat end mill's moves at one height one
                             volume (layers: the finished part, the
                             default), or a volume a line at most (lines:
                             what --goto, --animate, --pick and --color-by
                             line need, and take by default)
      --caster NAME          caster (default cpu-single; vk-* on the GPU); --list-casters
                             names them with what each can do (counting, adaptive)
      --precision f32|f64|adaptive
                             arithmetic precision (default f32); adaptive casts
                             in f32 and recasts near-tied rays in f64
      --size WxH             image size (default 1024x768)
      --eye x,y,z --target x,y,z --up x,y,z --fovy DEG --near N --far F
      --ortho H              orthographic view H scene units high (parallel
                             rays; t from each pixel's point of the view
                             plane, z = t)
      --grid NX,NY,NZ|auto   grid resolution (default auto)
      --packet N             packet side of cpu-packet (default 8)
      --triangle-test auto|watertight|moller-trumbore
                             ray-triangle test of the counting casters
                             (auto: Moller-Trumbore in vk-single's
                             adaptive f32 pass, watertight elsewhere)
      --png FILE --exr FILE  outputs (8-bit sRGB PNG, OpenEXR hit buffer)
      --color-by volume|tool|line|operation|rapid|deviation
                             the PNG in colour by what made each surface: its
                             volume, or a machining job's tool, program line
                             (blue first, red last), operation (the program's
                             comment lines) or rapid (faces a G0 cut, red); the
                             stock's faces stay gray; --json adds color_by
                             (by, legend, colors: one [r, g, b] a structure)
      --design PART          compare with the design PART (a closed mesh in the
                             scene's units): each visible point's signed
                             distance to it; the PNG by --color-by deviation
                             (the default with --design): gouges (inside the
                             design) red, excess blue, within --band (default
                             0.05) neutral, full colour from --deviation-range
                             (default 1); --json adds deviation (largest gouge
                             and excess, their pixels and points, pixel
                             counts, times); --design-check N compares N
                             pixels with a brute force over every triangle
      --pick X,Y             what made the surface pixel X,Y sees (column, row
                             from the top left): the point, the structure, for
                             a job's volume its lines, tool, move kind,
                             operation and the move's ends (pick in --json)
      --goto L1,L2,...       a machining job's playback jumps (program lines,
                             P% or end), as the viewer makes them: each line
                             reached by undoing or redoing the recorded merges,
                             then a frame; a line each (with --json: line,
                             volumes, how, update_ms, frame_ms, jump_ms), then
                             the median and slowest
      --frames N             cast N times, report the median (default 1)
      --warmup-ms MS         Vulkan casters with --frames N > 1: untimed frames
                             first, one at least and as many as fill MS
                             (default 250: clocks up after pipeline compiles)
      --threads N            worker threads (default: all cores)
      --reference exact|cpu-oracle|FILE.exr
                             count wrong pixels against a reference (exact:
                             analytic for Menger scenes, else the oracle);
                             --json lists the first 16 as wrong_at [x, y]
      --json                 print one JSON object with the measurements
      --stats                add the counting casters' work per ray (cells,
                             references, tests, secondary rays) to --json;
                             with vk-single also counted on the device by the
                             instrumented build (gpu_stats_per_ray; where the
                             device has VK_KHR_shader_clock also subgroup
                             clock ticks per ray: clock_ray, clock_walk,
                             clock_parts, clock_cells); with
                             --precision adaptive the recast rays' own work
                             in f32 and f64 (adaptive_stats)
      Vulkan casters (vk-single, vk-cell, vk-packet, vk-nearest, vk-gradient,
      vk-camera, vk-selftest) also take (with a CPU caster these options
      are an error, not ignored):
      --device INDEX|NAME    the device (default: a discrete GPU first)
      --devices all|N|LIST   several devices casting one frame (N: N drivers on
                             the default device); --distribution sort-first|
                             sort-last (default: sort-last when the scene does
                             not fit one device or --memory-budget is given)
      --workgroup XxY        work-group size in pixels (default 8x8)
      --memory-budget BYTES  out-of-core: split the grid into parts of at most
                             BYTES each (default: what one binding allows)
      --animate N            replay the scene: add its volumes N at a time to a
                             live GPU scene (CPU casters: the grid renewed)
                             and cast after each batch (JSON
                             lines); --animate-volumes K stops after K volumes,
                             --animate-from F starts with volumes 1..F in place
                             (a machining job's lines name the program line
                             reached: line)
      --no-readback          keep each frame on the device, as the viewer does
                             (recast lists made there; frame_ms without the
                             read-back; the answers read once at the end)
      --set KEY=VALUE        any driver setting (precision, workgroup, caster,
                             device, memory-budget, max-binding,
                             triangle-test, validation, list-spread,
                             adaptive=inline|recast, ballot=on|off,
                             joined=on|off: out-of-core parts in one pass,
                             scatter=on|off|auto: a live update in one
                             dispatch, auto: beside a GPU, staging-chunk=BYTES:
                             the most one staging copy of an upload carries,
                             host-writes=on|off: uploads written in place
                             where the device's memory is the host's,
                             update-points=N|auto: the fewest references
                             of a live update's cells worth a task on
                             another core, 0: one thread)
      --pipeline-stats       the driver's statistics of the main pass's pipeline
                             (registers, spills: VK_KHR_pipeline_executable_
                             properties) as pipeline_stats in --json
      --present              also time the viewer's presentation of the frame
                             off screen (device shading, overlay pass):
                             present_ms in --json
  heightmap [SCENE | --gcode JOB --tools TABLE ...] [--pixel MM] --exr FILE --png FILE
      The stock's top view, orthographic (looking down -Z, rows +Y first):
      each pixel's height z = eye.z - t of the visible surface. --pixel MM
      the side of a pixel (default: 1024 pixels along the stock's longer
      side). --exr: channels height (f32, NaN where no material is left
      under the pixel) and structure (the volume that cut it, 0 the
      stock's face). --png: 16 bits, 0 no material, else 1 + (z - z0) /
      (z1 - z0) * 65534 with z0, z1 the stock's bottom and top (tEXt chunks
      subcast:z0, subcast:z1, subcast:pixel, subcast:x0, subcast:y1).
      --hits FILE.exr the top view's hit buffer (render's --exr), to
      compare with --reference. --truth N (a machining job): every N-th
      pixel's height against the tools' analytic envelope along the moves
      (gcode_job::Envelope), pixels within 0.05 mm of a wall left out;
      --json adds truth {stride, compared, near_walls, wrong (off by more
      than twice the tolerance), wrong_fraction, max_error_mm, wrong_at, ms}. Takes render's scene, grid, caster,
      precision, --frames and --reference options; --json adds heightmap
      {pixel, x0, y1, z0, z1, height_min, height_max, no_material_pixels}.
  compare TEST.exr REF.exr [--precision f32|f64] [--scene SCENE [camera options]]
      Wrong pixels of TEST against REF (hit/miss or depth beyond the derived
      tolerance of the precision, default f32); with --scene, grazing pixels
      of that scene and camera are found and reported separately; --json
      lists the first 16 wrong pixels as wrong_at [x, y].
  embed ROOT [-I DIR]... [-o OUT] [--rust NAME] [--base DIR]
      Flattens a shader source: includes inlined, #line markers, other
      directives kept; writes the text, or with --rust a Rust file with
      `pub const NAME: &str`; lists the files read on stderr.
  bench [--quick] [--scene S]... [--caster C]... [--precision P]... [--frames N] [--size WxH] [--out DIR]
      Every scene x caster x precision: build, frame time (median, min),
      rays/s, memory, wrong and grazing pixels against the exact reference,
      update times (grid add_volume vs BVH insert/rebuild); writes
      target/bench/results.json, results.md, time_vs_error.svg,
      time_vs_volumes.svg, and bench/RESULTS.md on a full unfiltered run.
      --scaling instead: the build (classification + flattening) of
      menger:5 on 1, 2, 4, 8, 16 threads (up to the cores) and of
      random:N:1 for 1 000 ... 112 000 volumes on every core (--quick:
      menger:3, 100 ... 1 000); writes scaling.json, scaling.md,
      build_vs_threads.svg, build_vs_volumes.svg.
  view [SCENE | --stock FILE --subtract FILE...] [options]
      The interactive viewer: a window showing the cast (Vulkan presentation
      on the same device; CPU casters' images uploaded to it). Mouse: left
      drag orbits, right/middle or shift-left drag pans, wheel zooms. Keys:
      C / shift-C caster, P precision (f32, f64, adaptive), R reset camera,
      S screenshot, O text overlay, T tool overlay, Q / Esc quit. Console
      commands on stdin (type help). Casts only when something changed.
      --size WxH (window, default 1280x800), camera options and --grid as
      render; --caster, --precision, --device, --workgroup, --memory-budget,
      --set KEY=VALUE, --threads. Default caster: vk-single on a GPU,
      cpu-single when the only Vulkan device is a CPU one; without a usable
      Vulkan device, cpu-single's image drawn in software. --overlay FILE
      (a mesh drawn into the cast, depth-tested; default: the last added
      volume), --animate N (start with the stock, add N volumes per frame),
      --color-by KIND and --design PART (as render's; console: color-by
      KIND|off); a left
      click (console: pick X Y) prints what made the surface under it, as
      render --pick; a machining job plays by program line (console: goto
      LINE|P%|end, step [N], play, pause, speed N|real: moves a second or
      the feed rates' real time; the overlay shows the line and its
      neighbours, the tool is drawn where the program is; jumps undo or
      redo the recorded merges, no replay); --no-text, --validation (the Vulkan
      validation layer).
  Limits (checked before anything is allocated; beyond them an error):
      input files 2 GiB; images 8192 x 8192 pixels (command line, scene
      file or EXR read); grids 2^26 cells; menger:6, drill:200000,
      random:250000; --frames 1000000; shader includes 64 deep and
      262144 lines flattened. An option given twice is an error (--set,
      --subtract, -I repeat). Outputs are written beside their target and
      renamed into place, so an interrupted run leaves the old file.
  stress [--caster NAME...] [--case WORD...] [--list] [--json] [--on-device]
      The numerical stress suite (rays through vertices and edges, face
      planes, coplanar and shared faces, far and scaled scenes, thin volumes,
      slivers, cameras inside, seeded random boxes; 40x30 each) against the
      exact reference: every counting caster (CPU ones and, where a Vulkan
      device opens, vk-single, vk-cell, vk-packet) in f64, f32 and adaptive,
      one row per case, caster and run with its wrong pixels and the bound
      it is held to (f64 and adaptive: 0). Fails when a row is over.
      --case keeps cases whose name holds a word; --list names them;
      --on-device lists the recast rays on the device (the viewer's path);
      --device, --set KEY=VALUE and --threads as render.
  test [--no-install] [CARGO TEST ARGS...]
      The whole test suite: installs the Debian packages the Vulkan and
      viewer tests need where it may (root with apt-get; else it prints the
      command and stops; --no-install only checks), then runs
      `cargo test --workspace` with the remaining arguments.
  devices [--json]           the Vulkan devices, in the order casters choose them
  help                       this text
";

/// When the command started (its first line): `render --json`'s
/// `picture_ms` counts from here.
static STARTED: std::sync::OnceLock<std::time::Instant> = std::sync::OnceLock::new();

/// [`STARTED`] (now, where `main` did not set it: tests).
pub fn started() -> std::time::Instant {
    *STARTED.get_or_init(std::time::Instant::now)
}

fn main() {
    started();
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let result: Result<()> = match argv.first().map(String::as_str) {
        Some("render") => render::run(&argv[1..]),
        Some("heightmap") => heightmap::run(&argv[1..]),
        Some("compare") => compare::run(&argv[1..]),
        Some("embed") => embed::run(&argv[1..]),
        Some("bench") => bench::run(&argv[1..]),
        Some("devices") => devices::run(&argv[1..]),
        Some("stress") => stress::run(&argv[1..]),
        Some("view") => view::run(&argv[1..]),
        Some("test") => test::run(&argv[1..]),
        None | Some("help") | Some("--help") | Some("-h") => {
            print!("{USAGE}");
            Ok(())
        }
        Some(other) => Err(anyhow::anyhow!("unknown command `{other}`\n\n{USAGE}")),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(2);
    }
}
