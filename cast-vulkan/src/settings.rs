//! The driver's key/value settings (the thesis's driver options):
//! `precision`, `workgroup`, `caster`, `device`, `memory-budget`,
//! `triangle-test`, `validation`, `list-spread`, `adaptive`, `ballot`,
//! `joined`, `scatter`, `staging-chunk`, `host-writes`, `update-points`.

use crate::abi::{Adaptive, Program, Variant};
use crate::VkError;
use grid::Precision;

/// Which ray–triangle test the counting shaders use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Hash)]
pub enum TriangleTest {
    /// Each pass the better trade-off (the default): Möller–Trumbore in
    /// `vk-single`'s adaptive f32 pass over a scene of coarse volumes (at
    /// most [`FINE_VOLUME`] triangles a volume on average: boxes, sponges,
    /// flat end mills' sweeps), whose rays within rounding of an edge are
    /// flagged and recast in f64 (exact on the stress suite either way,
    /// and the faster of the two there: docs/DESIGN.md); the watertight
    /// test everywhere else: its f32 frames have fewer wrong pixels, and
    /// over finely tessellated volumes (a ball end mill's sweeps) the edge
    /// watch would flag the rays near each of their many small facets.
    #[default]
    Auto,
    /// The watertight test with its tie rule in every pass.
    Watertight,
    /// Möller–Trumbore (`TRI_TEST_MT`, precompiled twins) in every pass
    /// but the adaptive recast in f64.
    MollerTrumbore,
}

/// The average triangles a volume (the scene's triangles over its
/// structures) beyond which [`TriangleTest::Auto`] keeps the watertight
/// test in the adaptive f32 pass. `menger:5` has 12 and `pocket6k` (flat
/// end mills at 0.01 mm) about 210, where Möller–Trumbore's pass is the
/// faster; `finish15k` (a ball end mill at 0.01 mm) about 985, where its
/// edge watch recasts 39 times as many rays and the frame takes 1.8 times
/// as long (H200, bench/PERF.md).
pub const FINE_VOLUME: u32 = 512;

impl TriangleTest {
    /// Whether shader variant `variant` of a counting caster, in
    /// `precision`, runs Möller–Trumbore under this choice over a scene of
    /// `per_volume` triangles a volume on average. The adaptive recast in
    /// f64 (vk-single's `*-r64` variants in f64) always takes the
    /// watertight test, as `cast_cpu::casters::counting::RECAST_TEST`: the arbiter
    /// must be exact at shared edges, where Möller–Trumbore is not in f64
    /// either.
    pub fn moller_trumbore_in(
        self,
        variant: &Variant,
        precision: Precision,
        per_volume: u32,
    ) -> bool {
        let f64 = precision == Precision::F64;
        let single = variant.program == Program::Single;
        let recast = f64 && single && variant.adaptive == Adaptive::Recast;
        match self {
            TriangleTest::Watertight => false,
            TriangleTest::MollerTrumbore => !recast,
            // vk-single's adaptive f32 passes (the recast's and the
            // build's, in core or joined over parts), which watch the
            // edges, over coarse volumes.
            TriangleTest::Auto => {
                !f64 && single && variant.is_adaptive() && per_volume <= FINE_VOLUME
            }
        }
    }
}

/// `Settings::staging_chunk`'s default: the staging buffer the device
/// keeps between copies.
pub(crate) use crate::vk::KEPT_STAGING as DEFAULT_STAGING_CHUNK;

/// How the adaptive precision answers the rays f32 cannot decide.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Hash)]
pub enum AdaptiveMode {
    /// In the f32 pass: the walk notes the cells f32 cannot decide (up to
    /// 4) and the same invocation answers them in f64 after it
    /// (`vk-single` with both precisions' scenes uploaded whole, not live;
    /// the recast elsewhere and for rays with more such cells). Exact, but
    /// its f64 phase costs the f32 pass its occupancy, so it is slower
    /// than the recast on the GPUs measured (docs/DESIGN.md).
    Inline,
    /// A list pass after the f32 pass recasts the uncertain rays in f64
    /// from their first uncertain cell (the default).
    #[default]
    Recast,
}

