//! `cargo xtask render`.

use crate::args::{self, Args, Arity};
use crate::progress::Progress;
use anyhow::{bail, Context, Result};
use classify::ClassifiedGrid;
use grid::glam::DVec3;
use grid::{generate, io, Camera, Cover, GridBuilder, Precision, PrecisionMode, Resolution, Scene};
use std::path::Path;
use std::time::Instant;

const FLAGS: &[(&str, Arity)] = &[
    ("caster", Arity::One),
    ("precision", Arity::One),
    ("png", Arity::One),
    ("exr", Arity::One),
    ("frames", Arity::One),
    ("warmup-ms", Arity::One),
    ("threads", Arity::One),
    ("list-casters", Arity::Switch),
    ("reference", Arity::One),
    ("packet", Arity::One),
    ("triangle-test", Arity::One),
    ("json", Arity::Switch),
    ("device", Arity::One),
    ("workgroup", Arity::One),
    ("set", Arity::Many),
    ("memory-budget", Arity::One),
    ("animate", Arity::One),
    ("goto", Arity::One),
    ("animate-volumes", Arity::One),
    ("animate-from", Arity::One),
    ("stats", Arity::Switch),
    ("no-readback", Arity::Switch),
    ("devices", Arity::One),
    ("distribution", Arity::One),
    ("present", Arity::Switch),
    ("pipeline-stats", Arity::Switch),
    ("color-by", Arity::One),
    ("pick", Arity::One),
];

/// The default scene when none is given.
pub const DEFAULT_SCENE: &str = "menger:4";

/// Loads the scene named by the positional argument, by `--stock` /
/// `--subtract`, or by `--gcode` / `--tools`.
pub fn load_scene(a: &Args) -> Result<Scene> {
    Ok(load_scene_job(a)?.0)
}

/// [`load_scene`], with what `--json` reports of a machining job (its
/// moves merged as the command needs: [`crate::job::merge_for`]).
pub fn load_scene_job(a: &Args) -> Result<(Scene, Option<crate::job::JobInfo>)> {
    load_scene_job_as(a, crate::job::merge_for(a)?)
}

/// [`load_scene_job`] with a job's moves merged as `merge` says.
pub fn load_scene_job_as(
    a: &Args,
    merge: gcode_job::Merge,
) -> Result<(Scene, Option<crate::job::JobInfo>)> {
    if let Some((scene, info)) = crate::job::load(a, merge)? {
        return Ok((scene, Some(info)));
    }
    let mut scene = load_mesh_scene(a)?;
    if let Some(spec) = scene.job.take() {
        let (scene, info) =
            crate::job::sweep_into(&spec, crate::job::Start::Scene(Box::new(scene)), merge)?;
        return Ok((scene, Some(info)));
    }
    if a.has("merge") {
        bail!("--merge is how a machining job's moves make volumes: this scene has no job (--gcode, or a scene file's [job])");
    }
    Ok((scene, None))
}

fn load_mesh_scene(a: &Args) -> Result<Scene> {
    let stock = a.get("stock");
    let subtract = a.all("subtract");
    if a.positional.len() > 1 {
        bail!("more than one scene given: {:?}", a.positional);
    }
    let spec = a.positional.first().map(String::as_str);
    if let Some(stock) = stock {
        if spec.is_some() {
            bail!("give either a SCENE or --stock/--subtract, not both");
        }
        let p = Progress::new("loading meshes");
        let mesh = io::load_mesh(Path::new(stock))?;
        let mut scene = Scene::new(
            Path::new(stock)
                .file_stem()
                .map_or("scene".into(), |s| s.to_string_lossy().into_owned()),
            mesh,
            stock,
        )?;
        for (k, f) in subtract.iter().enumerate() {
            scene.add_volume(io::load_mesh(Path::new(f))?, f)?;
            p.update((k + 1) as f64 / subtract.len() as f64);
        }
        p.finish();
        scene.camera = Some(Camera::fitting(&scene.bounds()));
        return Ok(scene);
    }
    if !subtract.is_empty() {
        bail!("--subtract needs --stock");
    }
    let spec = spec.unwrap_or(DEFAULT_SCENE);
    if generate::is_generator_spec(spec) {
        return Ok(generate::generate(spec)?);
    }
    let path = Path::new(spec);
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("toml"))
    {
        let p = Progress::new("loading scene");
        let s = io::load_scene_file(path, &|d, n| p.update(d as f64 / n as f64))?;
        p.finish();
        return Ok(s);
    }
    if path.exists() {
        let mesh = io::load_mesh(path)?;
        let mut scene = Scene::new(spec, mesh, spec)?;
        // A user's part, in its own units: framed.
        scene.camera = Some(Camera::fitting(&scene.bounds()));
        return Ok(scene);
    }
    bail!("`{spec}` is neither a generator (menger:L, menger-flush:L, drill:N, random:N:SEED) nor an existing file")
}

/// The camera: the scene's (or docs/CONVENTIONS.md's default) with command-line
/// overrides.
pub fn camera(a: &Args, scene: &Scene) -> Result<Camera> {
    let mut c = scene.camera.unwrap_or_default();
    if let Some(s) = a.get("size") {
        (c.width, c.height) = args::size(s)?;
    }
    for (name, dst) in [
        ("eye", &mut c.eye),
        ("target", &mut c.target),
        ("up", &mut c.up),
    ] {
        if let Some(v) = a.get(name) {
            *dst = DVec3::from_array(args::vec3(name, v)?);
        }
    }
    if let Some(f) = a.parse_opt::<f64>("fovy")? {
        c.fovy_deg = f;
    }
    if let Some(n) = a.parse_opt::<f64>("near")? {
        c.near = n;
    }
    if let Some(f) = a.parse_opt::<f64>("far")? {
        c.far = f;
    }
    if let Some(h) = a.parse_opt::<f64>("ortho")? {
        c.ortho = Some(h);
    }
    c.validate()?;
    Ok(c)
}

/// Parses `--grid NX,NY,NZ|auto`.
pub fn resolution(a: &Args, scene: &Scene) -> Result<Resolution> {
    Ok(match a.get("grid") {
        None => scene.resolution.map_or(Resolution::Auto, Resolution::Fixed),
        Some("auto") => Resolution::Auto,
        Some(s) => {
            let p: Vec<&str> = s.split(',').collect();
            let d: Vec<u32> = p
                .iter()
                .map(|x| x.trim().parse::<u32>())
                .collect::<Result<_, _>>()
                .with_context(|| format!("--grid {s}: expected NX,NY,NZ or auto"))?;
            if d.len() != 3 {
                bail!("--grid {s}: expected NX,NY,NZ or auto");
            }
            Resolution::Fixed([d[0], d[1], d[2]])
        }
    })
}

/// A description of this machine's CPU for the `device` field.
pub fn cpu_device(threads: usize) -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, m)| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    format!("cpu: {model} ({threads} threads)")
}

/// Peak resident set size of this process in bytes (Linux), if known.
pub fn peak_rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let l = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = l.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Milliseconds since `t`.
pub fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// The median (sorts `v`; 0 when empty).
pub fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// The Vulkan casters' untimed warm-up with `--frames N > 1`: one frame,
/// then ms of frames after it (`--warmup-ms`).
const DEFAULT_WARMUP_MS: f64 = 250.0;
/// Flags only a Vulkan caster reads.
const VULKAN_ONLY_FLAGS: [&str; 6] = [
    "device",
    "devices",
    "workgroup",
    "memory-budget",
    "set",
    "distribution",
];
/// The most frames `--frames` may ask.
const MAX_FRAMES: usize = 1_000_000;
/// The most warm-up frames, whatever `--warmup-ms` asks.
const MAX_WARMUP_FRAMES: usize = 1000;

/// Warns of every structure whose mesh overlaps itself (found by the
/// classification): the counting casters count its layers, not their
/// union.
fn warn_self_overlapping(scene: &Scene, cg: &ClassifiedGrid) {
    for &id in cg.self_overlapping() {
        eprintln!(
            "warning: structure {id} (`{}`) overlaps itself: the counting casters count its layers, not their union, and may disagree where it does; split it into volumes that do not",
            scene.structures()[id as usize].name
        );
    }
}

/// Runs `render`.
pub fn run(argv: &[String]) -> Result<()> {
    run_as(argv, Output::Render)
}

/// What a cast is written as.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Output {
    /// `render`: the camera's picture (`--png`) and hit buffer (`--exr`).
    Render,
    /// `heightmap`: the stock's orthographic top view as heights
    /// ([`crate::heightmap::TopView`]).
    Heightmap,
}

