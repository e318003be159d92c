//! `cargo xtask view`: the interactive viewer.
//!
//! A window (winit) presenting the caster's output on the same Vulkan
//! device through a swapchain ([`cast_vulkan::Presenter`]: the image is
//! shaded on the device and never read back for display). Orbit / pan /
//! zoom with the mouse; keys switch caster and precision, reset the camera,
//! take screenshots and toggle the overlays; console commands on stdin
//! ([`console`]). The CPU casters' images go through the same presentation
//! (uploaded hit buffers). Casting happens only when something changed:
//! an idle viewer waits for events and uses no GPU.

pub mod console;
pub mod orbit;
mod playback;
mod raster;
pub mod text;

use crate::args::{self, Args, Arity};
use crate::color::{paint, palette, write_picture, ColorBy, Tint};
use crate::render::{camera, load_scene_job_as, median, ms, resolution};
use crate::world::World;
use anyhow::{anyhow, bail, Context, Result};
use cast_vulkan::{Gpu, Presented, Presenter, Settings};
use console::{Command, Goto};
use grid::glam::DVec3;
use grid::{io, Camera, HitBuffer, Precision, PrecisionMode, Resolution};
use orbit::Orbit;
use std::collections::VecDeque;
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;
use winit::application::ApplicationHandler;
use winit::dpi::{PhysicalPosition, PhysicalSize};
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{Key, ModifiersState, NamedKey};
use winit::raw_window_handle::{HasDisplayHandle, HasWindowHandle};
use winit::window::{Window, WindowId};

const FLAGS: &[(&str, Arity)] = &[
    ("caster", Arity::One),
    ("precision", Arity::One),
    ("threads", Arity::One),
    ("device", Arity::One),
    ("workgroup", Arity::One),
    ("memory-budget", Arity::One),
    ("set", Arity::Many),
    ("overlay", Arity::One),
    ("animate", Arity::One),
    ("validation", Arity::Switch),
    ("no-text", Arity::Switch),
    ("color-by", Arity::One),
];

/// The casters the viewer casts with (its scene is the classified grid),
/// the Vulkan ones first: what the `C` key cycles through.
fn viewer_casters() -> Vec<&'static str> {
    let on_grid: Vec<_> = crate::casters::all()
        .filter(|c| c.grid == cast_cpu::GridNeed::Classified)
        .collect();
    let (vk, cpu): (Vec<_>, Vec<_>) = on_grid.into_iter().partition(|c| c.device);
    vk.iter().chain(&cpu).map(|c| c.name).collect()
}

/// What the last frame took.
#[derive(Clone, Copy, Debug, Default)]
struct Timing {
    /// GPU time of the cast (timestamps; CPU casters: wall time), ms.
    cast_ms: f64,
    /// The cast call on the host, read-back included, ms.
    frame_ms: f64,
    /// The presentation submission, ms.
    present_ms: f64,
    /// Volumes added before the frame and their update time, ms.
    update_ms: f64,
    /// `color-by deviation`: the distances of the frame's points, ms.
    deviation_ms: f64,
}

/// The tool's (and the `--overlay` mesh's) colour.
const TOOL_COLOR: [f32; 3] = [0.95, 0.45, 0.1];

/// The software presentation (no usable Vulkan): the window's pixels
/// written by the host.
struct Soft {
    _context: softbuffer::Context<Arc<Window>>,
    surface: softbuffer::Surface<Arc<Window>, Arc<Window>>,
    /// The last image shown, R, G, B, A (screenshots).
    view: Vec<u8>,
    size: (u32, u32),
}

impl Soft {
    fn new(window: &Arc<Window>) -> Result<Self> {
        let context = softbuffer::Context::new(window.clone())
            .map_err(|e| anyhow!("software presentation: {e}"))?;
        let surface = softbuffer::Surface::new(&context, window.clone())
            .map_err(|e| anyhow!("software presentation: {e}"))?;
        let s = window.inner_size();
        let mut soft = Self {
            _context: context,
            surface,
            view: Vec::new(),
            size: (0, 0),
        };
        soft.resize(s.width, s.height)?;
        Ok(soft)
    }

    fn resize(&mut self, w: u32, h: u32) -> Result<()> {
        let (w, h) = (w.max(1), h.max(1));
        let nz = |x: u32| std::num::NonZeroU32::new(x).expect("at least 1");
        self.surface
            .resize(nz(w), nz(h))
            .map_err(|e| anyhow!("software presentation: {e}"))?;
        self.size = (w, h);
        Ok(())
    }

    /// Shows `pixels` (R, G, B bytes per pixel of a `scale`-reduced
    /// image) with the text overlay blended as `present.comp` does.
    fn present(&mut self, pixels: &[u8], scale: u32, mask: &text::Mask) -> Result<f64> {
        let t = Instant::now();
        let (w, h) = self.size;
        let sw = w.div_ceil(scale);
        let mut view = vec![0u8; (w * h * 4) as usize];
        for j in 0..h {
            for i in 0..w {
                let at = 3 * ((j / scale) * sw + i / scale) as usize;
                let mut rgb = match pixels.get(at..at + 3) {
                    Some(p) => [p[0], p[1], p[2]].map(f64::from),
                    None => [0.0; 3],
                };
                if i < mask.width && j < mask.height {
                    rgb = if mask.coverage[(j * mask.width + i) as usize] != 0 {
                        [255.0, 230.0, 90.0]
                    } else {
                        rgb.map(|c| c * 0.35)
                    };
                }
                let k = ((j * w + i) * 4) as usize;
                view[k..k + 4].copy_from_slice(&[
                    rgb[0].round() as u8,
                    rgb[1].round() as u8,
                    rgb[2].round() as u8,
                    255,
                ]);
            }
        }
        let mut buf = self
            .surface
            .buffer_mut()
            .map_err(|e| anyhow!("software presentation: {e}"))?;
        for (d, p) in buf.iter_mut().zip(view.chunks_exact(4)) {
            *d = (p[0] as u32) << 16 | (p[1] as u32) << 8 | p[2] as u32;
        }
        buf.present()
            .map_err(|e| anyhow!("software presentation: {e}"))?;
        self.view = view;
        Ok(t.elapsed().as_secs_f64() * 1e3)
    }
}

