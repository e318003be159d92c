//! The shader variants as structs of their choices: which program, and for
//! the casts the larger per-ray buffers, the adaptive build, Möller–Trumbore,
//! the instrumented build and the joined walk over out-of-core parts.
//! [`all`] is the one description of what gets built: `build.rs` includes
//! this file and compiles every entry (in f32 and f64), the crate picks
//! variants by their choices and never parses a name back. Plain data: no
//! `ash`, no other module of the crate.

/// The crossings, and the undecided structures, a ray keeps of one cell in
/// a frame's pass (`MAX_EV`, `MAX_UNK`); a ray with more in a cell is
/// recast with the large buffers ([`BIG_RAY_BUFFER`], the `-big`
/// variants). 48: a machining job's walls stack the coplanar faces of
/// every layer's passes (H200, `pocket6k`: 32 recast 1 411 rays, its
/// adaptive frame 2.91 against 2.52 ms; `menger:5` alike at 32, 48, 64).
macro_rules! ray_buffer {
    () => {
        48
    };
}
/// The number `ray_buffer!` gives (the shaders' definitions are its text).
pub const RAY_BUFFER: u32 = ray_buffer!();
/// The recast's per-ray buffers.
macro_rules! big_ray_buffer {
    () => {
        256
    };
}
/// The number `big_ray_buffer!` gives.
pub const BIG_RAY_BUFFER: u32 = big_ray_buffer!();

/// The program a variant runs: its root file under `shaders/` and the
/// definitions that choose the caster in `cast.comp`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Program {
    /// `vk-gradient`: a gradient, no scene.
    Gradient,
    /// `vk-camera`: the fixed cube through the camera.
    Camera,
    /// `vk-selftest`: device-side layouts against the host's.
    Selftest,
    /// The layout probe the layout test reads back with naga.
    Layout,
    /// `vk-nearest`: nearest hit, no counting.
    Nearest,
    /// `vk-cell`: the counter per cell by secondary rays.
    Cell,
    /// `vk-single`: primary hits first, secondary rays where needed.
    Single,
    /// `vk-packet`: one work group per packet.
    Packet,
    /// The recast lists' collection of a frame kept on the device.
    Collect,
    /// The same appending a subgroup's entries with one atomic (ballots).
    CollectBallot,
    /// A live update's scatter.
    Scatter,
    /// The nearest design triangle of each point (colour by deviation).
    Design,
    /// The viewer's shading of the cast answer.
    Present,
    /// The overlay's vertex stage.
    OverlayVert,
    /// The overlay's fragment stage.
    OverlayFrag,
}

/// How the adaptive precision enters a cast variant.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Adaptive {
    /// Not at all: the plain f32 or f64 build.
    Off,
    /// `-inline`: the f32 invocation answers its uncertain cells in f64
    /// (`f64.glsl`).
    Inline,
    /// `-r64`: the adaptive recast's f32 pass (the f64 ray rounded to f32).
    Recast,
}

/// The instrumented builds (work counters, and clocks).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Stats {
    /// Not instrumented.
    Off,
    /// `-stats`: work counters.
    Counters,
    /// `-clock`: work counters and clock counters (`VK_KHR_shader_clock`).
    Clock,
}

/// One shader variant: a program and its choices.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Variant {
    /// The program.
    pub program: Program,
    /// `-big`: the large per-ray buffers (the overflow recast).
    pub big: bool,
    /// The adaptive build.
    pub adaptive: Adaptive,
    /// `-mt`: Möller–Trumbore instead of the watertight test.
    pub mt: bool,
    /// The instrumented build.
    pub stats: Stats,
    /// `-joined`: every out-of-core part walked in one pass.
    pub joined: bool,
}

impl Variant {
    /// `program` with no other choice.
    pub const fn of(program: Program) -> Self {
        Self {
            program,
            big: false,
            adaptive: Adaptive::Off,
            mt: false,
            stats: Stats::Off,
            joined: false,
        }
    }

    /// The same with the large per-ray buffers.
    pub const fn big(self) -> Self {
        Self { big: true, ..self }
    }

    /// The same with the adaptive build `a`.
    pub const fn adaptive(self, a: Adaptive) -> Self {
        Self {
            adaptive: a,
            ..self
        }
    }

    /// The same with Möller–Trumbore (`mt`) or the watertight test.
    pub const fn mt(self, mt: bool) -> Self {
        Self { mt, ..self }
    }

    /// The same instrumented.
    pub const fn stats(self, s: Stats) -> Self {
        Self { stats: s, ..self }
    }

    /// The same walking every part in one pass.
    pub const fn joined(self) -> Self {
        Self {
            joined: true,
            ..self
        }
    }

    /// Whether it is an adaptive build (its f32 pass reads the f64 scene
    /// and parameters too).
    pub fn is_adaptive(&self) -> bool {
        self.adaptive != Adaptive::Off
    }

    /// Whether it is a grid cast (`cast.comp`).
    pub fn is_cast(&self) -> bool {
        matches!(
            self.program,
            Program::Nearest | Program::Cell | Program::Single | Program::Packet
        )
    }

    /// Whether it is built, that is listed by [`all`].
    pub fn exists(&self) -> bool {
        all().contains(self)
    }

