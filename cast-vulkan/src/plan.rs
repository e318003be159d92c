//! The plan of a frame: from the caster, the precision mode, a summary of
//! the uploaded scenes and what the device and settings allow, which
//! passes the frame takes — the first pass's precision, whether uncertain
//! rays are recast, whether out-of-core parts are walked in one pass, and
//! the shader variants. A pure function of plain data (no `Gpu`, no
//! `ash`), tested over its whole input space; the casters run what it
//! says.

use crate::abi::{Adaptive, Program, Variant};
use crate::registry::CasterInfo;
use crate::settings::AdaptiveMode;
use grid::{Precision, PrecisionMode};

/// What the plan needs to know of one precision's uploaded scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct SceneSummary {
    /// Out-of-core parts.
    pub(crate) parts: usize,
    /// Whether it is a sort-last share of a scene (some of its parts),
    /// which the joined walk does not take.
    pub(crate) share: bool,
    /// Whether it is live (grows by updates).
    pub(crate) live: bool,
    /// The grid's box and resolution, for matching the f32 and f64 scenes.
    pub(crate) shape: [u32; 7],
    /// Whether f32 resolves the grid (`GridMeta::f32_resolves`).
    pub(crate) f32_resolves: bool,
}

/// A frame asked for.
#[derive(Clone, Copy, Debug)]
pub(crate) struct FrameInput {
    /// The caster.
    pub(crate) caster: CasterInfo,
    /// The precision mode asked for.
    pub(crate) mode: PrecisionMode,
    /// Only some pixels are cast (a share of several devices' frame).
    pub(crate) subset: bool,
    /// The uploaded scenes, f32 then f64.
    pub(crate) scenes: [Option<SceneSummary>; 2],
    /// The device reaches buffers by address (the joined walk).
    pub(crate) device_joins: bool,
    /// `Settings::joined`.
    pub(crate) settings_joined: bool,
    /// `Settings::adaptive`.
    pub(crate) adaptive_mode: AdaptiveMode,
}

/// The passes of a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct FramePlan {
    /// The first pass's precision.
    pub(crate) first: Precision,
    /// Uncertain rays recast in f64 after it.
    pub(crate) adaptive: bool,
    /// Every pixel counts as recast: an adaptive frame over a grid f32
    /// cannot resolve is the f64 frame.
    pub(crate) whole: bool,
    /// Out-of-core parts walked in one pass (the joined twin).
    pub(crate) joined: bool,
    /// The scene is in several parts walked one after another.
    pub(crate) several: bool,
    /// The adaptive build answers uncertain cells in the f32 pass.
    pub(crate) inline: bool,
    /// The caster with the variants the passes take (the adaptive build or
    /// the recast's f32 pass, the joined twin).
    pub(crate) caster: CasterInfo,
}