/// `render`, or with [`Output::Heightmap`] the `heightmap` command.
pub fn run_as(argv: &[String], output: Output) -> Result<()> {
    let Some(mut req) = parse(argv, output)? else {
        return Ok(());
    };
    // One device for a picture: it opens while the scene loads, and
    // builds the pipelines of the first frame while the scene builds (the
    // driver's start, the device's creation and the shaders' compilation
    // are a share of the first picture). The pipelines wait for the load:
    // the precision may change with the scene's reach, and the adaptive
    // pass's triangle test with its volumes' facets.
    let plain = !req.a.has("animate") && !req.a.has("goto") && req.devices.is_none();
    let (loaded, scene_facts) = std::sync::mpsc::channel();
    let thread = match &req.vk {
        Some(settings) if plain => {
            let settings = settings.clone();
            let caster = req.caster.clone();
            let on_device = req.a.has("no-readback");
            Some(std::thread::spawn(move || {
                let t = Instant::now();
                let mut gpu = cast_vulkan::Gpu::new(&settings)?;
                let opened = ms(t);
                // Nothing sent: the load failed, nothing is cast.
                if let Ok((mode, per_volume)) = scene_facts.recv() {
                    // A failure here is the first frame's to report.
                    let _ = gpu.warm(&caster, mode, on_device, per_volume);
                }
                Ok((gpu, opened))
            }))
        }
        _ => None,
    };
    let mut opening = Opening(thread, Some(loaded));
    let view = load(&mut req)?;
    opening.loaded(req.mode, view.scene.triangles_per_volume());
    if let Some(n) = req.a.parse_opt::<usize>("animate")? {
        return replay(&req, &view, n);
    }
    if let Some(lines) = req.a.get("goto") {
        return jumps(&req, &view, lines);
    }
    let built = build(&req, &view)?;
    let frames = match (&req.vk, &req.devices) {
        (Some(settings), Some(list)) => {
            cast_on_devices(&req, &built, settings, list, &view.camera)?
        }
        (Some(settings), None) => {
            let (mut gpu, opened) = opening
                .0
                .take()
                .context("a device opened")?
                .join()
                .map_err(|_| anyhow::anyhow!("opening the device panicked"))??;
            // What the scene changed (adaptive beyond f32's reach: f64);
            // the device and validation stay as opened.
            *gpu.settings_mut() = settings.clone();
            let mut f = cast_on_device(&req, &view, &built, gpu)?;
            f.opened = Some(opened);
            f
        }
        (None, _) => cast_on_cpu(&req, &view, &built)?,
    };
    report(&req, &view, &built, frames)
}

/// A device opening on its own thread, told the scene's facts once it
/// has loaded ([`Opening::loaded`]) to build the first frame's pipelines;
/// dropped unused (bad input, a failed build), it is waited for, so that
/// the process never exits while the driver starts.
struct Opening(
    Option<std::thread::JoinHandle<Opened>>,
    Option<std::sync::mpsc::Sender<(PrecisionMode, u32)>>,
);

/// The device and the milliseconds it took to open.
type Opened = Result<(cast_vulkan::Gpu, f64), cast_vulkan::VkError>;

impl Opening {
    /// The scene loaded: the precision of its frames and its triangles a
    /// volume.
    fn loaded(&mut self, mode: PrecisionMode, per_volume: u32) {
        if let Some(tx) = self.1.take() {
            // The thread gone (the device failed): the frame reports it.
            let _ = tx.send((mode, per_volume));
        }
    }
}

impl Drop for Opening {
    fn drop(&mut self) {
        // Unsent, the thread builds nothing and ends.
        self.1.take();
        if let Some(h) = self.0.take() {
            let _ = h.join();
        }
    }
}

/// What the command line asks for, checked before the scene is loaded.
struct Request {
    a: Args,
    output: Output,
    caster: String,
    mode: PrecisionMode,
    /// The Vulkan driver's settings (a Vulkan caster).
    vk: Option<cast_vulkan::Settings>,
    /// `--devices`: several drivers.
    devices: Option<Vec<Option<String>>>,
    frames: usize,
    threads: usize,
    warmup_ms: f64,
    /// The CPU casters' options (also `--stats`'s triangle test).
    options: cast_cpu::CastOptions,
    /// `heightmap --truth N`.
    truth: Option<u32>,
}

impl Request {
    /// The precision of the frame's first pass.
    fn precision(&self) -> Precision {
        self.mode.first_pass()
    }

    fn adaptive(&self) -> bool {
        self.mode == PrecisionMode::Adaptive
    }
}

/// Parses and checks the arguments; `None` when `--list-casters` listed
/// them and nothing is to be cast.
fn parse(argv: &[String], output: Output) -> Result<Option<Request>> {
    let heightmap = output == Output::Heightmap;
    let a = if heightmap {
        let a = Args::parse(
            argv,
            &args::flags(&[FLAGS, args::SCENE_FLAGS, crate::heightmap::FLAGS]),
        )?;
        for flag in [
            "animate",
            "animate-volumes",
            "animate-from",
            "present",
            "devices",
            "color-by",
            "pick",
            "goto",
        ] {
            if a.has(flag) {
                bail!("heightmap: --{flag} is for render");
            }
        }
        a
    } else {
        Args::parse(
            argv,
            &args::flags(&[
                FLAGS,
                args::SCENE_FLAGS,
                args::CAMERA_FLAGS,
                crate::deviation::FLAGS,
            ]),
        )?
    };
    if let Some(c) = a.get("color-by") {
        crate::color::ColorBy::parse(c)?;
        if !a.has("png") {
            bail!("--color-by {c} colours the --png picture: give --png FILE");
        }
    }
    if a.get("color-by") == Some("deviation") && !a.has("design") {
        bail!("--color-by deviation compares with a design: give --design PART (a closed mesh in the scene's units)");
    }
    if a.has("design") && !a.has("png") && !a.has("json") {
        bail!("--design colours the --png picture and reports in --json: give either");
    }
    if a.has("goto") && a.has("animate") {
        bail!("--goto jumps along a job, --animate replays it: give one");
    }
    for flag in ["color-by", "pick", "design"] {
        if a.has(flag) && (a.has("animate") || a.has("goto")) {
            bail!("--{flag} looks at one frame: it does not go with --animate or --goto");
        }
    }
    for flag in ["png", "exr"] {
        if a.get(flag) == Some("-") {
            bail!(
                "--{flag} -: images are written to files, not to standard output; give a file name"
            );
        }
    }
    if a.has("list-casters") {
        for c in crate::casters::all() {
            println!("{:<14} {:<20} {}", c.name, c.abilities(), c.summary);
        }
        return Ok(None);
    }
    let caster = a
        .get("caster")
        .unwrap_or(cast_cpu::DEFAULT_CASTER)
        .to_string();
    let vk_info = cast_vulkan::find(&caster);
    if cast_cpu::find(&caster).is_none() && vk_info.is_none() {
        bail!(
            "{}; Vulkan casters: {}",
            cast_cpu::CastError::UnknownCaster(caster),
            cast_vulkan::registry()
                .iter()
                .map(|c| c.name)
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    // `adaptive` casts in f32 and recasts uncertain rays in f64.
    let mode: PrecisionMode = a.parse_opt("precision")?.unwrap_or_default();
    if mode == PrecisionMode::Adaptive && !crate::casters::find(&caster).is_some_and(|c| c.adaptive)
    {
        bail!(
            "--precision adaptive needs {}",
            crate::casters::names(|c| c.adaptive)
        );
    }
    let vk = match vk_info {
        None => None,
        Some(_) => Some(vk_settings(&a, &caster, mode)?),
    };
    // Options of the Vulkan driver, refused where they would be ignored.
    if vk_info.is_none() {
        for flag in VULKAN_ONLY_FLAGS {
            if a.has(flag) {
                bail!("--{flag} is an option of the Vulkan casters; {caster} runs on the CPU");
            }
        }
    }
    if a.has("distribution") && !a.has("devices") {
        bail!("--distribution deals a scene to several devices: give --devices");
    }
    let frames: usize = a.parse_opt("frames")?.unwrap_or(1);
    if !(1..=MAX_FRAMES).contains(&frames) {
        bail!("--frames {frames}: need 1 to {MAX_FRAMES} (each frame's times are kept)");
    }
    let threads: usize = match a.parse_opt::<usize>("threads")? {
        Some(0) => bail!("--threads must be at least 1"),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let options = cast_cpu::CastOptions {
        packet: a
            .parse_opt("packet")?
            .unwrap_or(cast_cpu::casters::packet::DEFAULT_PACKET),
        // `auto` (the Vulkan default) is the CPU casters' default test.
        triangle_test: match a.get("triangle-test") {
            None | Some("auto") => cast_cpu::ray::tri::TriTest::default(),
            Some(t) => t
                .parse()
                .map_err(|e: String| anyhow::anyhow!("--triangle-test: {e}"))?,
        },
    };
    let warmup_ms: f64 = a.parse_opt("warmup-ms")?.unwrap_or(DEFAULT_WARMUP_MS);
    if !(0.0..=60_000.0).contains(&warmup_ms) {
        bail!("--warmup-ms must be in 0..=60000");
    }
    let devices = match (&vk, a.get("devices")) {
        (Some(_), Some(spec)) => Some(device_list(spec)?),
        (None, Some(_)) => bail!("--devices needs a Vulkan caster"),
        _ => None,
    };
    // heightmap --truth N: checked before the scene is built.
    let truth: Option<u32> = a.parse_opt("truth")?;
    Ok(Some(Request {
        a,
        output,
        caster,
        mode,
        vk,
        devices,
        frames,
        threads,
        warmup_ms,
        options,
        truth,
    }))
}

/// The Vulkan driver's settings: the caster, the precision, --device,
/// --workgroup, --triangle-test, --memory-budget and any `--set key=value`.
fn vk_settings(a: &Args, caster: &str, mode: PrecisionMode) -> Result<cast_vulkan::Settings> {
    let mut s = cast_vulkan::Settings::default();
    s.set("caster", caster)?;
    s.precision = mode.first_pass();
    for key in ["device", "workgroup", "triangle-test", "memory-budget"] {
        if let Some(v) = a.get(key) {
            s.set(key, v)?;
        }
    }
    for kv in a.all("set") {
        s.parse(&kv)?;
    }
    Ok(s)
}

/// The scene and how it is looked at.
struct View {
    scene: Scene,
    job: Option<crate::job::JobInfo>,
    load_ms: f64,
    /// `heightmap`: the stock's top view.
    top: Option<crate::heightmap::TopView>,
    /// `--color-by`: the colour of each structure, and the legend.
    colors: Option<Palette>,
    /// `--pick`: the pixel.
    pick: Option<(u32, u32)>,
    /// `--design`: the part to compare with.
    design: Option<crate::deviation::DesignView>,
    camera: Camera,
    res: Resolution,
}

/// `--color-by`'s colours.
struct Palette {
    by: crate::color::ColorBy,
    /// By structure id.
    colors: Vec<[f32; 3]>,
    legend: crate::color::Legend,
}

impl Palette {
    fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "by": self.by.name(),
            "legend": self
                .legend
                .iter()
                .map(|(name, rgb)| serde_json::json!({ "name": name, "rgb": rgb }))
                .collect::<Vec<_>>(),
            "colors": self.colors,
        })
    }
}