/// The running viewer.
struct Viewer {
    world: World,
    res: Resolution,
    threads: usize,
    settings: Settings,
    caster: String,
    mode: PrecisionMode,
    camera: Camera,
    home: Camera,
    orbit: Orbit,
    window: Option<Arc<Window>>,
    gpu: Option<Gpu>,
    presenter: Option<Presenter>,
    /// Without a usable Vulkan device: the CPU caster's image drawn by
    /// softbuffer.
    soft: Option<Soft>,
    /// The last cast's hit buffer (screenshots): a CPU caster's, or read
    /// from the device on demand (a Vulkan caster's frame stays there).
    hits: Option<HitBuffer>,
    /// The camera of the last Vulkan cast, whose answers the device holds.
    on_device: Option<Camera>,
    timing: Timing,
    needs_cast: bool,
    needs_present: bool,
    /// Volumes per frame while replaying.
    animate: Option<u32>,
    text_on: bool,
    tool_on: bool,
    /// The `--overlay` mesh (else the last added volume is the tool).
    overlay_mesh: Option<Vec<[DVec3; 3]>>,
    /// What the presenter's mesh shows: `Some(None)` none, `Some(Some(n))`
    /// the tool of `n` volumes (0: the `--overlay` mesh); `None`: not set.
    mesh_for: Option<Option<MeshKey>>,
    /// Without Vulkan: the overlay mesh's triangles, drawn by the host
    /// (`raster`) into the software presentation.
    soft_mesh: Vec<[DVec3; 3]>,
    pending: VecDeque<Command>,
    drag: Option<MouseButton>,
    cursor: PhysicalPosition<f64>,
    modifiers: ModifiersState,
    shots: u32,
    error: Option<anyhow::Error>,
    frames: u64,
    /// `bench N`: frames left and the samples so far (cast, frame,
    /// present, whole window frame; ms).
    bench: Option<(usize, Vec<[f64; 4]>)>,
    /// The caster was not chosen by the user (see [`Viewer::open`]).
    auto_caster: bool,
    /// The last mouse motion of the camera (drag or wheel).
    moved: Option<Instant>,
    /// The pixel size of the last cast (1: full resolution).
    scale: u32,
    /// Cast time of the last full-resolution frame, ms.
    full_ms: f64,
    /// The scene's machining job, if it is one (colours by tool, line...).
    job: Option<crate::job::JobInfo>,
    /// `color-by`: what the colours tell apart (`None`: gray).
    color_by: Option<ColorBy>,
    /// Its colour of each structure.
    colors: Option<Vec<[f32; 3]>>,
    /// `--design`: the part to compare with (`color-by deviation`).
    design: Option<crate::deviation::DesignView>,
    /// Whether the design's tree is on the device for its deviation
    /// query (`None`: not tried yet; false: no f64, or too large).
    design_on_device: Option<bool>,
    /// By deviation: the last cast's distances and colours, per pixel.
    deviation: Option<(crate::deviation::Deviations, Vec<[f32; 3]>)>,
    /// Where the mouse button went down (a release there is a click).
    press_at: Option<PhysicalPosition<f64>>,
    /// The program line `goto` or `step` went to (else the last added
    /// volume's last line counts).
    line: Option<usize>,
    /// A job's position in its moves (moves done, the fraction the part of
    /// the current one): where `goto`, `step` and `play` put it.
    pos: Option<f64>,
    /// Playing since this instant (the last frame's), at `speed`.
    playing: Option<Instant>,
    speed: playback::Speed,
    /// The tools as solids, made on first use (the tool drawn where it is).
    solids: std::collections::HashMap<u32, gcode_job::ToolSolid>,
}

/// What the overlay mesh shows.
#[derive(Clone, Copy, Debug, PartialEq)]
enum MeshKey {
    /// The `--overlay` mesh.
    Overlay,
    /// The last volume added (its sweep), of this many structures.
    LastVolume(u32),
    /// A job's tool with its tip here (the bits of x, y, z).
    Tool(u32, [u64; 3]),
}

/// `color-by deviation` without a design.
const NO_DESIGN: &str =
    "color-by deviation compares with a design: start the viewer with --design PART";

/// A frame time the mouse still feels as immediate, ms.
const INTERACTIVE_MS: f64 = 40.0;
/// Without motion for this long, the image is cast at full resolution.
const SETTLE: std::time::Duration = std::time::Duration::from_millis(150);

/// The pixel size that brings a full-resolution cast of `full_ms` under
/// [`INTERACTIVE_MS`] (the cast's work scales with its pixels), 1 to 8.
fn interactive_scale(full_ms: f64) -> u32 {
    if full_ms <= INTERACTIVE_MS {
        return 1;
    }
    ((full_ms / INTERACTIVE_MS).sqrt().ceil() as u32).clamp(1, 8)
}

/// A job in the viewer is played line by line: its volumes by lines
/// (`--merge lines`, the only merge it takes).
fn by_lines(a: &Args) -> Result<gcode_job::Merge> {
    if a.get("merge").is_some_and(|m| m != "lines") {
        bail!("--merge: the viewer plays a job line by line (--merge lines)");
    }
    Ok(gcode_job::Merge::Lines)
}