/// The settings of a [`crate::Gpu`] and its casts.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// Device: an index or a part of the name (`None`: the first, a
    /// discrete GPU when there is one).
    pub device: Option<String>,
    /// Caster name (`vk-single` by default).
    pub caster: String,
    /// Precision of the casts.
    pub precision: Precision,
    /// Work-group size in pixels, `[x, y]`.
    pub workgroup: [u32; 2],
    /// Out-of-core memory budget in bytes (`None`: what the device allows).
    pub memory_budget: Option<u64>,
    /// The largest storage buffer to bind, in bytes, if below the device's
    /// own limit (`None`: the device's): emulates a smaller device, for
    /// example to try out-of-core parts or the viewer's fallback.
    pub max_binding: Option<u64>,
    /// The triangle test of the counting casters.
    pub triangle_test: TriangleTest,
    /// The Khronos validation layer on (tests).
    pub validation: bool,
    /// Invocations per listed ray in a list pass of few rays (the adaptive
    /// recast, overflow recasts): 1, 2, 4, … 32. Such a pass is bound by
    /// the latency of its slowest subgroup; listed rays are scattered and
    /// diverge, and spreading them over lanes trades idle lanes for less
    /// divergence; above 1, a work group's consecutive invocations take
    /// consecutive list entries. Passes of more than
    /// [`crate::SPREAD_MAX_RAYS`] rays use 1. Default 32, the fastest
    /// adaptive recast measured (bench/PERF.md).
    pub list_spread: u32,
    /// How the adaptive precision answers uncertain rays.
    pub adaptive: AdaptiveMode,
    /// The collections append a subgroup's entries with one atomic where
    /// the device has subgroup ballots (off: one atomic per entry, as on a
    /// device without them).
    pub ballot: bool,
    /// A frame over a scene in out-of-core parts walks them in one pass,
    /// each ray reaching every part through its buffers' device addresses
    /// (`vk-single`, at most [`crate::JOINED_MAX`] parts, devices with
    /// `bufferDeviceAddress`; kept on the device and read back alike; off:
    /// a pass per part).
    pub joined: bool,
    /// Whether a live update reaches the device in one compute dispatch
    /// that scatters its packed bytes (`scatter.comp`, devices with
    /// `bufferDeviceAddress`) rather than one `vkCmdCopyBuffer` region per
    /// changed range. `None` (the default): beside a GPU yes, on a CPU
    /// device no (lavapipe runs the regions as memcpys, faster there than
    /// a dispatch of as many work groups).
    pub scatter: Option<bool>,
    /// The most bytes one copy through the kept staging buffer carries when
    /// a scene buffer is uploaded (`staging-chunk`, default 64 MiB): the
    /// staging buffer's size.
    pub staging_chunk: u64,
    /// A scene buffer whose device-local memory the host can write
    /// (`host-writes`; a CPU device's, an integrated GPU's, coherent) is
    /// written in place on several threads; off: through staging copies,
    /// as on a discrete GPU (where device-local memory is not the host's).
    pub host_writes: bool,
    /// The fewest references of a live update's changed cells (their
    /// reference points) worth a task on another core (`update-points`;
    /// `None`: by the device's kind, 4 096 beside a GPU, 8 192 on a CPU
    /// device; `0`: the update on the calling thread alone).
    pub update_points: Option<usize>,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            device: None,
            caster: crate::DEFAULT_CASTER.into(),
            precision: Precision::F32,
            workgroup: [8, 8],
            memory_budget: None,
            max_binding: None,
            triangle_test: TriangleTest::Auto,
            validation: false,
            list_spread: 32,
            adaptive: AdaptiveMode::Recast,
            ballot: true,
            joined: true,
            scatter: None,
            staging_chunk: DEFAULT_STAGING_CHUNK,
            host_writes: true,
            update_points: None,
        }
    }
}