    /// The root source file under `shaders/` (its extension names the
    /// stage).
    pub fn root(&self) -> &'static str {
        match self.program {
            Program::Gradient => "gradient.comp",
            Program::Camera => "camera.comp",
            Program::Selftest => "selftest.comp",
            Program::Layout => "layout.comp",
            Program::Nearest | Program::Cell | Program::Single | Program::Packet => "cast.comp",
            Program::Collect | Program::CollectBallot => "collect.comp",
            Program::Scatter => "scatter.comp",
            Program::Design => "design.comp",
            Program::Present => "present.comp",
            Program::OverlayVert => "overlay.vert",
            Program::OverlayFrag => "overlay.frag",
        }
    }

    /// The name: the program's, then its choices
    /// (`single-big-r64-joined-mt`); the compiled files and `--set`
    /// messages use it.
    pub fn name(&self) -> String {
        let base = match self.program {
            Program::Gradient => "gradient",
            Program::Camera => "camera",
            Program::Selftest => "selftest",
            Program::Layout => "layout",
            Program::Nearest => "nearest",
            Program::Cell => "cell",
            Program::Single => "single",
            Program::Packet => "packet",
            Program::Collect => "collect",
            Program::CollectBallot => "collect-ballot",
            Program::Scatter => "scatter",
            Program::Design => "design",
            Program::Present => "present",
            Program::OverlayVert => "overlay-vert",
            Program::OverlayFrag => "overlay-frag",
        };
        let mut n = base.to_string();
        if self.big {
            n += "-big";
        }
        n += match self.adaptive {
            Adaptive::Off => "",
            Adaptive::Inline => "-inline",
            Adaptive::Recast => "-r64",
        };
        n += match self.stats {
            Stats::Off => "",
            Stats::Counters => "-stats",
            Stats::Clock => "-clock",
        };
        if self.joined {
            n += "-joined";
        }
        if self.mt {
            n += "-mt";
        }
        n
    }

    /// The definitions besides `USE_F64`, in a fixed order: the caster,
    /// the buffers, the adaptive build, the triangle test, the
    /// instrumentation, the joined walk.
    pub fn defines(&self) -> Vec<&'static str> {
        let mut d: Vec<&'static str> = match self.program {
            Program::Nearest => vec!["MODE_NEAREST"],
            Program::Cell => vec!["MODE_CELL"],
            Program::Single => vec!["MODE_SINGLE"],
            Program::Packet => vec!["MODE_SINGLE", "MODE_PACKET"],
            Program::CollectBallot => vec!["BALLOT"],
            _ => Vec::new(),
        };
        if self.root() == "cast.comp" {
            d.extend(if self.big {
                [
                    concat!("MAX_EV=", big_ray_buffer!()),
                    concat!("MAX_UNK=", big_ray_buffer!()),
                ]
            } else {
                [
                    concat!("MAX_EV=", ray_buffer!()),
                    concat!("MAX_UNK=", ray_buffer!()),
                ]
            });
        }
        d.extend(match self.adaptive {
            Adaptive::Off => &[][..],
            Adaptive::Inline => &["ADAPTIVE_INLINE"][..],
            Adaptive::Recast => &["ADAPTIVE_INLINE", "RAY64_ONLY"][..],
        });
        if self.mt {
            d.push("TRI_TEST_MT");
        }
        d.extend(match self.stats {
            Stats::Off => &[][..],
            Stats::Counters => &["STATS"][..],
            Stats::Clock => &["STATS", "STATS_CLOCK"][..],
        });
        if self.joined {
            d.push("PARTS_JOINED");
        }
        d
    }
}

impl std::fmt::Display for Variant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.name())
    }
}

/// Every variant that is built, once each:
/// - the programs without choices;
/// - `vk-nearest`; `vk-cell` with either buffers and either test;
///   `vk-packet` with either test;
/// - `vk-single` with either buffers, every adaptive build and either
///   test, and its two instrumented builds (watertight, small buffers);
/// - the joined twins of `vk-single`'s plain and recast builds (either
///   buffers, either test) and of its instrumented builds.
pub fn all() -> Vec<Variant> {
    use Program::*;
    let mut v: Vec<Variant> = [
        Gradient,
        Camera,
        Selftest,
        Layout,
        Nearest,
        Collect,
        CollectBallot,
        Scatter,
        Design,
        Present,
        OverlayVert,
        OverlayFrag,
    ]
    .map(Variant::of)
    .to_vec();
    let bools = [false, true];
    for big in bools {
        for mt in bools {
            let cell = Variant::of(Cell).mt(mt);
            v.push(if big { cell.big() } else { cell });
        }
    }
    for mt in bools {
        v.push(Variant::of(Packet).mt(mt));
    }
    let stats = [Stats::Counters, Stats::Clock].map(|s| Variant::of(Single).stats(s));
    v.extend(stats);
    for joined in bools {
        for big in bools {
            for adaptive in [Adaptive::Off, Adaptive::Inline, Adaptive::Recast] {
                // The inline build reads the whole f64 scene: in core only.
                if joined && adaptive == Adaptive::Inline {
                    continue;
                }
                for mt in bools {
                    let s = Variant::of(Single).adaptive(adaptive).mt(mt);
                    let s = if big { s.big() } else { s };
                    v.push(if joined { s.joined() } else { s });
                }
            }
        }
    }
    v.extend(stats.map(Variant::joined));
    v
}