/// Loads the scene and places the camera. Beyond f32's reach f32 is
/// refused and adaptive becomes f64 (in `req`).
fn load(req: &mut Request) -> Result<View> {
    let a = &req.a;
    let t = Instant::now();
    let (scene, job) = load_scene_job(a)?;
    let load_ms = ms(t);
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    if req.truth.is_some() && job.is_none() {
        bail!("heightmap --truth compares with a machining job's envelope: give --gcode (or a scene file's [job])");
    }
    let top = if req.output == Output::Heightmap {
        Some(crate::heightmap::TopView::of_scene(
            &scene,
            a.parse_opt::<f64>("pixel")?,
        )?)
    } else {
        None
    };
    let camera = match &top {
        Some(v) => v.camera,
        None => camera(a, &scene)?,
    };
    if let Err(reach) = grid::check_f32_reach(&scene, &camera) {
        if req.adaptive() {
            eprintln!(
                "warning: the scene and camera reach {reach:.3e} scene units, beyond f32's {:.3e}: adaptive casts every ray in f64",
                grid::F32_MAX_REACH
            );
            req.mode = PrecisionMode::F64;
            if let Some(s) = &mut req.vk {
                s.precision = Precision::F64;
            }
        } else if req.mode == PrecisionMode::F32 {
            return Err(cast_cpu::CastError::BeyondF32 { reach }.into());
        }
    }
    let res = resolution(&req.a, &scene)?;
    if req.a.has("no-readback") && req.vk.is_none() {
        bail!("--no-readback keeps device frames on the device: a CPU caster has none");
    }
    for flag in ["animate-volumes", "animate-from"] {
        if !req.a.has("animate") && req.a.has(flag) {
            bail!("--{flag} belongs to --animate N, which is not given");
        }
    }
    let design = crate::deviation::DesignView::load(&req.a, &scene)?;
    // A design alone colours by deviation.
    let color_by = match (req.a.get("color-by"), &design) {
        (None, Some(_)) if req.a.has("png") => Some("deviation"),
        (c, _) => c,
    };
    let colors = match color_by {
        Some(c) => {
            let by = crate::color::ColorBy::parse(c)?;
            let (colors, legend) =
                crate::color::palette(by, scene.structure_count(), job.as_ref())?;
            Some(Palette { by, colors, legend })
        }
        None => None,
    };
    let pick = match req.a.get("pick") {
        Some(p) => Some(crate::pick::parse(p, &camera)?),
        None => None,
    };
    Ok(View {
        scene,
        job,
        load_ms,
        top,
        colors,
        pick,
        design,
        camera,
        res,
    })
}

/// `--goto L1,L2,…`: a machining job's playback jumps, as the viewer
/// makes them (`crate::world::World`: the job merged with its deltas
/// recorded, then each line reached by undoing or redoing them), each
/// followed by a frame; a JSON line per jump (`--json`) and a summary.
fn jumps(req: &Request, view: &View, lines: &str) -> Result<()> {
    let Some(job) = &view.job else {
        bail!(
            "--goto jumps along a machining job's program: give --gcode (or a scene file's [job])"
        );
    };
    let mut targets = Vec::new();
    for l in lines.split(',') {
        let l = l.trim();
        let line = match l {
            "end" => job.lines,
            _ => match l.strip_suffix('%').map(str::parse::<f64>) {
                Some(Ok(p)) if (0.0..=100.0).contains(&p) => {
                    (p / 100.0 * job.lines as f64).round() as usize
                }
                Some(_) => bail!("--goto {l}: a percentage is from 0 to 100"),
                None => l.parse::<usize>().map_err(|_| {
                    anyhow::anyhow!("--goto {l}: expected program lines, P% or end, by commas")
                })?,
            },
        };
        targets.push(line.min(job.lines));
    }
    let camera = &view.camera;
    let t = Instant::now();
    let mut world =
        crate::world::World::new(view.scene.clone(), view.res, req.threads, true, true)?;
    let build_ms = ms(t);
    let mut gpu = match &req.vk {
        Some(settings) => Some(cast_vulkan::Gpu::new(settings)?),
        None => None,
    };
    let device = match &gpu {
        Some(g) => format!("vulkan: {}", g.info()),
        None => cpu_device(req.threads),
    };
    // One frame: on the device (its live scene current), or the CPU
    // caster's on its grid brought up to date. Returns the frame's wall
    // time and, on the CPU, the part that updated the grid.
    let frame = |world: &mut crate::world::World,
                 gpu: &mut Option<cast_vulkan::Gpu>|
     -> Result<(f64, Option<f64>)> {
        let t = Instant::now();
        let mut flat_ms = None;
        match gpu {
            Some(g) => {
                for &p in req.mode.needs() {
                    world.ensure_device(g, p)?;
                }
                g.cast_on_device(&req.caster, req.mode, camera)?;
            }
            None => {
                let p = req.precision();
                world.cpu_flat(p);
                flat_ms = Some(ms(t));
                let flat = &world.cpu[p.slot()].as_ref().expect("flattened").flat;
                cast_cpu::cast(
                    &req.caster,
                    &world.scene,
                    Some(flat),
                    p,
                    camera,
                    req.threads,
                )?;
            }
        }
        Ok((ms(t), flat_ms))
    };
    let first_ms = frame(&mut world, &mut gpu)?.0;
    let mut rows = Vec::new();
    for &line in &targets {
        let t = Instant::now();
        let jump = world.go_to(gpu.as_mut(), job.structures_after(line), req.threads)?;
        let update_ms = ms(t);
        let (frame_ms, flat_ms) = frame(&mut world, &mut gpu)?;
        let mut row = serde_json::json!({
            "line": line, "volumes": world.added - job.first_structure.min(world.added),
            "how": jump.to_string(), "update_ms": update_ms, "frame_ms": frame_ms,
            "jump_ms": update_ms + frame_ms,
        });
        if let Some(f) = flat_ms {
            // Of the frame, the CPU grid's update by the changed cells.
            row["flat_ms"] = f.into();
        }
        if req.a.has("json") {
            println!("{row}");
        } else {
            eprintln!("at line {line}: {update_ms:.1} + {frame_ms:.1} ms ({jump})");
        }
        rows.push(row);
    }
    let worst = rows
        .iter()
        .map(|r| r["jump_ms"].as_f64().unwrap_or(0.0))
        .fold(0.0, f64::max);
    let mut all: Vec<f64> = rows
        .iter()
        .map(|r| r["jump_ms"].as_f64().unwrap_or(0.0))
        .collect();
    let summary = serde_json::json!({
        "scene": view.scene.name, "caster": req.caster, "precision": req.mode.name(),
        "device": device, "threads": req.threads, "build_ms": build_ms,
        "first_frame_ms": first_ms, "jumps": rows.len(),
        "deltas": world.history.as_ref().map_or(0, |h| h.deltas.len()),
        "delta_bytes": world.history.as_ref().map_or(0, |h| h.bytes),
        "recorded_to": world.history.as_ref().map(|h| h.end()),
        "grid": grid::CellRefs::shape(&world.cg).dims,
        "jump_ms_median": median(&mut all), "jump_ms_max": worst,
    });
    if req.a.has("json") {
        println!("{summary}");
    } else {
        println!(
            "{}: {} jumps, median {:.1} ms, slowest {:.1} ms (update + frame)",
            view.scene.name,
            rows.len(),
            summary["jump_ms_median"].as_f64().unwrap_or(0.0),
            worst
        );
    }
    Ok(())
}

/// `--animate N`: the scene's volumes replayed N a frame.
fn replay(req: &Request, view: &View, n: usize) -> Result<()> {
    let (a, scene) = (&req.a, &view.scene);
    if n == 0 {
        bail!("--animate must be at least 1");
    }
    if a.has("memory-budget") {
        bail!("--memory-budget splits a built scene into parts; --animate's scene grows on the device in one part");
    }
    let volumes = scene.structure_count() as u32 - 1;
    if volumes == 0 {
        bail!("--animate replays the scene's volumes: it has none, only the stock");
    }
    let from = a.parse_opt::<u32>("animate-from")?.unwrap_or(1);
    if !(1..=volumes).contains(&from) {
        bail!("--animate-from {from}: the scene's volumes are 1 to {volumes}");
    }
    let replay = Replay {
        n,
        limit: a.parse_opt::<usize>("animate-volumes")?,
        from,
        lines: view.job.as_ref().map(|j| j.lines_of()).unwrap_or_default(),
    };
    let (caster, precision) = (req.caster.as_str(), req.precision());
    let Some(settings) = &req.vk else {
        let classified =
            cast_cpu::find(caster).is_some_and(|c| c.grid == cast_cpu::GridNeed::Classified);
        if !classified || req.adaptive() {
            bail!(
                "--animate needs a caster of the classified grid: vk-single, vk-cell, vk-packet, or on the CPU cpu-single, cpu-cell, cpu-packet (f32 or f64)"
            );
        }
        return animate_cpu(
            scene,
            &view.camera,
            view.res,
            caster,
            precision,
            replay,
            req.threads,
        );
    };
    let readback = !a.has("no-readback");
    animate(
        scene,
        &view.camera,
        view.res,
        settings,
        caster,
        precision,
        replay,
        readback,
        req.threads,
    )
}