impl Settings {
    /// The known keys.
    pub const KEYS: &'static [&'static str] = &[
        "precision",
        "workgroup",
        "caster",
        "device",
        "memory-budget",
        "max-binding",
        "triangle-test",
        "validation",
        "list-spread",
        "adaptive",
        "ballot",
        "joined",
        "scatter",
        "staging-chunk",
        "host-writes",
        "update-points",
    ];

    /// Sets `key` to `value`: `precision=f32|f64`, `workgroup=XxY` (or
    /// `N` for `N×1`), `caster=NAME`, `device=INDEX|NAME`,
    /// `memory-budget=BYTES`, `max-binding=BYTES`, `triangle-test=watertight|moller-trumbore`,
    /// `validation=on|off`, `list-spread=1|2|4|8|16|32`,
    /// `adaptive=inline|recast`, `ballot=on|off`, `joined=on|off`,
    /// `staging-chunk=BYTES`, `host-writes=on|off`, `update-points=N|auto`,
    /// `scatter=on|off|auto`.
    pub fn set(&mut self, key: &str, value: &str) -> Result<(), VkError> {
        let bad = |what: &str| Err(VkError::Setting(format!("{key}={value}: {what}")));
        match key {
            "precision" => match value.parse() {
                Ok(p) => self.precision = p,
                Err(_) => return bad("expected f32 or f64"),
            },
            "workgroup" => {
                let parts: Vec<&str> = value.split(['x', 'X', ',']).collect();
                let nums: Option<Vec<u32>> = parts.iter().map(|p| p.trim().parse().ok()).collect();
                let wg = match nums.as_deref() {
                    Some([x]) => [*x, 1],
                    Some([x, y]) => [*x, *y],
                    _ => return bad("expected XxY, for example 8x8"),
                };
                if wg[0] == 0 || wg[1] == 0 || wg[0] * wg[1] > 1024 {
                    return bad("each side at least 1, at most 1024 invocations");
                }
                self.workgroup = wg;
            }
            "caster" => {
                if crate::find(value).is_none() {
                    return Err(VkError::UnknownCaster(value.into()));
                }
                self.caster = value.into();
            }
            "device" => self.device = Some(value.into()),
            "memory-budget" => match value.parse::<u64>() {
                Ok(b) if b > 0 => self.memory_budget = Some(b),
                _ => return bad("expected a positive number of bytes"),
            },
            "max-binding" => match value.parse::<u64>() {
                Ok(b) if b >= 4096 => self.max_binding = Some(b),
                _ => return bad("expected a number of bytes, at least 4096"),
            },
            "triangle-test" => {
                self.triangle_test = match value {
                    "auto" => TriangleTest::Auto,
                    "watertight" => TriangleTest::Watertight,
                    "moller-trumbore" => TriangleTest::MollerTrumbore,
                    _ => return bad("expected auto, watertight or moller-trumbore"),
                }
            }
            "scatter" if value == "auto" => self.scatter = None,
            "validation" | "ballot" | "joined" | "scatter" | "host-writes" => {
                let on = match value {
                    "on" | "true" | "1" => true,
                    "off" | "false" | "0" => false,
                    _ => return bad("expected on or off"),
                };
                if key == "ballot" {
                    self.ballot = on;
                } else if key == "joined" {
                    self.joined = on;
                } else if key == "scatter" {
                    self.scatter = Some(on);
                } else if key == "host-writes" {
                    self.host_writes = on;
                } else {
                    self.validation = on;
                }
            }
            "staging-chunk" => match value.parse::<u64>() {
                Ok(b) if b >= 4 && b % 4 == 0 => self.staging_chunk = b,
                _ => return bad("expected a number of bytes, a multiple of 4"),
            },
            "update-points" if value == "auto" => self.update_points = None,
            "update-points" => match value.parse::<usize>() {
                Ok(n) => self.update_points = Some(n),
                Err(_) => return bad("expected a number of points, or auto"),
            },
            "list-spread" => match value.parse::<u32>() {
                Ok(n) if n.is_power_of_two() && n <= 32 => self.list_spread = n,
                _ => return bad("expected 1, 2, 4, 8, 16 or 32"),
            },
            "adaptive" => {
                self.adaptive = match value {
                    "inline" => AdaptiveMode::Inline,
                    "recast" => AdaptiveMode::Recast,
                    _ => return bad("expected inline or recast"),
                }
            }
            _ => {
                return Err(VkError::Setting(format!(
                    "unknown key `{key}` (known: {})",
                    Self::KEYS.join(", ")
                )))
            }
        }
        Ok(())
    }

    /// Applies `key=value` pairs separated by commas or whitespace.
    pub fn parse(&mut self, list: &str) -> Result<(), VkError> {
        for kv in list.split([',', ' ', '\n']).filter(|s| !s.is_empty()) {
            let Some((k, v)) = kv.split_once('=') else {
                return Err(VkError::Setting(format!("`{kv}`: expected key=value")));
            };
            self.set(k.trim(), v.trim())?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_parse_and_reject_bad_values() {
        let mut s = Settings::default();
        s.parse("precision=f64, workgroup=16x4 caster=vk-cell device=1,memory-budget=4096")
            .unwrap();
        assert_eq!(s.precision, Precision::F64);
        assert_eq!(s.workgroup, [16, 4]);
        assert_eq!(s.caster, "vk-cell");
        assert_eq!(s.device.as_deref(), Some("1"));
        assert_eq!(s.memory_budget, Some(4096));
        s.set("workgroup", "64").unwrap();
        assert_eq!(s.workgroup, [64, 1]);
        s.set("list-spread", "8").unwrap();
        assert_eq!(s.list_spread, 8);
        s.set("adaptive", "inline").unwrap();
        assert_eq!(s.adaptive, AdaptiveMode::Inline);
        s.set("ballot", "off").unwrap();
        assert!(!s.ballot);
        s.set("joined", "off").unwrap();
        assert!(!s.joined);
        s.set("scatter", "off").unwrap();
        assert_eq!(s.scatter, Some(false));
        s.set("scatter", "auto").unwrap();
        assert_eq!(s.scatter, None);
        s.set("update-points", "0").unwrap();
        assert_eq!(s.update_points, Some(0));
        s.set("update-points", "auto").unwrap();
        assert_eq!(s.update_points, None);
        assert_eq!(Settings::default().triangle_test, TriangleTest::Auto);
        s.set("triangle-test", "watertight").unwrap();
        assert_eq!(s.triangle_test, TriangleTest::Watertight);
        s.set("triangle-test", "auto").unwrap();
        assert_eq!(s.triangle_test, TriangleTest::Auto);
        for bad in [
            "precision=f16",
            "workgroup=0x8",
            "workgroup=64x64",
            "workgroup=a",
            "caster=cpu-single",
            "memory-budget=-3",
            "colour=red",
            "novalue",
            "triangle-test=fast",
            "list-spread=3",
            "list-spread=64",
            "list-spread=0",
            "adaptive=f64",
            "ballot=maybe",
            "update-points=many",
        ] {
            let mut t = Settings::default();
            let e = t.parse(bad).unwrap_err();
            assert!(
                matches!(e, VkError::Setting(_) | VkError::UnknownCaster(_)),
                "{bad}: {e}"
            );
            assert_eq!(t, Settings::default(), "{bad} changed the settings");
        }
    }

    /// The default takes Möller–Trumbore in vk-single's adaptive f32
    /// passes only (in core and joined) over coarse volumes, never in f32
    /// or f64 frames nor over fine volumes; the
    /// explicit choices hold in every pass but the adaptive recast in f64,
    /// which stays watertight.
    #[test]
    fn the_automatic_triangle_test_is_moller_trumbore_in_the_adaptive_f32_passes() {
        let named = |n: &str| {
            crate::abi::variant::all()
                .into_iter()
                .find(|v| v.name() == n)
                .unwrap_or_else(|| panic!("no variant {n}"))
        };
        let adaptive = [
            "single-r64",
            "single-big-r64",
            "single-r64-joined",
            "single-inline",
        ]
        .map(named);
        let others = [
            "single",
            "single-big",
            "single-joined",
            "packet",
            "cell",
            "single-stats",
        ]
        .map(named);
        let all: Vec<Variant> = adaptive.iter().chain(&others).copied().collect();
        let recast = ["single-r64", "single-big-r64", "single-r64-joined"].map(named);
        // A sponge's cubes and a box stock (12), flat end mills' sweeps
        // (about 210) and the largest coarse average; fine volumes (a ball
        // end mill's sweeps, about 985); either.
        let coarse = [0, 12, 215, FINE_VOLUME];
        let fine = [FINE_VOLUME + 1, 985, u32::MAX];
        let any = [12, 985];
        use Precision::{F32, F64};
        use TriangleTest::{Auto, MollerTrumbore, Watertight};
        // The choice, the passes, their precision, the scene's triangles a
        // volume, whether Möller–Trumbore runs.
        type Row<'a> = (TriangleTest, &'a [Variant], Precision, &'a [u32], bool);
        let rows: [Row; 8] = [
            (Auto, &adaptive, F32, &coarse, true),
            (Auto, &adaptive, F32, &fine, false),
            (Auto, &others, F32, &any, false),
            (Auto, &all, F64, &any, false),
            (Watertight, &all, F32, &any, false),
            (MollerTrumbore, &all, F32, &any, true),
            (MollerTrumbore, &others, F64, &any, true),
            (MollerTrumbore, &recast, F64, &any, false),
        ];
        for (test, variants, p, volumes, want) in rows {
            for v in variants {
                for &n in volumes {
                    assert_eq!(
                        test.moller_trumbore_in(v, p, n),
                        want,
                        "{test:?} {v} {p:?} {n}"
                    );
                }
            }
        }
    }
}