/// The plan of frame `i`.
pub(crate) fn frame(i: &FrameInput) -> FramePlan {
    let scene = |p: Precision| i.scenes[p.slot()];
    // A grid f32 cannot resolve: the adaptive frame is the f64 frame.
    let resolves = scene(Precision::F32).is_none_or(|s| s.f32_resolves);
    let asked = i.mode == PrecisionMode::Adaptive;
    let (first, adaptive, whole) = if asked && !resolves {
        (Precision::F64, false, true)
    } else {
        (i.mode.first_pass(), asked, false)
    };
    let single = i.caster.variant == Variant::of(Program::Single);
    let parts = |p: Precision| scene(p).map_or(1, |s| s.parts);
    let fits_joined = |p: Precision| {
        scene(p).is_some_and(|s| s.parts <= crate::JOINED_MAX as usize && !s.share && !s.live)
    };
    let joined = !i.subset
        && i.device_joins
        && i.settings_joined
        && single
        && parts(first) > 1
        && fits_joined(first)
        && (!adaptive || fits_joined(Precision::F64));
    let several = i.caster.needs_scene && parts(first) > 1 && !joined;
    // The adaptive build indexes the f64 scene with the f32 scene's cells
    // and references: both whole (one part, not live) over the same grid.
    let whole_shape = |p: Precision| {
        scene(p)
            .filter(|s| s.parts == 1 && !s.live)
            .map(|s| s.shape)
    };
    let inline = adaptive
        && i.adaptive_mode == AdaptiveMode::Inline
        && single
        && whole_shape(Precision::F32).is_some()
        && whole_shape(Precision::F32) == whole_shape(Precision::F64);
    let mut caster = i.caster;
    if adaptive && single {
        // The recast's f32 pass takes the f64 ray rounded, as the CPU
        // casters and the build do (only the f64 parameters needed).
        let build = if inline {
            Adaptive::Inline
        } else {
            Adaptive::Recast
        };
        let v = Variant::of(Program::Single).adaptive(build);
        caster = CasterInfo {
            variant: v,
            big: Some(v.big()),
            ..caster
        };
    }
    if joined {
        caster = caster.joined();
    }
    FramePlan {
        first,
        adaptive,
        whole,
        joined,
        several,
        inline,
        caster,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::registry::registry;

    /// Every input: each caster, precision and mode, scenes absent, whole
    /// or in parts (shared, live, more than the joined walk takes), grids
    /// f32 resolves or not, the f64 grid like the f32 one or not, the
    /// device and settings with and without the joined walk, both adaptive
    /// modes. The plan holds its invariants everywhere, and each variant it
    /// names is built.
    #[test]
    fn every_input_gives_a_plan_that_holds() {
        let shapes = [[1, 1, 1, 0, 0, 0, 0], [2, 2, 2, 0, 0, 0, 0]];
        let mut summaries = vec![None];
        for parts in [1, 2, crate::JOINED_MAX as usize + 1] {
            for share in [false, true] {
                for live in [false, true] {
                    for f32_resolves in [false, true] {
                        for shape in shapes {
                            summaries.push(Some(SceneSummary {
                                parts,
                                share,
                                live,
                                shape,
                                f32_resolves,
                            }));
                        }
                    }
                }
            }
        }
        let mut n = 0;
        for &caster in registry() {
            for mode in PrecisionMode::ALL {
                if mode == PrecisionMode::Adaptive && !caster.adaptive {
                    continue;
                }
                for s32 in &summaries {
                    for s64 in &summaries {
                        for device_joins in [false, true] {
                            for (settings_joined, subset) in
                                [(false, false), (true, false), (true, true)]
                            {
                                for adaptive_mode in [AdaptiveMode::Inline, AdaptiveMode::Recast] {
                                    let i = FrameInput {
                                        caster,
                                        mode,
                                        subset,
                                        scenes: [*s32, *s64],
                                        device_joins,
                                        settings_joined,
                                        adaptive_mode,
                                    };
                                    check(&i, &frame(&i));
                                    n += 1;
                                }
                            }
                        }
                    }
                }
            }
        }
        assert!(n > 100_000, "{n} inputs");
    }

    fn check(i: &FrameInput, p: &FramePlan) {
        let resolves = i.scenes[0].is_none_or(|s| s.f32_resolves);
        let asked = i.mode == PrecisionMode::Adaptive;
        // Precision: as asked, but adaptive over a grid f32 cannot
        // resolve is the f64 frame, every pixel recast.
        assert_eq!(p.whole, asked && !resolves, "{i:?}");
        assert_eq!(p.adaptive, asked && resolves, "{i:?}");
        let f64 = i.mode == PrecisionMode::F64 || p.whole;
        assert_eq!(p.first == Precision::F64, f64, "{i:?}");
        // The joined walk: vk-single's only, where device and settings
        // allow it, over several parts each precision's scene can join.
        if p.joined {
            assert!(i.device_joins && i.settings_joined && !i.subset, "{i:?}");
            assert_eq!(i.caster.variant, Variant::of(Program::Single));
            let s = i.scenes[p.first.slot()].expect("a scene");
            assert!(s.parts > 1 && s.parts <= crate::JOINED_MAX as usize && !s.share && !s.live);
            assert!(p.caster.variant.joined && !p.several);
        } else {
            assert!(!p.caster.variant.joined, "{i:?}");
        }
        // The adaptive build: in core, both scenes over one grid.
        if p.inline {
            assert!(p.adaptive && i.adaptive_mode == AdaptiveMode::Inline);
            let (a, b) = (i.scenes[0].expect("f32"), i.scenes[1].expect("f64"));
            assert!(a.parts == 1 && b.parts == 1 && !a.live && !b.live && a.shape == b.shape);
            assert_eq!(p.caster.variant.adaptive, Adaptive::Inline);
        } else {
            assert_ne!(p.caster.variant.adaptive, Adaptive::Inline, "{i:?}");
        }
        // The recast's f32 pass is vk-single's with the rounded ray.
        if p.adaptive && !p.inline && i.caster.variant == Variant::of(Program::Single) {
            assert_eq!(p.caster.variant.adaptive, Adaptive::Recast);
        }
        if !p.adaptive {
            assert!(!p.caster.variant.is_adaptive(), "{i:?}");
        }
        // Every variant a pass takes is built.
        let mut vs = vec![p.caster.variant, p.caster.list_variant()];
        vs.extend(p.caster.big);
        for v in vs {
            assert!(v.exists(), "{}: {v} for {i:?}", i.caster.name);
        }
    }
}