/// The scene as the caster reads it: a classified or complete grid
/// flattened (both precisions for adaptive), a BVH, or nothing.
struct Built {
    shape: grid::GridShape,
    classified: bool,
    stats: Option<classify::Stats>,
    grid_ms: f64,
    classify_ms: Option<f64>,
    /// Of `classify_ms`, the grid's making with the stock classified.
    stock_ms: Option<f64>,
    flatten_ms: f64,
    flat: Option<cast_cpu::Flat>,
    flat64: Option<cast_cpu::Flat>,
    bvh: Option<cast_cpu::casters::bvh::BvhScene>,
    cell_refs: usize,
    grid_bytes: usize,
}

impl Built {
    fn build_ms(&self) -> f64 {
        self.grid_ms + self.classify_ms.unwrap_or(0.0) + self.flatten_ms
    }
}

/// Builds what the caster casts on.
fn build(req: &Request, view: &View) -> Result<Built> {
    let (scene, threads) = (&view.scene, req.threads);
    let caster = req.caster.as_str();
    let grid_need = crate::casters::find(caster).map_or(cast_cpu::GridNeed::None, |c| c.grid);
    let classified = grid_need == cast_cpu::GridNeed::Classified;
    let cover = if grid_need == cast_cpu::GridNeed::Complete {
        Cover::All
    } else {
        Cover::Stock
    };
    let builder = GridBuilder::new(scene)
        .resolution(view.res)
        .threads(threads)
        .cover(cover);
    let shape = builder.shape()?;
    let mut b = Built {
        shape,
        classified,
        stats: None,
        grid_ms: 0.0,
        classify_ms: None,
        stock_ms: None,
        flatten_ms: 0.0,
        flat: None,
        flat64: None,
        bvh: None,
        cell_refs: 0,
        grid_bytes: 0,
    };
    let t = Instant::now();
    let flatten = |b: &mut Built, grid: &dyn grid::CellRefs| {
        let t = Instant::now();
        b.flat = Some(cast_cpu::Flat::new(scene, grid, req.precision()));
        if req.adaptive() {
            b.flat64 = Some(cast_cpu::Flat::new(scene, grid, Precision::F64));
        }
        b.flatten_ms = ms(t);
    };
    match grid_need {
        cast_cpu::GridNeed::None => {}
        cast_cpu::GridNeed::Bvh => {
            let bvh = cast_cpu::casters::bvh::BvhScene::build(scene);
            b.grid_ms = ms(t);
            b.grid_bytes = bvh.bytes();
            b.bvh = Some(bvh);
        }
        _ if classified => {
            let p = Progress::new("classifying volumes");
            let update = |f: f64| p.update(f);
            let mut cg = ClassifiedGrid::new(scene, shape);
            b.stock_ms = Some(ms(t));
            cg.build_volumes(scene, 1..scene.structure_count() as u32, threads, &update);
            p.finish();
            b.classify_ms = Some(ms(t));
            warn_self_overlapping(scene, &cg);
            let s = cg.stats();
            (b.stats, b.cell_refs, b.grid_bytes) = (Some(s), s.cell_refs, s.bytes);
            flatten(&mut b, &cg);
        }
        _ => {
            let p = Progress::new("building grid");
            let update = |f: f64| p.update(f);
            let grid = builder.progress(&update).build()?;
            p.finish();
            b.grid_ms = ms(t);
            (b.cell_refs, b.grid_bytes) = (grid.ref_count(), grid.heap_bytes());
            flatten(&mut b, &grid);
        }
    }
    Ok(b)
}

/// The timed frames and what the cast reported.
#[derive(Default)]
struct Frames {
    hits: Option<grid::HitBuffer>,
    /// Each timed frame's cast (with its list passes), ms.
    times: Vec<f64>,
    /// Of `times`, the Vulkan list passes (recasts, collections).
    recast_times: Vec<f64>,
    frame_times: Vec<f64>,
    recast: Option<usize>,
    /// Of those, the rays answered in f64 within the f32 pass (vk-single's
    /// adaptive build).
    in_pass: Option<usize>,
    /// A frame asked to stay on the device went the host's lists.
    host_lists: Option<bool>,
    /// A frame over out-of-core parts walked them in one pass.
    joined: Option<bool>,
    device: String,
    upload_ms: Option<f64>,
    /// From the command's start to the end of its first frame (cast, and
    /// read back unless `--no-readback`), ms: the wait for a first picture.
    picture_ms: Option<f64>,
    /// The device's opening, ms, on its own thread while the scene built
    /// (the first frame's pipelines then build on a thread of theirs,
    /// `Gpu::warm`).
    opened: Option<f64>,
    overflow_recast: Option<usize>,
    parts: Option<usize>,
    steady: Option<(f64, f64)>,
    /// Untimed frames cast before the timed ones (Vulkan casters).
    warmup_frames: usize,
    present_ms: Option<f64>,
    /// The driver's statistics of the main pass's pipeline
    /// (--pipeline-stats).
    pipeline_stats: Option<serde_json::Value>,
    gpu_stats: Option<[u64; cast_vulkan::STAT_COUNTERS]>,
    /// `--design` with a Vulkan caster: the distances, their nearest
    /// triangles found on the device.
    deviations: Option<crate::deviation::Deviations>,
}

/// Several drivers, sort-first or sort-last (cast_vulkan::MultiGpu).
fn cast_on_devices(
    req: &Request,
    built: &Built,
    settings: &cast_vulkan::Settings,
    list: &[Option<String>],
    camera: &Camera,
) -> Result<Frames> {
    let (caster, mode, adaptive) = (req.caster.as_str(), req.mode, req.adaptive());
    let mut m = cast_vulkan::MultiGpu::new(settings, list)?;
    let mut out = Frames {
        device: format!(
            "vulkan x{}: {}",
            m.gpus().len(),
            m.gpus()
                .iter()
                .map(|g| g.info().name.clone())
                .collect::<Vec<_>>()
                .join(", ")
        ),
        ..Frames::default()
    };
    // Sort-first when the scene fits every device, sort-last (parts dealt
    // to the devices, merged by depth) when it does not or a memory budget
    // asks for parts.
    let binding = m
        .gpus()
        .iter()
        .map(|g| g.info().max_storage_buffer_range)
        .min()
        .unwrap_or(u64::MAX);
    let fits = built
        .flat
        .as_ref()
        .is_none_or(|f| (f.bytes() as u64) < binding);
    let dist = match req.a.get("distribution") {
        Some("sort-first") => "sort-first",
        Some("sort-last") => "sort-last",
        Some(d) => bail!("--distribution {d}: expected sort-first or sort-last"),
        None if settings.memory_budget.is_some() || !fits => "sort-last",
        None => "sort-first",
    };
    let t = Instant::now();
    for f in [&built.flat, &built.flat64].into_iter().flatten() {
        if dist == "sort-last" {
            let b = settings.memory_budget.unwrap_or(binding);
            out.parts = Some(match f {
                cast_cpu::Flat::F32(g) => m.upload_scene_sort_last(g, b)?,
                cast_cpu::Flat::F64(g) => m.upload_scene_sort_last(g, b)?,
            });
        } else {
            match f {
                cast_cpu::Flat::F32(g) => m.upload_scene(g)?,
                cast_cpu::Flat::F64(g) => m.upload_scene(g)?,
            }
        }
    }
    out.upload_ms = Some(ms(t));
    out.device = format!("{} ({dist})", out.device);
    if req.a.has("no-readback") {
        bail!("--no-readback: one device only (several devices merge their frames on the host)");
    }
    if req.frames > 1 {
        m.cast(caster, mode, camera)?;
        out.picture_ms = Some(ms(crate::started()));
    }
    for _ in 0..req.frames {
        let f = m.cast(caster, mode, camera)?;
        out.picture_ms.get_or_insert(ms(crate::started()));
        out.times.push(f.cast_ms);
        out.frame_times.push(f.frame_ms);
        if adaptive {
            out.recast = Some(f.recast);
        }
        out.overflow_recast = Some(f.overflow_recast);
        out.hits = Some(f.hits);
    }
    Ok(out)
}