/// Runs `view`.
pub fn run(argv: &[String]) -> Result<()> {
    let a = Args::parse(
        argv,
        &args::flags(&[
            FLAGS,
            args::SCENE_FLAGS,
            args::CAMERA_FLAGS,
            crate::deviation::FLAGS,
        ]),
    )?;
    let threads: usize = match a.parse_opt::<usize>("threads")? {
        Some(0) => bail!("--threads must be at least 1"),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let (scene, job) = load_scene_job_as(&a, by_lines(&a)?)?;
    let design = crate::deviation::DesignView::load(&a, &scene)?;
    let color_by = match (a.get("color-by"), &design) {
        (None, Some(_)) => Some(ColorBy::Deviation),
        (c, _) => c.map(ColorBy::parse).transpose()?,
    };
    if color_by == Some(ColorBy::Deviation) && design.is_none() {
        bail!("{NO_DESIGN}");
    }
    let colors = match color_by {
        Some(by) => Some(palette(by, scene.structure_count(), job.as_ref())?.0),
        None => None,
    };
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    let mut cam = camera(&a, &scene)?;
    if cam.ortho.is_some() {
        bail!("the viewer shows pinhole views: an orthographic camera (--ortho, a scene file's `ortho`) is for render and heightmap");
    }
    if a.get("size").is_none() {
        (cam.width, cam.height) = (1280, 800);
    }
    let res = resolution(&a, &scene)?;
    let mut settings = Settings::default();
    if let Some(d) = a.get("device") {
        settings.set("device", d)?;
    }
    if let Some(w) = a.get("workgroup") {
        settings.set("workgroup", w)?;
    }
    if let Some(b) = a.get("memory-budget") {
        settings.set("memory-budget", b)?;
    }
    settings.validation = a.has("validation");
    for kv in a.all("set") {
        settings.parse(&kv)?;
    }
    // No caster asked for: the Vulkan one, unless the device turns out to
    // be a CPU implementation (then cpu-single is faster; see `open`).
    let auto_caster = a.get("caster").is_none();
    let caster = a.get("caster").unwrap_or(cast_vulkan::DEFAULT_CASTER);
    check_caster(caster)?;
    let mode: PrecisionMode = a
        .get("precision")
        .unwrap_or("f32")
        .parse()
        .map_err(anyhow::Error::msg)?;
    let overlay_mesh = match a.get("overlay") {
        None => None,
        Some(f) => {
            let m = io::load_mesh(Path::new(f)).with_context(|| format!("--overlay {f}"))?;
            Some(
                m.triangles
                    .iter()
                    .map(|t| t.map(|i| m.positions[i as usize]))
                    .collect(),
            )
        }
    };
    let animate = a.parse_opt::<u32>("animate")?;
    if animate == Some(0) {
        bail!("--animate must be at least 1");
    }
    let world = World::new(scene, res, threads, animate.is_none(), job.is_some())?;
    let mut viewer = Viewer {
        world,
        res,
        threads,
        settings,
        caster: caster.to_string(),
        mode,
        camera: cam,
        home: cam,
        orbit: Orbit::from_camera(&cam),
        window: None,
        gpu: None,
        presenter: None,
        soft: None,
        hits: None,
        on_device: None,
        timing: Timing::default(),
        needs_cast: true,
        needs_present: true,
        animate,
        text_on: !a.has("no-text"),
        tool_on: true,
        overlay_mesh,
        mesh_for: None,
        soft_mesh: Vec::new(),
        pending: VecDeque::new(),
        drag: None,
        cursor: PhysicalPosition::new(0.0, 0.0),
        modifiers: ModifiersState::empty(),
        shots: 0,
        error: None,
        frames: 0,
        bench: None,
        auto_caster,
        moved: None,
        scale: 1,
        full_ms: 0.0,
        job,
        color_by,
        colors,
        design,
        design_on_device: None,
        deviation: None,
        press_at: None,
        line: None,
        pos: None,
        playing: None,
        speed: playback::Speed::Moves(100.0),
        solids: std::collections::HashMap::new(),
    };
    // The camera stays exactly as given (the orbit's eye would differ in
    // the last bits) until the mouse moves it.
    let event_loop = EventLoop::<Command>::with_user_event()
        .build()
        .map_err(|e| anyhow!("cannot open a window: {e} (is DISPLAY set?)"))?;
    event_loop.set_control_flow(ControlFlow::Wait);
    let proxy = event_loop.create_proxy();
    // The console: one thread reads stdin and hands commands to the loop;
    // at the end of input it stops (the window stays).
    std::thread::spawn(move || {
        for line in std::io::stdin().lock().lines() {
            let Ok(line) = line else { break };
            match console::parse(&line) {
                Ok(Some(c)) => {
                    if proxy.send_event(c).is_err() {
                        break;
                    }
                }
                Ok(None) => {}
                Err(e) => eprintln!("error: {e}"),
            }
        }
    });
    event_loop
        .run_app(&mut viewer)
        .map_err(|e| anyhow!("event loop: {e}"))?;
    // The presenter (its surface and swapchain) goes before the window.
    drop(viewer.presenter.take());
    if let Some(g) = &viewer.gpu {
        let m = g.validation_messages();
        if !m.is_empty() && viewer.error.is_none() {
            bail!("{} validation messages, the first: {}", m.len(), m[0]);
        }
    }
    match viewer.error.take() {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

fn check_caster(name: &str) -> Result<()> {
    let known = viewer_casters();
    if known.contains(&name) {
        Ok(())
    } else {
        bail!("the viewer casts with {} (not `{name}`)", known.join(", "))
    }
}

impl Viewer {
    fn fail(&mut self, el: &ActiveEventLoop, e: anyhow::Error) {
        self.error = Some(e);
        el.exit();
    }

    fn request(&self) {
        if let Some(w) = &self.window {
            w.request_redraw();
        }
    }

    fn device_name(&self) -> String {
        match (&self.gpu, &self.soft) {
            (Some(g), _) => g.info().name.clone(),
            (None, Some(_)) => "software (no Vulkan)".into(),
            _ => String::new(),
        }
    }

    fn status_line(&self) -> String {
        let deviation = match &self.deviation {
            Some((d, _)) => format!(" | {}", d.describe()),
            None => String::new(),
        };
        format!(
            "{} {} | cast {:.2} ms | frame {:.1} ms | present {:.2} ms | {} | {}/{} volumes | eye {:.4},{:.4},{:.4} | {}x{} at 1/{} | {} casts",
            self.caster,
            self.mode.name(),
            self.timing.cast_ms,
            self.timing.frame_ms,
            self.timing.present_ms,
            self.device_name(),
            self.world.added - 1,
            self.world.scene.structure_count() - 1,
            self.camera.eye.x,
            self.camera.eye.y,
            self.camera.eye.z,
            self.camera.width,
            self.camera.height,
            self.scale,
            self.frames
        ) + &deviation
    }

    fn text_lines(&self) -> Vec<String> {
        let mut v = vec![
            format!(
                "{} {}  cast {:.2} ms  frame {:.1} ms",
                self.caster,
                self.mode.name(),
                self.timing.cast_ms,
                self.timing.frame_ms
            ),
            self.device_name(),
            format!(
                "{} of {} volumes  {} triangles  {}x{}",
                self.world.added - 1,
                self.world.scene.structure_count() - 1,
                self.world.scene.triangle_count(),
                self.camera.width,
                self.camera.height
            ),
        ];
        if let Some(n) = self.animate {
            v.push(format!(
                "replaying {n} per frame  update {:.2} ms",
                self.timing.update_ms
            ));
        }
        if let Some((d, _)) = &self.deviation {
            v.push(format!("design: {}", d.describe()));
        }
        // A job: the line reached and its neighbours.
        if let (Some(j), Some(l)) = (&self.job, self.current_line()) {
            for k in l.saturating_sub(1).max(1)..=(l + 1).min(j.source.len()) {
                let mark = if k == l { '>' } else { ' ' };
                let text: String = j.source[k - 1].chars().take(60).collect();
                v.push(format!("{mark}{k:>6} {text}"));
            }
        }
        v
    }

    /// Creates the window, the device driver and the presenter.
    fn open(&mut self, el: &ActiveEventLoop) -> Result<()> {
        let attrs = Window::default_attributes()
            .with_title(format!("subcast — {}", self.world.scene.name))
            .with_inner_size(PhysicalSize::new(self.camera.width, self.camera.height));
        let window = Arc::new(el.create_window(attrs).context("creating the window")?);
        let display = window
            .display_handle()
            .map_err(|e| anyhow!("display handle: {e}"))?
            .as_raw();
        let handle = window
            .window_handle()
            .map_err(|e| anyhow!("window handle: {e}"))?
            .as_raw();
        let size = window.inner_size();
        let vulkan = Gpu::for_display(&self.settings, display).and_then(|mut gpu| {
            // SAFETY: the window (and its display) outlive the presenter,
            // which `run` drops after the event loop returns; the window
            // is dropped with the viewer after that.
            let p = unsafe {
                Presenter::for_window(&mut gpu, display, handle, size.width, size.height)
            };
            p.map(|p| (gpu, p))
        });
        let (mut gpu, mut p) = match vulkan {
            Ok(v) => v,
            Err(e) => {
                // No GPU usable: the CPU caster's image, drawn by the host.
                eprintln!(
                    "viewer: no Vulkan presentation ({e}); showing {} in software",
                    cast_cpu::DEFAULT_CASTER
                );
                if cast_vulkan::find(&self.caster).is_some() {
                    self.caster = cast_cpu::DEFAULT_CASTER.to_string();
                }
                let soft = Soft::new(&window)?;
                (self.camera.width, self.camera.height) = soft.size;
                self.soft = Some(soft);
                self.window = Some(window);
                return Ok(());
            }
        };
        p.set_colors(&mut gpu, &self.world.scene, self.colors.as_deref())?;
        (self.camera.width, self.camera.height) = p.size();
        eprintln!("viewer: {} on {}", self.world.scene.name, gpu.info());
        // No GPU, only a CPU implementation of Vulkan (lavapipe): the CPU
        // caster is several times faster there; its image is presented
        // the same way.
        if self.auto_caster && gpu.info().kind == cast_vulkan::DeviceKind::Cpu {
            self.caster = cast_cpu::DEFAULT_CASTER.to_string();
            eprintln!(
                "viewer: {} is a CPU device: casting with {} (C switches caster)",
                gpu.info().name,
                self.caster
            );
        }
        self.gpu = Some(gpu);
        self.presenter = Some(p);
        self.window = Some(window);
        Ok(())
    }

    /// Applies one console command (a screenshot waits in [`Viewer::drain`]
    /// until the frame is current).
    fn command(&mut self, el: &ActiveEventLoop, c: Command) -> Result<()> {
        match c {
            Command::Quit => el.exit(),
            Command::Help => print!("{}", console::HELP),
            Command::Status => println!("{}", self.status_line()),
            Command::Bench(n) => {
                self.bench = Some((n, Vec::new()));
                self.needs_cast = true;
            }
            Command::Load(spec) => {
                let a = Args::parse(
                    std::slice::from_ref(&spec),
                    &args::flags(&[FLAGS, args::SCENE_FLAGS, args::CAMERA_FLAGS]),
                )?;
                let (scene, job) = load_scene_job_as(&a, by_lines(&a)?)?;
                let res = scene.resolution.map_or(Resolution::Auto, Resolution::Fixed);
                self.res = res;
                let cam = Camera {
                    width: self.camera.width,
                    height: self.camera.height,
                    // The viewer shows pinhole views only.
                    ortho: None,
                    ..scene.camera.unwrap_or_default()
                };
                self.world = World::new(scene, self.res, self.threads, true, job.is_some())?;
                self.job = job;
                self.line = None;
                // The colours of the new scene, or gray where it cannot
                // have them (no job).
                if let Err(e) = self.recolor() {
                    eprintln!("{e}: shown in gray");
                    self.color_by = None;
                    self.recolor()?;
                }
                self.home = cam;
                self.set_camera(cam);
                self.animate = None;
                self.mesh_for = None;
                if let Some(w) = &self.window {
                    w.set_title(&format!("subcast — {}", self.world.scene.name));
                }
                println!("loaded {}", self.world.scene.name);
            }
            Command::Subtract(file) => {
                let mesh = io::load_mesh(Path::new(&file))?;
                let id = self.world.scene.add_volume(mesh, &file)?;
                self.line = None;
                self.recolor()?;
                // Merge everything up to and including the new volume.
                let n = id + 1 - self.world.added;
                let t = Instant::now();
                self.world.add(self.gpu.as_mut(), n, self.threads)?;
                self.timing.update_ms = ms(t);
                self.needs_cast = true;
                println!("subtracted {file} (volume {id})");
            }
            Command::Caster(name) => {
                check_caster(&name)?;
                if self.gpu.is_none() && cast_vulkan::find(&name).is_some() {
                    bail!("no Vulkan device: the viewer casts with the CPU casters here");
                }
                self.caster = name;
                self.needs_cast = true;
            }
            Command::Precision(p) => {
                self.mode = p.parse::<PrecisionMode>().map_err(anyhow::Error::msg)?;
                self.needs_cast = true;
            }
            Command::Set(k, v) => {
                if matches!(k.as_str(), "device" | "validation") {
                    bail!("`{k}` is fixed for the window's life: start the viewer with --{k}");
                }
                if k == "caster" {
                    return self.command(el, Command::Caster(v));
                }
                if k == "precision" {
                    return self.command(el, Command::Precision(v));
                }
                let g = self.gpu.as_mut().ok_or_else(|| anyhow!("no device yet"))?;
                if k == "memory-budget" && (v == "auto" || v.is_empty()) {
                    g.settings_mut().memory_budget = None;
                } else {
                    g.settings_mut().set(&k, &v)?;
                }
                if k == "memory-budget" || k == "max-binding" {
                    self.world.live = [false; 2];
                    self.world.fixed = [None; 2];
                    self.world.no_live = [false; 2];
                }
                self.needs_cast = true;
            }
            Command::Reload(dir) => {
                let dir = dir.map_or_else(cast_vulkan::shaders::source_dir, PathBuf::from);
                let g = self.gpu.as_mut().ok_or_else(|| anyhow!("no device yet"))?;
                let n = g.reload(&dir)?;
                println!("reloaded {n} shader variants from {}", dir.display());
                self.needs_cast = true;
            }
            Command::Animate(n) => {
                if n == 0 {
                    self.animate = None;
                } else {
                    if self.world.added as usize == self.world.scene.structure_count() {
                        self.world.restart();
                    }
                    self.animate = Some(n as u32);
                    self.line = None;
                    self.needs_cast = true;
                }
            }
            Command::Screenshot(stem) => self.screenshot(&stem)?,
            Command::Eye(e) => {
                let mut c = self.camera;
                c.eye = DVec3::from_array(e);
                self.set_camera(c);
            }
            Command::Target(t) => {
                let mut c = self.camera;
                c.target = DVec3::from_array(t);
                self.set_camera(c);
            }
            Command::Fovy(f) => {
                self.camera.fovy_deg = f;
                self.needs_cast = true;
            }
            Command::Drag(orbit, dx, dy) => {
                if orbit {
                    self.orbit.rotate(dx, dy);
                } else {
                    self.orbit.pan(&self.camera, dx, dy);
                }
                self.orbit.apply(&mut self.camera);
                self.moved = Some(Instant::now());
                self.needs_cast = true;
            }
            Command::Zoom(steps) => {
                self.orbit.zoom(steps);
                self.orbit.apply(&mut self.camera);
                self.moved = Some(Instant::now());
                self.needs_cast = true;
            }
            Command::Reset => {
                let mut c = self.home;
                (c.width, c.height) = (self.camera.width, self.camera.height);
                self.set_camera(c);
            }
            Command::Overlay(on) => {
                self.text_on = on;
                self.needs_present = true;
            }
            Command::Tool(on) => {
                self.tool_on = on;
                self.mesh_for = None;
                self.needs_present = true;
            }
            Command::Pick(x, y) => {
                let cam = self.camera;
                if x >= cam.width || y >= cam.height {
                    bail!(
                        "pick {x} {y}: outside the {}x{} window",
                        cam.width,
                        cam.height
                    );
                }
                let hits = self.last_hits()?;
                let mut v =
                    crate::pick::pick(&self.world.scene, self.job.as_ref(), &cam, &hits, (x, y));
                if let Some((dev, _)) = &self.deviation {
                    crate::pick::add_deviation(&mut v, dev, &hits, (x, y));
                }
                println!("{}", crate::pick::describe(&v));
            }
            Command::Goto(g) => {
                let j = self.job_for("goto")?;
                let lines = j.lines.max(1);
                let line = match g {
                    Goto::Line(l) => l.min(lines),
                    Goto::Fraction(f) => ((f * lines as f64).round() as usize).min(lines),
                    Goto::End => lines,
                };
                self.show_line(line)?;
            }
            Command::Step(n) => {
                let j = self.job_for("step")?;
                let lines = j.lines.max(1) as i64;
                let from = self.current_line().unwrap_or(0) as i64;
                self.show_line((from + n).clamp(0, lines) as usize)?;
            }
            Command::Play(on) => {
                let j = self.job_for("play")?;
                let end = j.job.program.moves.len() as f64;
                if on {
                    // From the start again where the program was played out.
                    if self.pos.is_none_or(|p| p >= end) {
                        self.pos = Some(0.0);
                    }
                    self.animate = None;
                    self.playing = Some(Instant::now());
                    self.needs_cast = true;
                    println!("playing");
                } else {
                    self.playing = None;
                    println!("paused at line {}", self.current_line().unwrap_or(0));
                }
            }
            Command::Speed(v) => {
                self.speed = v.map_or(playback::Speed::RealTime, playback::Speed::Moves);
                println!("speed {v:?}");
            }
            Command::ColorBy(kind) => {
                let old = self.color_by;
                self.color_by = kind.as_deref().map(ColorBy::parse).transpose()?;
                if let Err(e) = self.recolor() {
                    self.color_by = old;
                    return Err(e);
                }
                println!("color-by {}", self.color_by.map_or("off", ColorBy::name));
            }
        }
        Ok(())
    }

    /// The triangles of tool `t` with its tip at `tip` (none where the
    /// table lacks it).
    fn tool_at(&mut self, t: u32, tip: DVec3) -> Vec<[DVec3; 3]> {
        let Some(j) = &self.job else {
            return Vec::new();
        };
        let Some(tool) = j.tools.get(t) else {
            return Vec::new();
        };
        let solid = self
            .solids
            .entry(t)
            .or_insert_with(|| gcode_job::ToolSolid::new(tool, j.tolerance.max(0.05)));
        let m = solid.at(tip);
        m.triangles
            .iter()
            .map(|t| t.map(|i| m.positions[i as usize]))
            .collect()
    }

    /// The scene's machining job, for command `cmd` (an error naming it
    /// where the scene is none).
    fn job_for(&self, cmd: &str) -> Result<&crate::job::JobInfo> {
        self.job.as_ref().ok_or_else(|| {
            anyhow!("{cmd}: the scene is no machining job (give --gcode and --tools, or a scene file with [job])")
        })
    }

    /// The machining job as it stands after program line `line`.
    fn show_line(&mut self, line: usize) -> Result<()> {
        let j = self
            .job
            .as_ref()
            .ok_or_else(|| anyhow!("no machining job"))?;
        let target = j.structures_after(line);
        self.pos = Some(j.moves_after(line) as f64);
        let t = Instant::now();
        self.animate = None;
        let how = self.world.go_to(self.gpu.as_mut(), target, self.threads)?;
        self.timing.update_ms = ms(t);
        self.line = Some(line);
        self.mesh_for = None;
        self.needs_cast = true;
        println!(
            "at line {line} ({} of {} volumes, {:.1} ms, {how})",
            self.world.added - j.first_structure.min(self.world.added),
            j.cuts.len(),
            self.timing.update_ms
        );
        Ok(())
    }

    /// The program line the picture shows: where `goto`/`step` went, else
    /// the last line of the last volume added (a job only).
    fn current_line(&self) -> Option<usize> {
        let j = self.job.as_ref()?;
        self.line.or_else(|| {
            Some(
                self.world
                    .added
                    .checked_sub(1)
                    .and_then(|s| j.cut_of(s))
                    .map_or(0, |c| c.lines.1),
            )
        })
    }

    /// The colours of `color_by` for the scene as it is now (gray where
    /// none), on the presenter too; an error (a colour a scene cannot
    /// have) changes nothing.
    fn recolor(&mut self) -> Result<()> {
        let by_pixel = self.color_by == Some(ColorBy::Deviation);
        if by_pixel && self.design.is_none() {
            bail!("{NO_DESIGN}");
        }
        let colors = match self.color_by {
            Some(by) => Some(palette(by, self.world.scene.structure_count(), self.job.as_ref())?.0),
            None => None,
        };
        if !by_pixel && self.deviation.take().is_some() {
            if let (Some(g), Some(p)) = (self.gpu.as_mut(), self.presenter.as_mut()) {
                p.set_pixel_colors(g, None)?;
            }
        }
        if by_pixel && self.deviation.is_none() {
            // The distances come with the next cast.
            self.needs_cast = true;
        }
        self.colors = colors;
        if let (Some(g), Some(p)) = (self.gpu.as_mut(), self.presenter.as_mut()) {
            p.set_colors(g, &self.world.scene, self.colors.as_deref())?;
        }
        self.needs_present = true;
        Ok(())
    }

    fn set_camera(&mut self, c: Camera) {
        if let Err(e) = c.validate() {
            eprintln!("error: {e}; camera unchanged");
            return;
        }
        self.orbit = Orbit::from_camera(&c);
        self.camera = c;
        self.needs_cast = true;
    }

    /// The last cast's hit buffer: a CPU caster's, or read from the device.
    fn last_hits(&mut self) -> Result<HitBuffer> {
        Ok(match (&self.hits, &self.on_device, &mut self.gpu) {
            (Some(h), _, _) => h.clone(),
            (None, Some(c), Some(g)) => g.read_hits(c)?,
            _ => bail!("nothing cast yet"),
        })
    }

    /// Writes FILE.png and FILE.exr of the cast (what `render` writes for
    /// the same view) and FILE-view.png of the window.
    fn screenshot(&mut self, stem: &str) -> Result<()> {
        let stem = stem.strip_suffix(".png").unwrap_or(stem);
        let hits = self.last_hits()?;
        let (png, exr, view) = (
            PathBuf::from(format!("{stem}.png")),
            PathBuf::from(format!("{stem}.exr")),
            PathBuf::from(format!("{stem}-view.png")),
        );
        if let Some(d) = png.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
        }
        // As `render --png` writes it (with `--color-by`, in colour).
        let tint = match (&self.deviation, &self.colors) {
            (Some((_, c)), _) if c.len() == hits.len() => Some(Tint::Pixels(c)),
            (_, Some(c)) => Some(Tint::Structures(c)),
            _ => None,
        };
        write_picture(&png, &hits, &self.world.scene, &self.camera, tint)?;
        io::write_exr(&exr, &hits)?;
        let (rgba, (w, h)) = match &self.soft {
            Some(soft) => (soft.view.clone(), soft.size),
            None => {
                let (g, p) = parts(&mut self.gpu, &mut self.presenter)?;
                (p.read_view(g)?, p.size())
            }
        };
        write_rgb_png(&view, w, h, &rgba)?;
        println!(
            "screenshot {} {} {}",
            png.display(),
            exr.display(),
            view.display()
        );
        Ok(())
    }

    /// Casts (when something changed) and presents.
    fn frame(&mut self) -> Result<()> {
        if self.gpu.is_none() && self.soft.is_none() {
            return Ok(());
        }
        let t_frame = Instant::now();
        if self.bench.as_ref().is_some_and(|b| b.0 > 0) {
            self.orbit.rotate(3.0, 0.0);
            self.orbit.apply(&mut self.camera);
            self.needs_cast = true;
        }
        if let (Some(since), Some(j)) = (self.playing, &self.job) {
            let moves = &j.job.program.moves;
            let pos = playback::advance(
                moves,
                self.pos.unwrap_or(0.0),
                since.elapsed().as_secs_f64(),
                self.speed,
            );
            let target = j.structures_after_moves(pos.floor() as usize);
            self.pos = Some(pos);
            self.line = playback::tip(moves, pos).map(|t| t.2);
            self.playing = Some(Instant::now());
            if pos >= moves.len() as f64 {
                self.playing = None;
                println!("play done at line {}", self.line.unwrap_or(0));
            }
            let t = Instant::now();
            self.world.go_to(self.gpu.as_mut(), target, self.threads)?;
            self.timing.update_ms = ms(t);
            self.needs_cast = true;
        }
        if let Some(n) = self.animate {
            let t = Instant::now();
            let k = self.world.add(self.gpu.as_mut(), n, self.threads)?;
            self.timing.update_ms = ms(t);
            if k == 0 {
                self.animate = None;
                println!("replay done: {} volumes", self.world.added - 1);
            } else {
                self.needs_cast = true;
            }
        }
        // The tool overlay: a job's tool where the program is, else the
        // last added volume.
        let want_mesh = match (self.tool_on, &self.overlay_mesh, &self.job) {
            (false, ..) => None,
            (true, Some(_), _) => Some(MeshKey::Overlay),
            (true, None, Some(j)) => {
                let moves = &j.job.program.moves;
                playback::tip(moves, self.pos.unwrap_or(moves.len() as f64))
                    .map(|(p, tool, _)| MeshKey::Tool(tool, p.to_array().map(f64::to_bits)))
            }
            (true, None, None) => Some(MeshKey::LastVolume(self.world.added)),
        };
        if self.mesh_for != Some(want_mesh) {
            let tris = match want_mesh {
                None => Vec::new(),
                Some(MeshKey::Overlay) => self.overlay_mesh.clone().unwrap_or_default(),
                Some(MeshKey::LastVolume(_)) => self.world.last_tool(),
                Some(MeshKey::Tool(t, tip)) => {
                    self.tool_at(t, DVec3::from_array(tip.map(f64::from_bits)))
                }
            };
            if self.gpu.is_some() {
                let (g, p) = parts(&mut self.gpu, &mut self.presenter)?;
                p.set_mesh(g, &tris, TOOL_COLOR)?;
            } else {
                self.soft_mesh = tris;
            }
            self.mesh_for = Some(want_mesh);
            self.needs_present = true;
        }
        if self.needs_cast {
            // While the mouse moves the camera on a slow device: fewer,
            // larger pixels; full resolution once it rests.
            let moving = self.moved.is_some_and(|t| t.elapsed() < SETTLE);
            self.scale = if moving && self.bench.is_none() {
                interactive_scale(self.full_ms)
            } else {
                1
            };
            // Cleared first: a cast that fails is reported once and tried
            // again only when something changes (it used to be retried,
            // and reported, every frame).
            self.needs_cast = false;
            self.cast()?;
            if self.scale == 1 {
                self.full_ms = self.timing.cast_ms.max(self.timing.frame_ms);
            }
            self.needs_present = true;
            self.frames += 1;
        }
        let lines = if self.text_on {
            self.text_lines()
        } else {
            Vec::new()
        };
        let width = self.camera.width;
        let camera = self.camera;
        let mask = text::rasterise(&lines, 1, width);
        if let Some(soft) = &mut self.soft {
            let small = Camera {
                width: camera.width.div_ceil(self.scale),
                height: camera.height.div_ceil(self.scale),
                ..camera
            };
            let mut rgb = match &self.hits {
                Some(h) => {
                    let gray = h.shade(&self.world.scene, &small);
                    match (&self.deviation, &self.colors) {
                        (Some((_, c)), _) if c.len() == h.len() => paint(h, &gray, Tint::Pixels(c)),
                        (_, Some(c)) => paint(h, &gray, Tint::Structures(c)),
                        _ => gray.iter().flat_map(|&g| [g, g, g]).collect(),
                    }
                }
                None => Vec::new(),
            };
            if let Some(h) = &self.hits {
                raster::draw(&mut rgb, &h.depth, &small, &self.soft_mesh, TOOL_COLOR);
            }
            self.timing.present_ms = soft.present(&rgb, self.scale, &mask)?;
            self.needs_present = false;
            return Ok(());
        }
        let (g, p) = parts(&mut self.gpu, &mut self.presenter)?;
        p.set_text(g, mask.width, mask.height, &mask.coverage)?;
        match p.present_scaled(g, &camera, self.scale)? {
            Presented::Shown { ms } => self.timing.present_ms = ms,
            Presented::Outdated => {
                let size = self
                    .window
                    .as_ref()
                    .map(|w| w.inner_size())
                    .unwrap_or(PhysicalSize::new(camera.width, camera.height));
                self.resize(size)?;
                return Ok(());
            }
        }
        self.needs_present = false;
        let device = self.device_name();
        if let Some((left, samples)) = &mut self.bench {
            let t = self.timing;
            samples.push([t.cast_ms, t.frame_ms, t.present_ms, ms(t_frame)]);
            *left -= 1;
            if *left == 0 {
                let mut cols: Vec<Vec<f64>> = (0..4)
                    .map(|k| samples.iter().map(|s| s[k]).collect())
                    .collect();
                let worst = cols[3].iter().copied().fold(0.0, f64::max);
                let m: Vec<f64> = cols.iter_mut().map(|c| median(c)).collect();
                println!(
                    "bench {}",
                    serde_json::json!({
                        "scene": self.world.scene.name, "caster": self.caster,
                        "precision": self.mode.name(), "device": device,
                        "width": self.camera.width, "height": self.camera.height,
                        "frames": samples.len(), "cast_ms": m[0], "cast_call_ms": m[1],
                        "present_ms": m[2], "window_frame_ms": m[3],
                        "window_frame_ms_max": worst,
                    })
                );
                self.bench = None;
            }
        }
        if let Some(w) = &self.window {
            w.set_title(&format!(
                "subcast — {} — {} {} {:.2} ms",
                self.world.scene.name,
                self.caster,
                self.mode.name(),
                self.timing.cast_ms
            ));
        }
        Ok(())
    }

    fn cast(&mut self) -> Result<()> {
        let t = Instant::now();
        let camera = Camera {
            width: self.camera.width.div_ceil(self.scale),
            height: self.camera.height.div_ceil(self.scale),
            ..self.camera
        };
        let name = self.caster.clone();
        let mode = self.mode;
        if cast_vulkan::find(&name).is_some() {
            let g = self.gpu.as_mut().expect("checked");
            for &p in mode.needs() {
                self.world.ensure_device(g, p)?;
            }
            // The frame stays on the device: the presenter shades it there,
            // a screenshot reads it back.
            let f = g.cast_on_device(&name, mode, &camera)?;
            self.timing.cast_ms = f.cast_ms + f.recast_ms;
            self.hits = None;
            self.on_device = Some(camera);
        } else {
            let threads = self.threads;
            let hits = match mode {
                PrecisionMode::Adaptive => {
                    self.world.cpu_flat(Precision::F32);
                    self.world.cpu_flat(Precision::F64);
                    let w = &self.world;
                    let (
                        Some(crate::world::CpuGrid {
                            flat: cast_cpu::Flat::F32(f32g),
                            ..
                        }),
                        Some(crate::world::CpuGrid {
                            flat: cast_cpu::Flat::F64(f64g),
                            ..
                        }),
                    ) = (&w.cpu[0], &w.cpu[1])
                    else {
                        unreachable!("both precisions flattened")
                    };
                    cast_cpu::cast_adaptive(
                        &name,
                        &w.scene,
                        f32g,
                        f64g,
                        &camera,
                        threads,
                        &cast_cpu::CastOptions::default(),
                    )?
                    .0
                }
                PrecisionMode::F32 | PrecisionMode::F64 => {
                    let p = if mode == PrecisionMode::F64 {
                        Precision::F64
                    } else {
                        Precision::F32
                    };
                    self.world.cpu_flat(p);
                    let w = &self.world;
                    let flat = &w.cpu[p.slot()].as_ref().expect("flattened").flat;
                    cast_cpu::cast(&name, &w.scene, Some(flat), p, &camera, threads)?
                }
            };
            self.timing.cast_ms = t.elapsed().as_secs_f64() * 1e3;
            if let Some(g) = self.gpu.as_mut() {
                g.upload_pixels(&hits)?;
            }
            self.hits = Some(hits);
            self.on_device = None;
        }
        self.timing.frame_ms = t.elapsed().as_secs_f64() * 1e3;
        self.measure_deviation(&camera)
    }

    /// By deviation: the distances of the frame just cast (read back from
    /// the device where it stayed there) and their colours, handed to the
    /// presenter.
    fn measure_deviation(&mut self, camera: &Camera) -> Result<()> {
        let Some(d) = self
            .design
            .as_ref()
            .filter(|_| self.color_by == Some(ColorBy::Deviation))
        else {
            return Ok(());
        };
        let t = Instant::now();
        let read;
        let hits = match (&self.hits, &mut self.gpu) {
            (Some(h), _) => h,
            (None, Some(g)) => {
                read = g.read_hits(camera)?;
                &read
            }
            (None, None) => return Ok(()),
        };
        // The nearest triangles on the device where it has f64 (the tree
        // uploaded once), else on the host.
        if let (Some(g), None) = (self.gpu.as_mut(), self.design_on_device) {
            self.design_on_device = Some(d.upload(g)?.is_some());
        }
        let dev = match self.gpu.as_mut() {
            Some(g) if self.design_on_device == Some(true) => {
                d.measure_on(g, hits, camera, self.threads)?
            }
            _ => d.measure(hits, camera, self.threads),
        };
        let colors = d.colors(&dev);
        if let (Some(g), Some(p)) = (self.gpu.as_mut(), self.presenter.as_mut()) {
            p.set_pixel_colors(g, Some(&colors))?;
        }
        self.deviation = Some((dev, colors));
        self.timing.deviation_ms = ms(t);
        Ok(())
    }

    fn resize(&mut self, size: PhysicalSize<u32>) -> Result<()> {
        if size.width == 0 || size.height == 0 {
            return Ok(()); // minimised
        }
        if let Some(soft) = &mut self.soft {
            soft.resize(size.width, size.height)?;
            (self.camera.width, self.camera.height) = soft.size;
        } else {
            let (g, p) = parts(&mut self.gpu, &mut self.presenter)?;
            p.resize(g, size.width, size.height)?;
            (self.camera.width, self.camera.height) = p.size();
        }
        self.needs_cast = true;
        self.request();
        Ok(())
    }

    fn key(&mut self, el: &ActiveEventLoop, key: &Key) -> Result<()> {
        match key {
            Key::Named(NamedKey::Escape) => el.exit(),
            Key::Character(s) => match s.to_lowercase().as_str() {
                "q" => el.exit(),
                "c" => {
                    let cycle = viewer_casters();
                    let k = cycle.iter().position(|c| *c == self.caster).map_or(0, |k| {
                        if self.modifiers.shift_key() {
                            (k + cycle.len() - 1) % cycle.len()
                        } else {
                            (k + 1) % cycle.len()
                        }
                    });
                    let mut k = k;
                    while self.gpu.is_none() && cast_vulkan::find(cycle[k]).is_some() {
                        k = (k + 1) % cycle.len();
                    }
                    self.caster = cycle[k].to_string();
                    self.needs_cast = true;
                }
                "p" => {
                    self.mode = self.mode.next();
                    self.needs_cast = true;
                }
                "r" => self.command(el, Command::Reset)?,
                "s" => {
                    self.shots += 1;
                    let stem = format!("screenshot-{}", self.shots);
                    self.command(el, Command::Screenshot(stem))?;
                }
                "o" => self.command(el, Command::Overlay(!self.text_on))?,
                "t" => self.command(el, Command::Tool(!self.tool_on))?,
                _ => {}
            },
            _ => {}
        }
        Ok(())
    }

    /// Runs the queued console commands up to the first screenshot that
    /// needs a fresh frame (it runs after the next frame); while a `bench`
    /// runs, the commands after it wait for its end.
    fn drain(&mut self, el: &ActiveEventLoop) {
        while let Some(c) = self.pending.front() {
            if self.bench.is_some() {
                break;
            }
            if matches!(c, Command::Screenshot(_) | Command::Pick(..))
                && (self.needs_cast
                    || self.needs_present
                    || (self.hits.is_none() && self.on_device.is_none())
                    || self.scale > 1)
            {
                break;
            }
            let c = self.pending.pop_front().expect("front");
            if let Err(e) = self.command(el, c) {
                eprintln!("error: {e:#}");
            }
        }
    }
}

impl ApplicationHandler<Command> for Viewer {
    fn about_to_wait(&mut self, el: &ActiveEventLoop) {
        // A reduced-resolution image is refined once the mouse rests.
        if self.scale > 1 {
            match self.moved.map(|t| t.elapsed()) {
                Some(e) if e < SETTLE => {
                    el.set_control_flow(ControlFlow::WaitUntil(Instant::now() + (SETTLE - e)));
                }
                _ => {
                    self.scale = 1;
                    self.needs_cast = true;
                    el.set_control_flow(ControlFlow::Wait);
                    self.request();
                }
            }
        } else {
            el.set_control_flow(ControlFlow::Wait);
        }
    }

    fn resumed(&mut self, el: &ActiveEventLoop) {
        if self.window.is_none() {
            if let Err(e) = self.open(el) {
                self.fail(el, e);
                return;
            }
            self.request();
        }
    }

    fn user_event(&mut self, el: &ActiveEventLoop, c: Command) {
        self.pending.push_back(c);
        self.drain(el);
        if self.needs_cast || self.needs_present || !self.pending.is_empty() {
            self.request();
        }
    }

    fn window_event(&mut self, el: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let r: Result<()> = match event {
            WindowEvent::CloseRequested => {
                el.exit();
                Ok(())
            }
            WindowEvent::Resized(size) => self.resize(size),
            WindowEvent::RedrawRequested => {
                let r = self.frame();
                self.drain(el);
                if self.needs_cast
                    || self.animate.is_some()
                    || self.playing.is_some()
                    || self.bench.is_some()
                    || !self.pending.is_empty()
                {
                    self.request();
                }
                r
            }
            WindowEvent::ModifiersChanged(m) => {
                self.modifiers = m.state();
                Ok(())
            }
            WindowEvent::KeyboardInput { event, .. } if event.state == ElementState::Pressed => {
                let r = self.key(el, &event.logical_key);
                self.request();
                r
            }
            WindowEvent::MouseInput { state, button, .. } => {
                // A left click without motion picks the pixel under it.
                if state == ElementState::Released
                    && button == MouseButton::Left
                    && self.press_at == Some(self.cursor)
                {
                    let (x, y) = (self.cursor.x.max(0.0) as u32, self.cursor.y.max(0.0) as u32);
                    self.pending.push_back(Command::Pick(x, y));
                    self.drain(el);
                    self.request();
                }
                self.press_at = (state == ElementState::Pressed).then_some(self.cursor);
                self.drag = (state == ElementState::Pressed).then_some(button);
                Ok(())
            }
            WindowEvent::CursorMoved { position, .. } => {
                let (dx, dy) = (position.x - self.cursor.x, position.y - self.cursor.y);
                self.cursor = position;
                match self.drag {
                    Some(MouseButton::Left) if !self.modifiers.shift_key() => {
                        self.orbit.rotate(dx, dy);
                        self.orbit.apply(&mut self.camera);
                        self.moved = Some(Instant::now());
                        self.needs_cast = true;
                        self.request();
                    }
                    Some(MouseButton::Left | MouseButton::Right | MouseButton::Middle) => {
                        self.orbit.pan(&self.camera, dx, dy);
                        self.orbit.apply(&mut self.camera);
                        self.moved = Some(Instant::now());
                        self.needs_cast = true;
                        self.request();
                    }
                    _ => {}
                }
                Ok(())
            }
            WindowEvent::MouseWheel { delta, .. } => {
                let steps = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y as f64,
                    MouseScrollDelta::PixelDelta(p) => p.y / 40.0,
                };
                self.orbit.zoom(steps);
                self.orbit.apply(&mut self.camera);
                self.moved = Some(Instant::now());
                self.needs_cast = true;
                self.request();
                Ok(())
            }
            _ => Ok(()),
        };
        if let Err(e) = r {
            // A device lost or a failed cast ends the viewer with the
            // error; bad input only prints.
            if e.downcast_ref::<cast_vulkan::VkError>()
                .is_some_and(|v| matches!(v, cast_vulkan::VkError::DeviceLost(_)))
            {
                self.fail(el, e);
            } else {
                eprintln!("error: {e:#}");
            }
        }
    }
}

/// The driver and the presenter, once the window is open.
fn parts<'a>(
    gpu: &'a mut Option<Gpu>,
    presenter: &'a mut Option<Presenter>,
) -> Result<(&'a mut Gpu, &'a mut Presenter)> {
    match (gpu.as_mut(), presenter.as_mut()) {
        (Some(g), Some(p)) => Ok((g, p)),
        _ => bail!("no window yet"),
    }
}

/// Writes R, G, B, A bytes as an 8-bit RGB PNG.
fn write_rgb_png(path: &Path, width: u32, height: u32, rgba: &[u8]) -> Result<()> {
    let rgb: Vec<u8> = rgba
        .chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    Ok(grid::io::write_png_rgb(path, width, height, &rgb)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_interactive_scale_brings_the_cast_under_the_budget() {
        assert_eq!(interactive_scale(10.0), 1);
        assert_eq!(interactive_scale(INTERACTIVE_MS), 1);
        for ms in [50.0, 160.0, 450.0, 1500.0] {
            let s = interactive_scale(ms);
            assert!(s > 1 && ms / (s * s) as f64 <= INTERACTIVE_MS, "{ms}: {s}");
            // Not coarser than needed.
            let t = s - 1;
            assert!(ms / (t * t) as f64 > INTERACTIVE_MS, "{ms}: {s}");
        }
        assert_eq!(interactive_scale(1e9), 8);
    }
}
