//! The Vulkan casters by name (the thesis's CasterFactory): what each
//! runs (its shader variants) and what it can do (counting, adaptive,
//! whether it reads the scene). Plain data over [`crate::abi`]; the
//! device, the settings and the casters read it.

use crate::abi::{Program, Variant};

/// A registered Vulkan caster.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CasterInfo {
    /// Registry name.
    pub name: &'static str,
    /// One line for `--list-casters`.
    pub summary: &'static str,
    /// The shader variant it runs.
    pub variant: Variant,
    /// The large-buffer variant for pixels that overflow, if any.
    pub big: Option<Variant>,
    /// Whether it reads the scene (else no upload is needed).
    pub needs_scene: bool,
    /// Whether it counts entries and exits (exact for subtractions).
    pub counting: bool,
    /// Whether it has the adaptive precision (`PrecisionMode::Adaptive`).
    pub adaptive: bool,
}

/// The default Vulkan caster.
pub const DEFAULT_CASTER: &str = "vk-single";

const REGISTRY: &[CasterInfo] = &[
    CasterInfo {
        name: "vk-gradient",
        summary: "test caster: a gradient over the image, no scene",
        variant: Variant::of(Program::Gradient),
        big: None,
        needs_scene: false,
        counting: false,
        adaptive: false,
    },
    CasterInfo {
        name: "vk-camera",
        summary: "test caster: the fixed cube [-0.5, 0.5]^3 through the real camera",
        variant: Variant::of(Program::Camera),
        big: None,
        needs_scene: false,
        counting: false,
        adaptive: false,
    },
    CasterInfo {
        name: "vk-selftest",
        summary: "device-side struct layouts against the host's; fails loudly on a mismatch",
        variant: Variant::of(Program::Selftest),
        big: None,
        needs_scene: false,
        counting: false,
        adaptive: false,
    },
    CasterInfo {
        name: "vk-nearest",
        summary: "3D DDA, nearest hit, no counting (wrong for subtraction scenes by design)",
        variant: Variant::of(Program::Nearest),
        big: None,
        needs_scene: true,
        counting: false,
        adaptive: false,
    },
    CasterInfo {
        name: "vk-cell",
        summary: "counter rebuilt per surface cell by secondary rays for every structure",
        variant: Variant::of(Program::Cell),
        big: Some(Variant::of(Program::Cell).big()),
        needs_scene: true,
        counting: true,
        adaptive: true,
    },
    CasterInfo {
        name: "vk-single",
        summary: "the default: primary hits first, secondary rays only where needed",
        variant: Variant::of(Program::Single),
        big: Some(Variant::of(Program::Single).big()),
        needs_scene: true,
        counting: true,
        adaptive: true,
    },
    CasterInfo {
        name: "vk-packet",
        summary: "one work group per packet: slice traversal, frustum culling into shared memory",
        variant: Variant::of(Program::Packet),
        big: Some(Variant::of(Program::Single).big()),
        needs_scene: true,
        counting: true,
        adaptive: true,
    },
];

impl CasterInfo {
    /// The same caster walking every out-of-core part in one pass (its
    /// variants' joined twins; `vk-single`'s only, `plan::frame`).
    pub(crate) fn joined(self) -> Self {
        CasterInfo {
            variant: self.variant.joined(),
            big: self.big.map(Variant::joined),
            ..self
        }
    }

    /// The variant that casts its listed rays: the packet shader casts
    /// whole packets, its listed rays go through the single-ray shader
    /// (the same algorithm).
    pub(crate) fn list_variant(&self) -> Variant {
        if self.variant.program == Program::Packet {
            Variant {
                program: Program::Single,
                ..self.variant
            }
        } else {
            self.variant
        }
    }
}

/// Every Vulkan caster.
pub fn registry() -> &'static [CasterInfo] {
    REGISTRY
}

/// The Vulkan caster `name`.
pub fn find(name: &str) -> Option<&'static CasterInfo> {
    REGISTRY.iter().find(|c| c.name == name)
}