/// One Vulkan driver: warm-up, the timed frames, and what `--stats`,
/// `--pipeline-stats` and `--present` ask of the device.
fn cast_on_device(
    req: &Request,
    view: &View,
    built: &Built,
    mut gpu: cast_vulkan::Gpu,
) -> Result<Frames> {
    let (a, camera) = (&req.a, &view.camera);
    let (caster, precision, adaptive) = (req.caster.as_str(), req.precision(), req.adaptive());
    let mut out = Frames {
        device: format!("vulkan: {}", gpu.info()),
        ..Frames::default()
    };
    let t = Instant::now();
    for f in [&built.flat, &built.flat64].into_iter().flatten() {
        match f {
            cast_cpu::Flat::F32(g) => gpu.upload_scene(g)?,
            cast_cpu::Flat::F64(g) => gpu.upload_scene(g)?,
        }
    }
    out.upload_ms = Some(ms(t));
    out.parts = Some(gpu.scene_parts(precision));
    // With --no-readback the viewer's way: each frame stays on the device
    // (its recast lists made there), the answers read once after the last.
    let on_device = a.has("no-readback");
    let cast = |gpu: &mut cast_vulkan::Gpu| -> Result<_> {
        Ok(if on_device {
            (gpu.cast_on_device(caster, req.mode, camera)?, None)
        } else {
            let f = gpu.cast(caster, req.mode, camera)?;
            (f.summary(), Some(f.hits))
        })
    };
    // Untimed warm-up frames: the first (pipeline creation and first-touch
    // costs stay out of the medians), then as many as fill --warmup-ms
    // after it, so that a GPU left idle while its pipelines compiled
    // (seconds on a cold driver cache) has time to raise its clocks (with
    // one warm-up frame, the H100's first adaptive process on a fresh
    // machine ran ~5x the later ones' time; cause unconfirmed). The first
    // frame's compilation used to count as warm-up: a cold cache left one
    // frame only.
    if req.frames > 1 {
        cast(&mut gpu)?;
        out.picture_ms = Some(ms(crate::started()));
        out.warmup_frames += 1;
        let w = Instant::now();
        while ms(w) < req.warmup_ms && out.warmup_frames < MAX_WARMUP_FRAMES {
            cast(&mut gpu)?;
            out.warmup_frames += 1;
        }
    }
    for _ in 0..req.frames {
        let (f, h) = cast(&mut gpu)?;
        out.picture_ms.get_or_insert(ms(crate::started()));
        out.times.push(f.cast_ms + f.recast_ms);
        out.recast_times.push(f.recast_ms);
        out.frame_times.push(f.frame_ms);
        if adaptive {
            out.recast = Some(f.recast);
            out.in_pass = Some(f.in_pass);
        }
        out.overflow_recast = Some(f.overflow_recast);
        if on_device {
            out.host_lists = Some(f.host_lists);
        }
        out.joined = Some(f.joined);
        if f.unresolved > 0 {
            eprintln!(
                "warning: {} pixels overflowed the large per-ray buffers and are shown as misses",
                f.unresolved
            );
        }
        out.hits = h;
    }
    if on_device {
        out.hits = Some(gpu.read_hits(camera)?);
    }
    if let (Some(d), Some(h)) = (&view.design, &out.hits) {
        out.deviations = Some(d.measure_timed_on(&mut gpu, h, camera, req.threads)?);
    }
    if caster == "vk-selftest" {
        eprintln!(
            "vk-selftest: host and device layouts agree ({})",
            gpu.info().name
        );
    } else if !adaptive && gpu.scene_parts(precision) <= 1 && req.frames > 1 {
        // Steady state: dispatches back to back, clocks up.
        if let Ok(mut v) = gpu.time_dispatches(caster, precision, camera, req.frames.min(64) as u32)
        {
            let min = v.iter().copied().fold(f64::INFINITY, f64::min);
            out.steady = Some((median(&mut v), min));
        }
    }
    if a.has("stats") && caster == "vk-single" && !adaptive {
        // The instrumented build: the same counters, on the device.
        out.gpu_stats = Some(gpu.cast_stats(precision, camera)?);
    }
    if a.has("pipeline-stats") {
        out.pipeline_stats = Some(match gpu.pipeline_statistics(caster, req.mode) {
            Ok(v) => serde_json::json!(v
                .into_iter()
                .map(|(k, v)| (k, serde_json::Value::String(v)))
                .collect::<serde_json::Map<_, _>>()),
            Err(e) => serde_json::json!({ "error": e.to_string() }),
        });
    }
    if a.has("present") && caster != "vk-selftest" {
        // The viewer's presentation of the last frame, off screen: shading
        // on the device, overlay pass, composite.
        let mut p = cast_vulkan::Presenter::headless(&mut gpu, camera.width, camera.height)?;
        let r = (|| -> Result<f64> {
            p.set_scene(&mut gpu, &view.scene)?;
            let mut v = Vec::new();
            for _ in 0..req.frames.max(2) {
                if let cast_vulkan::Presented::Shown { ms } = p.present(&mut gpu, camera)? {
                    v.push(ms);
                }
            }
            v.remove(0);
            Ok(median(&mut v))
        })();
        drop(p);
        out.present_ms = Some(r?);
    }
    Ok(out)
}

/// A CPU caster's timed frames.
fn cast_on_cpu(req: &Request, view: &View, built: &Built) -> Result<Frames> {
    let (scene, camera, threads) = (&view.scene, &view.camera, req.threads);
    let caster = req.caster.as_str();
    let mut out = Frames {
        device: cpu_device(threads),
        ..Frames::default()
    };
    for _ in 0..req.frames {
        let t = Instant::now();
        let h = match (&built.bvh, &built.flat, &built.flat64) {
            (_, Some(cast_cpu::Flat::F32(f32g)), Some(cast_cpu::Flat::F64(f64g))) => {
                let (h, n) = cast_cpu::cast_adaptive(
                    caster,
                    scene,
                    f32g,
                    f64g,
                    camera,
                    threads,
                    &req.options,
                )?;
                out.recast = Some(n);
                h
            }
            (Some(b), _, _) => cast_cpu::cast_bvh(scene, b, req.precision(), camera, threads)?,
            _ => cast_cpu::cast_with(
                caster,
                scene,
                built.flat.as_ref(),
                req.precision(),
                camera,
                threads,
                &req.options,
            )?,
        };
        out.times.push(ms(t));
        out.frame_times.push(ms(t));
        out.picture_ms.get_or_insert(ms(crate::started()));
        out.hits = Some(h);
    }
    Ok(out)
}

/// Writes the images, checks against `--reference`, and prints the
/// summary (`--json`) or a line.
fn report(req: &Request, view: &View, built: &Built, mut frames: Frames) -> Result<()> {
    let (a, scene, camera) = (&req.a, &view.scene, &view.camera);
    let hits = frames.hits.take().expect("at least one frame");
    let cast_ms_min = frames.times.iter().copied().fold(f64::INFINITY, f64::min);
    let cast_ms = median(&mut frames.times);
    let frame_ms = median(&mut frames.frame_times);
    let recast_ms = (!frames.recast_times.is_empty()).then(|| median(&mut frames.recast_times));

    let accuracy = match a.get("reference") {
        None => None,
        Some(r) => Some(accuracy_against(
            r,
            scene,
            camera,
            &hits,
            req.precision(),
            req.threads,
        )?),
    };
    let deviations = match frames.deviations.take() {
        Some(d) => Some(d),
        None => view
            .design
            .as_ref()
            .map(|d| d.measure(&hits, camera, req.threads)),
    };
    let heights = write_images(req, view, &hits, deviations.as_ref())?;
    let f = &frames;
    let times = (cast_ms, cast_ms_min, recast_ms, frame_ms);
    let mut summary = summary_json(req, view, built, f, &hits, times);
    if let (Some(v), Some(h)) = (&view.top, &heights) {
        summary["heightmap"] = v.json(h);
        if let (Some(stride), Some(j)) = (req.truth, &view.job) {
            let env = gcode_job::Envelope::new(&j.job, &j.tools);
            let t = Instant::now();
            let check = v.check_truth(h, &env, j.tolerance, stride);
            summary["truth"] = check.json();
            summary["truth"]["ms"] = ms(t).into();
        }
    }
    if let Some(j) = &view.job {
        summary["moves"] = j.moves.into();
        summary["volumes"] = j.cuts.len().into();
        summary["program_lines"] = j.lines.into();
        summary["moves_skipped"] = j.skipped.into();
        summary["moves_merged"] = j.merged.into();
        summary["gcode_ms"] = j.gcode_ms.into();
        summary["sweep_ms"] = j.sweep_ms.into();
    }
    if a.has("stats") {
        add_stats(&mut summary, req, built, camera, f.gpu_stats)?;
    }
    if let Some(p) = &view.colors {
        summary["color_by"] = p.json();
    }
    if let (Some(d), Some(dev)) = (&view.design, &deviations) {
        summary["deviation"] = d.json(dev, &hits, camera);
    }
    if let Some(xy) = view.pick {
        let mut v = crate::pick::pick(scene, view.job.as_ref(), camera, &hits, xy);
        if let Some(dev) = &deviations {
            crate::pick::add_deviation(&mut v, dev, &hits, xy);
        }
        if !a.has("json") {
            eprintln!("{}", crate::pick::describe(&v));
        }
        summary["pick"] = v;
    }
    if let Some((name, acc)) = &accuracy {
        summary["reference"] = serde_json::json!(name);
        summary["wrong_pixels"] = serde_json::json!(acc.wrong);
        // Where the first few are, as [x, y] (for a look with --eye/--size
        // or the debugger).
        summary["wrong_at"] = serde_json::json!(acc.listed_wrong_xy(hits.width));
        summary["wrong_percent"] = serde_json::json!(acc.wrong_percent());
        summary["grazing_pixels"] = serde_json::json!(acc.grazing);
        summary["wrong_grazing_pixels"] = serde_json::json!(acc.wrong_grazing);
        if !a.has("json") {
            eprintln!(
                "against {name}: {} wrong pixels ({:.4} %) outside {} grazing, {} wrong among them",
                acc.wrong,
                acc.wrong_percent(),
                acc.grazing,
                acc.wrong_grazing
            );
        }
    }
    if a.has("json") {
        println!("{summary}");
    } else {
        eprintln!(
            "{}: {} structures, {} triangles, grid {:?}, {} refs; build {:.1} ms, cast {:.2} ms ({}, {})",
            scene.name,
            scene.structure_count(),
            scene.triangle_count(),
            built.shape.dims,
            built.cell_refs,
            built.build_ms(),
            cast_ms,
            req.caster,
            req.precision()
        );
    }
    Ok(())
}

/// The JSON summary's fields common to every cast; `times` are the cast's
/// median and least, the list passes' median and the frame's median, ms.
fn summary_json(
    req: &Request,
    view: &View,
    built: &Built,
    f: &Frames,
    hits: &grid::HitBuffer,
    (cast_ms, cast_ms_min, recast_ms, frame_ms): (f64, f64, Option<f64>, f64),
) -> serde_json::Value {
    let (scene, camera) = (&view.scene, &view.camera);
    let mut v = serde_json::json!({
        "scene": scene.name,
        "caster": req.caster,
        "precision": req.mode.name(),
        "recast_rays": f.recast,
        "recast_in_pass": f.in_pass,
        "host_lists": f.host_lists,
        "joined": f.joined,
        "device": f.device,
        "width": camera.width,
        "height": camera.height,
        "structures": scene.structure_count(),
        "triangles": scene.triangle_count(),
        "grid": built.shape.dims,
        "cell_refs": built.cell_refs,
        "classified": built.classified,
        "cells_outside": built.stats.map(|s| s.outside),
        "cells_surface": built.stats.map(|s| s.surface),
        "cells_inside": built.stats.map(|s| s.inside),
        "classify_ms": built.classify_ms,
        "build_ms": built.build_ms(),
        "cast_ms": cast_ms,
        "cast_ms_min": cast_ms_min,
        "recast_ms": recast_ms,
        "frame_ms": frame_ms,
        "upload_ms": f.upload_ms,
        "overflow_recast": f.overflow_recast,
        "parts": f.parts,
        "cast_ms_steady": f.steady.map(|s| s.0),
        "present_ms": f.present_ms,
        "pipeline_stats": f.pipeline_stats,
        "cast_ms_steady_min": f.steady.map(|s| s.1),
        "frames": req.frames,
        "warmup_frames": f.warmup_frames,
        "load_ms": view.load_ms,
        "grid_ms": built.grid_ms,
        "flatten_ms": built.flatten_ms,
        "grid_bytes": built.grid_bytes,
        "flat_bytes": built.flat.as_ref().map_or(0, |f| f.bytes()),
        "hit_pixels": hits.hit_count(),
        "threads": req.threads,
        "peak_rss_bytes": peak_rss_bytes(),
    });
    // Past the macro's recursion limit in the list above.
    v["stock_ms"] = serde_json::json!(built.stock_ms);
    v["picture_ms"] = serde_json::json!(f.picture_ms);
    if let Some(open_ms) = f.opened {
        v["open_ms"] = serde_json::json!(open_ms);
    }
    v
}

/// Writes `--png`, `--exr` (and a height map's `--hits`); warns when no
/// pixel sees the part. Returns a height map's heights.
fn write_images(
    req: &Request,
    view: &View,
    hits: &grid::HitBuffer,
    deviations: Option<&crate::deviation::Deviations>,
) -> Result<Option<Vec<f32>>> {
    let (a, scene, camera) = (&req.a, &view.scene, &view.camera);
    let mut heights = None;
    if let Some(v) = &view.top {
        heights = Some(v.write(
            hits,
            a.get("exr").map(Path::new),
            a.get("png").map(Path::new),
        )?);
        if let Some(exr) = a.get("hits") {
            io::write_exr(Path::new(exr), hits)?;
        }
    } else {
        if let Some(png) = a.get("png") {
            use crate::color::{ColorBy, Tint};
            let pixels = match (&view.colors, &view.design, deviations) {
                (Some(p), Some(d), Some(dev)) if p.by == ColorBy::Deviation => Some(d.colors(dev)),
                _ => None,
            };
            let tint = match (&pixels, &view.colors) {
                (Some(c), _) => Some(Tint::Pixels(c)),
                (None, Some(p)) => Some(Tint::Structures(&p.colors)),
                (None, None) => None,
            };
            crate::color::write_picture(Path::new(png), hits, scene, camera, tint)?;
        }
        if let Some(exr) = a.get("exr") {
            io::write_exr(Path::new(exr), hits)?;
        }
    }
    if hits.hit_count() == 0 {
        let inside = scene.stock_bounds().contains(camera.eye);
        eprintln!(
            "warning: no pixel sees the part: the eye {:?} looks at {:?}{}",
            camera.eye.to_array(),
            camera.target.to_array(),
            if inside {
                " from inside the stock's box (from within the material a ray sees nothing)"
            } else {
                ""
            }
        );
    }
    Ok(heights)
}

/// `--stats`: cpu-single's (= vk-single's) work per ray, one thread, and
/// the device's own counters where it counted.
fn add_stats(
    summary: &mut serde_json::Value,
    req: &Request,
    built: &Built,
    camera: &Camera,
    gpu_stats: Option<[u64; cast_vulkan::STAT_COUNTERS]>,
) -> Result<()> {
    let test = req.options.triangle_test;
    let st = match (&built.flat, &built.flat64) {
        (Some(cast_cpu::Flat::F32(f)), Some(cast_cpu::Flat::F64(f64g))) => {
            // Adaptive: the recast rays' work apart, per recast ray.
            let a = cast_cpu::casters::counting::adaptive_stats(f, f64g, camera, test);
            summary["adaptive_stats"] = serde_json::json!({
                "uncertain_f32_per_ray": per_ray_json(&a.uncertain),
                "recast_f64_per_ray": per_ray_json(&a.recast),
            });
            a.all
        }
        (Some(cast_cpu::Flat::F32(f)), _) => {
            cast_cpu::casters::counting::frame_stats(f, camera, test)
        }
        (Some(cast_cpu::Flat::F64(f)), _) => {
            cast_cpu::casters::counting::frame_stats(f, camera, test)
        }
        (None, _) => bail!("--stats needs a grid caster"),
    };
    summary["stats_per_ray"] = per_ray_json(&st);
    if let Some(g) = gpu_stats {
        // The device's counters come in RayStats' order.
        let st = cast_cpu::count::RayStats {
            rays: g[0],
            cells: g[1],
            surface_cells: g[2],
            refs: g[3],
            tests: g[4],
            events: g[5],
            secondary_groups: g[6],
            secondary_refs: g[7],
        };
        let mut per = per_ray_json(&st);
        if g[8] > 0 {
            // The clocked build: subgroup clock ticks per ray, the cells'
            // work what the walk and part changes leave.
            let tick = |x: u64| 16.0 * x as f64 / st.rays.max(1) as f64;
            per["clock_ray"] = tick(g[8]).into();
            per["clock_walk"] = tick(g[9]).into();
            per["clock_parts"] = tick(g[10]).into();
            per["clock_cells"] = (tick(g[8]) - tick(g[9]) - tick(g[10])).into();
        }
        summary["gpu_stats_per_ray"] = per;
    }
    Ok(())
}

/// `--devices all|N|LIST`: every device, N drivers on the default device
/// (the multi-device path tried with one device), or device specs
/// separated by commas.
fn device_list(spec: &str) -> Result<Vec<Option<String>>> {
    if spec == "all" {
        return Ok(cast_vulkan::devices()?
            .iter()
            .map(|d| Some(d.index.to_string()))
            .collect());
    }
    if let Ok(n) = spec.parse::<usize>() {
        if n == 0 {
            bail!("--devices must name at least one device");
        }
        return Ok(vec![None; n]);
    }
    Ok(spec
        .split(',')
        .map(|s| Some(s.trim().to_string()))
        .collect())
}

/// Work counters per ray, for the `--stats` JSON.
fn per_ray_json(st: &cast_cpu::count::RayStats) -> serde_json::Value {
    let per = |x: u64| x as f64 / st.rays.max(1) as f64;
    serde_json::json!({
        "cells": per(st.cells), "surface_cells": per(st.surface_cells),
        "refs": per(st.refs), "tests": per(st.tests), "events": per(st.events),
        "secondary_groups": per(st.secondary_groups),
        "secondary_refs": per(st.secondary_refs), "rays": st.rays,
    })
}

/// A live scene is one part: when it outgrows a binding on a grid the user
/// chose, out-of-core cannot help the replay; say what can.
fn live_error(e: cast_vulkan::VkError) -> anyhow::Error {
    match e {
        cast_vulkan::VkError::TooLarge { .. } => anyhow::anyhow!(
            "{e}\n--animate keeps the scene in one part: use a coarser --grid (the viewer casts such a scene from out-of-core parts)"
        ),
        e => e.into(),
    }
}

/// Uploads the live scene `cg` (volumes `1..added` in it). On the automatic
/// resolution a scene that outgrows a binding (`refused`, or found so
/// here) is classified again on a coarser grid over the same box until it
/// fits; a note names the grid. A grid the user chose stays, with the
/// error.
#[allow(clippy::too_many_arguments)]
fn upload_live_fitting(
    gpu: &mut cast_vulkan::Gpu,
    scene: &Scene,
    cg: &mut ClassifiedGrid,
    f64: bool,
    auto: bool,
    added: u32,
    threads: usize,
    mut refused: Option<cast_vulkan::VkError>,
) -> Result<()> {
    use grid::CellRefs;
    loop {
        if let Some(e) = refused.take() {
            let coarser = match cg.shape().coarser() {
                Some(c) if auto => c,
                _ => return Err(live_error(e)),
            };
            let [x, y, z] = coarser.dims;
            eprintln!("note: {e}; the live scene continues on a coarser {x}x{y}x{z} grid");
            *cg = ClassifiedGrid::new(scene, coarser);
            cg.build_volumes(scene, 1..added, threads, &|_| {});
        }
        let r = if f64 {
            gpu.upload_live::<f64>(scene, cg)
        } else {
            gpu.upload_live::<f32>(scene, cg)
        };
        match r {
            Err(e @ cast_vulkan::VkError::TooLarge { .. }) => refused = Some(e),
            r => return Ok(r?),
        }
    }
}

/// What `--animate` replays: `n` volumes a batch, at most `limit` of them,
/// starting with volume `from`.
struct Replay {
    n: usize,
    limit: Option<usize>,
    from: u32,
    /// A machining job's last program line of each volume (structure
    /// s at index s − 1); empty for other scenes.
    lines: Vec<usize>,
}

impl Replay {
    /// The program line a replay has reached once structures up to
    /// `last` are in (`None` outside a machining job).
    fn line(&self, last: u32) -> Option<usize> {
        self.lines.get((last as usize).checked_sub(1)?).copied()
    }
}

impl Replay {
    /// The classified grid with the volumes before the replay in place,
    /// the first volume replayed and the end of the replay.
    fn start(
        &self,
        scene: &Scene,
        res: Resolution,
        threads: usize,
    ) -> Result<(ClassifiedGrid, u32, u32)> {
        let shape = GridBuilder::new(scene).resolution(res).shape()?;
        let mut cg = ClassifiedGrid::new(scene, shape);
        let total = scene.structure_count() as u32;
        let from = self.from.min(total);
        cg.build_volumes(scene, 1..from, threads, &|_| {});
        let last = self.limit.map_or(total, |k| (from + k as u32).min(total));
        Ok((cg, from, last))
    }
}

/// `--animate N`: the scene's volumes added N at a time to a live GPU scene
/// (classification change lists, incremental upload), a frame cast after
/// each batch; one JSON line per batch, then a summary line. Without
/// read-back the host runs a batch ahead: while the device casts a frame
/// ([`cast_vulkan::Gpu::cast_on_device_while`]) the next batch's update is
/// prepared from a copy of its cells' references ([`grid::CellRefsOf`])
/// and, on another thread, the batch after it is classified.
#[allow(clippy::too_many_arguments)]
fn animate(
    scene: &Scene,
    camera: &Camera,
    res: Resolution,
    settings: &cast_vulkan::Settings,
    caster: &str,
    precision: Precision,
    replay: Replay,
    readback: bool,
    threads: usize,
) -> Result<()> {
    let (mut cg, from, last) = replay.start(scene, res, threads)?;
    let n = replay.n as u32;
    let mut gpu = cast_vulkan::Gpu::new(settings)?;
    let f64 = precision == Precision::F64;
    let auto = res == Resolution::Auto;
    upload_live_fitting(&mut gpu, scene, &mut cg, f64, auto, from, threads, None)?;
    let mut sums = Sums::default();
    let start = Instant::now();
    let mut next = from;
    let mut batch = 0;
    // The batch whose frame is cast next: its volumes' end, classification
    // time and update (prepared during the frame before, when overlapped).
    let mut ready: Option<(u32, f64, cast_vulkan::UpdateStats)> = None;
    if let Some((end, classify_ms, cells)) = classify_batch(&mut cg, scene, next..last, n, threads)
    {
        let stats = update_live_fitting(&mut gpu, scene, &mut cg, f64, auto, end, threads, &cells)?;
        ready = Some((end, classify_ms, stats));
        next = end;
    }
    // Without read-back the replay runs one batch ahead: during a frame
    // the batch after it is prepared from a copy of its cells'
    // references while the batch after that is classified on another
    // thread (the host's two shares of an update side by side, not one
    // after the other).
    let mut ahead: Option<(u32, f64, Vec<u32>)> = None;
    if !readback {
        ahead = classify_batch(&mut cg, scene, next..last, n, threads);
        if let Some((e, _, _)) = &ahead {
            next = *e;
        }
    }
    let mut frame_start = Instant::now();
    while let Some((end, classify_ms, stats)) = ready.take() {
        // The frame of the volumes before `end`; meanwhile (without
        // read-back) the next batch is prepared and the one after it
        // classified.
        // The host's work beside the frame (overlapped), ms.
        let mut host_ms: Option<f64> = None;
        let (cast_ms, frame_ms, hit_pixels, following) = if readback {
            let f = gpu.cast(caster, precision, camera)?;
            let following = classify_batch(&mut cg, scene, next..last, n, threads)
                .map(|(e, classify_ms, cells)| (e, classify_ms, NextUpdate::Classified(cells)));
            (
                f.cast_ms + f.recast_ms,
                f.frame_ms,
                Some(f.hits.hit_count()),
                following,
            )
        } else {
            let this = ahead.take();
            let cg = &mut cg;
            let (f, following) = gpu.cast_on_device_while(caster, precision, camera, |h| {
                let (e, classify_ms, cells) = this?;
                let t = Instant::now();
                // The batch's cells as classified, before the grid
                // moves on.
                let copy = grid::CellRefsOf::of(&*cg, &cells);
                std::thread::scope(|s| {
                    let after = s.spawn(|| classify_batch(cg, scene, next..last, n, threads));
                    let r = if f64 {
                        h.prepare_update::<f64>(scene, &copy, &cells)
                    } else {
                        h.prepare_update::<f32>(scene, &copy, &cells)
                    };
                    let after = after.join().expect("the classification thread");
                    Some((e, classify_ms, NextUpdate::Prepared(r), after, ms(t)))
                })
            })?;
            let following = following.map(|(e, classify_ms, update, after, host)| {
                ahead = after;
                host_ms = Some(host);
                (e, classify_ms, update)
            });
            (f.cast_ms + f.recast_ms, f.frame_ms, None, following)
        };
        let wall_ms = ms(frame_start);
        frame_start = Instant::now();
        sums.add(classify_ms, &stats, cast_ms, frame_ms);
        sums.host += host_ms.unwrap_or(0.0);
        println!(
            "{}",
            serde_json::json!({
                "batch": batch, "volumes": end - 1, "classify_ms": classify_ms,
                "line": replay.line(end - 1),
                "update_ms": stats.ms, "update_prepare_ms": stats.prepare_ms,
                "points_computed": stats.points_computed,
                "update_bytes": stats.bytes, "cells": stats.cells,
                "rebuilt": stats.rebuilt, "grown": stats.grown,
                "cast_ms": cast_ms, "frame_ms": frame_ms,
                "wall_ms": wall_ms, "host_ms": host_ms,
                // From the batch's arrival to its frame when nothing
                // overlaps: classification, update, frame.
                "latency_ms": classify_ms + stats.ms + frame_ms,
                "hit_pixels": hit_pixels, "grid": grid::CellRefs::shape(&cg).dims,
            })
        );
        batch += 1;
        if let Some((e, classify_ms, update)) = following {
            let stats = match update {
                NextUpdate::Classified(cells) => {
                    update_live_fitting(&mut gpu, scene, &mut cg, f64, auto, e, threads, &cells)?
                }
                NextUpdate::Prepared(r) => {
                    r?;
                    // A whole upload (compaction) holds the batch
                    // classified ahead as well: its update then finds
                    // the device as it would make it.
                    let done = if f64 {
                        gpu.finish_update::<f64>(scene, &cg)
                    } else {
                        gpu.finish_update::<f32>(scene, &cg)
                    };
                    let done = done.map(|s| s.expect("an update was prepared"));
                    if let Some((a, _, _)) = &ahead {
                        next = *a;
                    }
                    let shape = *grid::CellRefs::shape(&cg);
                    let s = or_refit(&mut gpu, scene, &mut cg, f64, auto, next, threads, done)?;
                    if *grid::CellRefs::shape(&cg) != shape {
                        // On a coarser grid, classified again up to the
                        // batch ahead: its cells are all in place.
                        if let Some((_, _, cells)) = &mut ahead {
                            cells.clear();
                        }
                    }
                    s
                }
            };
            ready = Some((e, classify_ms, stats));
            if readback {
                next = e;
            }
        }
    }
    let added = (next - from) as f64;
    let mut summary = replay_summary(
        (scene, caster, precision),
        format!("vulkan: {}", gpu.info()),
        &cg,
        (replay.n, batch, added, start),
        [sums.classify, sums.update, sums.cast, sums.frame],
    );
    summary["readback"] = readback.into();
    summary["overlapped"] = (!readback).into();
    if !readback {
        // The last frame read back once, after the timing: the replay's
        // answer.
        let f = gpu.cast(caster, precision, camera)?;
        summary["final_hit_pixels"] = f.hits.hit_count().into();
    }
    summary["update_prepare_ms"] = sums.prepare.into();
    if !readback {
        // Beside each frame: the next batch's preparation and, side by
        // side, the classification of the one after it (a frame lasts at
        // least this long).
        summary["host_ms_per_batch"] = (sums.host / (batch.max(1) as f64)).into();
    }
    summary["rebuilt_updates"] = sums.rebuilt.into();
    summary["grown_updates"] = sums.grown.into();
    summary["latency_ms_per_batch"] =
        ((sums.classify + sums.update + sums.frame) / (batch.max(1) as f64)).into();
    summary["volumes_per_s_gpu"] = (added / ((sums.update + sums.cast) / 1e3).max(1e-9)).into();
    println!("{summary}");
    Ok(())
}

/// How the next batch's update is on its way: classified (its changed
/// cells), or prepared during the frame before.
enum NextUpdate {
    Classified(Vec<u32>),
    Prepared(Result<(), cast_vulkan::VkError>),
}

/// Classifies the next batch of at most `n` of the volumes `range` (none
/// when it is empty): its end, the classification's time and the changed
/// cells.
fn classify_batch(
    cg: &mut ClassifiedGrid,
    scene: &Scene,
    range: std::ops::Range<u32>,
    n: u32,
    threads: usize,
) -> Option<(u32, f64, Vec<u32>)> {
    if range.is_empty() {
        return None;
    }
    let end = (range.start + n).min(range.end);
    let t = Instant::now();
    let changes = cg.add_volumes(scene, range.start..end, threads);
    Some((end, ms(t), changes.cells))
}

/// A replay's sums over its batches, ms.
#[derive(Default)]
struct Sums {
    classify: f64,
    update: f64,
    prepare: f64,
    /// The host's work beside the frames (overlapped replays).
    host: f64,
    cast: f64,
    frame: f64,
    /// Updates that uploaded the scene again whole / grew a buffer on the
    /// device.
    rebuilt: usize,
    grown: usize,
}

impl Sums {
    fn add(&mut self, classify: f64, u: &cast_vulkan::UpdateStats, cast: f64, frame: f64) {
        self.rebuilt += usize::from(u.rebuilt);
        self.grown += usize::from(u.grown);
        self.classify += classify;
        self.update += u.ms;
        self.prepare += u.prepare_ms;
        self.cast += cast;
        self.frame += frame;
    }
}

/// One update of the live scene by the cells `changed` (volumes before
/// `end` classified); a scene that outgrows a binding continues on a
/// coarser grid, uploaded whole (timed as the update).
#[allow(clippy::too_many_arguments)]
fn update_live_fitting(
    gpu: &mut cast_vulkan::Gpu,
    scene: &Scene,
    cg: &mut ClassifiedGrid,
    f64: bool,
    auto: bool,
    end: u32,
    threads: usize,
    changed: &[u32],
) -> Result<cast_vulkan::UpdateStats> {
    let update = if f64 {
        gpu.update_live::<f64>(scene, cg, changed)
    } else {
        gpu.update_live::<f32>(scene, cg, changed)
    };
    or_refit(gpu, scene, cg, f64, auto, end, threads, update)
}

/// An update's result; where the live scene outgrew a binding, it goes on
/// at a coarser grid, uploaded whole (timed as the update).
#[allow(clippy::too_many_arguments)]
fn or_refit(
    gpu: &mut cast_vulkan::Gpu,
    scene: &Scene,
    cg: &mut ClassifiedGrid,
    f64: bool,
    auto: bool,
    end: u32,
    threads: usize,
    update: Result<cast_vulkan::UpdateStats, cast_vulkan::VkError>,
) -> Result<cast_vulkan::UpdateStats> {
    match update {
        Err(e @ cast_vulkan::VkError::TooLarge { .. }) => {
            let t = Instant::now();
            upload_live_fitting(gpu, scene, cg, f64, auto, end, threads, Some(e))?;
            Ok(cast_vulkan::UpdateStats {
                rebuilt: true,
                ms: ms(t),
                ..Default::default()
            })
        }
        // A compacted pool that still fills most of a binding would be
        // compacted again within a few hundred volumes, each a whole
        // upload (lavapipe's 128 MiB: three or four of ~1 s before each
        // coarser grid of a menger:5 replay): on to the coarser grid now.
        Ok(s) if s.rebuilt && auto => {
            let point = if f64 { 24 } else { 12 };
            let bytes = grid::CellRefs::ref_count(&*cg) as u64 * point;
            let limit = gpu.binding_limit();
            if bytes.saturating_mul(8) < limit.saturating_mul(7) {
                return Ok(s);
            }
            let t = Instant::now();
            let full = cast_vulkan::VkError::TooLarge {
                what: "ref_points (compacted, over 7/8 of one binding)",
                bytes,
                limit,
            };
            upload_live_fitting(gpu, scene, cg, f64, auto, end, threads, Some(full))?;
            Ok(cast_vulkan::UpdateStats {
                ms: s.ms + ms(t),
                ..s
            })
        }
        r => Ok(r?),
    }
}

/// A replay's summary line: its sums `[classify, update, cast, frame]` (ms)
/// over `batches` batches of `batch_size` volumes, `added` volumes since
/// `start`, and the grid it ended on.
fn replay_summary(
    (scene, caster, precision): (&Scene, &str, Precision),
    device: String,
    cg: &ClassifiedGrid,
    (batch_size, batches, added, start): (usize, usize, f64, Instant),
    [classify, update, cast, frame]: [f64; 4],
) -> serde_json::Value {
    let wall = start.elapsed().as_secs_f64();
    serde_json::json!({
        "scene": scene.name, "caster": caster, "precision": precision.name(),
        "device": device, "batch_size": batch_size, "batches": batches,
        "grid": grid::CellRefs::shape(cg).dims,
        "volumes": added, "classify_ms": classify, "update_ms": update,
        "cast_ms": cast, "frame_ms": frame,
        "volumes_per_s_wall": added / wall.max(1e-9),
        "update_plus_cast_ms_per_batch": (update + cast) / (batches.max(1) as f64),
    })
}

/// `--animate N` with a CPU caster: the classified grid gains the volumes
/// N at a time; after each batch the grid is flattened again with the
/// reference points of the references it had reused (`Flat::renew`) and a
/// frame is cast. One JSON line per batch, then a summary line.
fn animate_cpu(
    scene: &Scene,
    camera: &Camera,
    res: Resolution,
    caster: &str,
    precision: Precision,
    replay: Replay,
    threads: usize,
) -> Result<()> {
    let (mut cg, from, last) = replay.start(scene, res, threads)?;
    let mut flat = cast_cpu::Flat::new(scene, &cg, precision);
    let (mut classify_sum, mut update_sum, mut cast_sum) = (0.0, 0.0, 0.0);
    let start = Instant::now();
    let (mut next, mut batch) = (from, 0);
    while next < last {
        let end = (next + replay.n as u32).min(last);
        let t = Instant::now();
        let changes = cg.add_volumes(scene, next..end, threads);
        let classify_ms = ms(t);
        let t = Instant::now();
        flat.update(scene, &cg, &changes.cells);
        let update_ms = ms(t);
        let t = Instant::now();
        let hits = cast_cpu::cast(caster, scene, Some(&flat), precision, camera, threads)?;
        let cast_ms = ms(t);
        classify_sum += classify_ms;
        update_sum += update_ms;
        cast_sum += cast_ms;
        println!(
            "{}",
            serde_json::json!({
                "batch": batch, "volumes": end - 1, "classify_ms": classify_ms,
                "line": replay.line(end - 1),
                "update_ms": update_ms, "cells": changes.cells.len(), "cast_ms": cast_ms,
                "frame_ms": cast_ms, "hit_pixels": hits.hit_count(),
                "grid": grid::CellRefs::shape(&cg).dims,
            })
        );
        next = end;
        batch += 1;
    }
    let added = (next - from) as f64;
    let summary = replay_summary(
        (scene, caster, precision),
        cpu_device(threads),
        &cg,
        (replay.n, batch, added, start),
        [classify_sum, update_sum, cast_sum, cast_sum],
    );
    println!("{summary}");
    Ok(())
}

/// Compares `hits` with a reference: `exact` (analytic for Menger scenes,
/// else the oracle), `cpu-oracle`, or an EXR file (no grazing mask then).
pub fn accuracy_against(
    reference: &str,
    scene: &Scene,
    camera: &Camera,
    hits: &grid::HitBuffer,
    precision: Precision,
    threads: usize,
) -> Result<(String, cast_cpu::verify::accuracy::Accuracy)> {
    use cast_cpu::verify::accuracy::{allowance, compare, Tolerance};
    use cast_cpu::verify::reference::Reference;
    let extent = scene.bounds().extent().max_element();
    let (name, r) = match reference {
        "exact" => {
            let r = Reference::for_scene(scene, camera);
            let name = if matches!(r, Reference::Menger { .. }) {
                "menger-exact"
            } else {
                "cpu-oracle"
            };
            (name.to_string(), Some(r))
        }
        "cpu-oracle" => (
            "cpu-oracle".to_string(),
            Some(Reference::oracle(scene, camera)),
        ),
        file => (file.to_string(), None),
    };
    let (ref_hits, grazing) = match &r {
        Some(r) => {
            let p = Progress::new("reference frame");
            p.update(0.0);
            let h = r.frame(camera, threads);
            let g = allowance(
                r,
                camera,
                &Tolerance::new(Precision::F32, camera, extent),
                threads,
            );
            p.finish();
            (h, Some(g))
        }
        None => (io::read_exr(Path::new(reference))?, None),
    };
    if (ref_hits.width, ref_hits.height) != (hits.width, hits.height) {
        bail!(
            "reference {}x{} does not match the image {}x{}",
            ref_hits.width,
            ref_hits.height,
            hits.width,
            hits.height
        );
    }
    let tol = Tolerance::new(precision, camera, extent);
    Ok((name, compare(hits, &ref_hits, &tol, grazing.as_ref())))
}
