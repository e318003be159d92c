//! The records the host shares with the shaders beyond `grid::flat`'s
//! (which the shaders read as they are): the bindings and offsets of the
//! buffers, the part table's shape, the frame parameters and the
//! per-pixel answer. Each mirrors a struct of `shaders/common.glsl` in
//! scalar block layout; `tests/layout.rs` checks every member offset and
//! size against the compiled SPIR-V, and `vk-selftest` against the device.

use bytemuck::{Pod, Zeroable};
use grid::{Camera, Real};

/// Storage-buffer bindings of every caster shader (`common.glsl`; 8 holds
/// the instrumented build's counters, 9 the scene's occupancy bits; 10 to
/// 13 the f64 scene's metadata, reference points and triangles and the f64
/// parameters, which the adaptive build's f64 instance reads, `f64.glsl`;
/// 14 the joined walk's part table).
pub(crate) const BINDINGS: u32 = 15;

/// Most out-of-core parts the joined walk takes (the size of its part
/// table): a scene in more parts is walked pass by pass.
pub const JOINED_MAX: u32 = 64;
/// The least alignment of a buffer's device address where the joined walk
/// may read it (common.glsl's `buffer_reference_align`s).
pub(crate) const JOINED_ALIGN: u64 = 16;

/// The binding of the joined walk's part table (at [`TABLE_AT`] in the
/// parameter buffer).
pub(crate) const TABLE_BINDING: u32 = 14;

/// Where the joined walk's part table starts in the parameter buffer,
/// bytes (after the f64 parameters, at a multiple of every device's
/// storage-buffer alignment).
pub(crate) const TABLE_AT: u64 = 1024;

/// Words of the part table (common.glsl, `cast::joined_table`): the
/// count and two offsets, the split tree's nodes (at most `JOINED_MAX`, 4
/// words each), each part's box (6 words each), each part's device
/// addresses of cells, references, reference points, triangles and
/// occupancy (5 × 2 words each).
pub(crate) const TABLE_WORDS: u64 = 3 + 20 * JOINED_MAX as u64;

/// Where the f64 parameters of an adaptive build's pass start in the
/// parameter buffer (binding 13), bytes: after the f32 ones, at an offset
/// every device's storage-buffer alignment divides.
pub(crate) const PARAMS64_AT: u64 = 256;

/// The buffers of an uploaded scene (part): meta, cells, ref_tris,
/// ref_points, triangles, occupancy bits.
pub(crate) const SCENE_BUFFERS: usize = 6;

/// The binding of each scene buffer (common.glsl): 5 to 8 are the frame's
/// own (parameters, output, list, statistics).
pub(crate) const SCENE_BINDINGS: [u32; SCENE_BUFFERS] = [0, 1, 2, 3, 4, 9];

/// The f64 scene's buffers an f32 pass of the adaptive build reads
/// (`f64.glsl`): `(index among a part's SCENE_BUFFERS, binding)` for the
/// metadata, reference points and triangles; cells, references and
/// occupancy are the f32 scene's.
pub(crate) const F64_SCENE_BINDINGS: [(usize, u32); 3] = [(0, 10), (3, 11), (4, 12)];

/// The binding of the f64 parameters (at [`PARAMS64_AT`] in the parameter
/// buffer).
pub(crate) const PARAMS64_BINDING: u32 = 13;

/// Where the split tree's nodes start in the part table (words).
pub(crate) const TABLE_NODES: usize = 3;
/// A part table child that is a part (its index in the low bits).
pub(crate) const TABLE_LEAF: u32 = 0x8000_0000;

/// `Params` of `common.glsl`: the camera and the frame.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Params<S> {
    /// Eye point.
    pub eye: [S; 3],
    /// Forward unit vector.
    pub f: [S; 3],
    /// Right unit vector.
    pub r: [S; 3],
    /// Up unit vector.
    pub v: [S; 3],
    /// `tan(fovy / 2)`.
    pub th: S,
    /// Width over height.
    pub aspect: S,
    /// Near clip plane.
    pub near: S,
    /// Far clip plane.
    pub far: S,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// `PARAM_*` bits.
    pub flags: u32,
    /// Pixels in the list buffer (with [`PARAM_LIST`]).
    pub list_count: u32,
    /// The work-group size of the pipeline (`Settings::workgroup`), the
    /// value the host's dispatch arithmetic used.
    pub workgroup: [u32; 2],
    /// `vk-packet`: packets whose footprint spans more cells are cast ray
    /// by ray (0: no limit); set on llvmpipe, which ends every loop of an
    /// invocation after 65 535 iterations in all.
    pub loop_budget: u32,
    /// With [`PARAM_RESTART`]: where the listed rays' start parameters
    /// begin in the list buffer (entry `k` starts at word
    /// `restart_offset + k`).
    pub restart_offset: u32,
    /// First cell of the box the single-ray walk covers (an out-of-core
    /// part; zeros: the grid).
    pub part_lo: [u32; 3],
    /// One past the last cell of that box (the grid's dims: the grid).
    pub part_hi: [u32; 3],
    /// With [`PARAM_LIST`]: invocations per listed ray (the first of each
    /// `list_spread` consecutive ones casts it; 0 counts as 1).
    pub list_spread: u32,
    /// With [`PARAM_COUNTED`]: the word where the list's head begins in
    /// the list buffer (its entry count, then the entries from
    /// [`LIST_HEAD`] words on); the device wrote both. Also keeps the f64
    /// struct free of implicit padding.
    pub list_base: u32,
}

/// [`Params::flags`]: cast only the listed pixels.
pub const PARAM_LIST: u32 = 1;
/// [`Params::flags`]: with [`PARAM_LIST`], start each ray at the
/// parameter at [`Params::restart_offset`] in the list (a
/// [`PixelOut::restart`] of an earlier pass: the adaptive recast).
pub const PARAM_RESTART: u32 = 2;
/// [`Params::flags`]: with [`PARAM_LIST`], the list's count and entries
/// are where the device wrote them, at [`Params::list_base`] (the
/// out-of-core walk on the device); [`Params::list_count`] is ignored.
pub const PARAM_COUNTED: u32 = 4;
/// [`Params::flags`]: the scene is in several out-of-core parts: a ray
/// that misses the whole grid's box answers a miss with [`PIXEL_OUTSIDE`].
pub const PARAM_PARTS: u32 = 8;
/// [`Params::flags`]: an orthographic camera ([`grid::Camera::ortho`]):
/// parallel rays along `f` from per-pixel origins, `th` half the view's
/// height.
pub const PARAM_ORTHO: u32 = 16;
/// Words of a device-written list's head before its entries: the count,
/// the indirect dispatch sizes of a cast pass and of a collection over
/// the list (`collect.comp`), padding to 256 bytes.
pub const LIST_HEAD: u32 = 64;

/// `PixelOut` of `common.glsl`: one pixel's answer (`tri == u32::MAX`: a
/// miss).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default, Pod, Zeroable)]
pub struct PixelOut {
    /// Ray parameter of the hit.
    pub t: f32,
    /// Barycentric `u`.
    pub u: f32,
    /// Barycentric `v`.
    pub v: f32,
    /// Global triangle id.
    pub tri: u32,
    /// `PIXEL_*` bits.
    pub flags: u32,
    /// Ray parameter of the entry of the first uncertain cell (0: none);
    /// the adaptive recast starts there ([`PARAM_RESTART`]).
    pub restart: f32,
}

/// [`PixelOut::flags`]: the answer rests on crossings too close for this
/// precision (recast in f64 by the adaptive precision).
pub const PIXEL_UNCERTAIN: u32 = 1;
/// [`PixelOut::flags`]: a per-ray buffer overflowed; recast with the large
/// buffers.
pub const PIXEL_OVERFLOW: u32 = 2;
/// [`PixelOut::flags`]: the adaptive build answered one or more of the
/// ray's cells in f64 in the same pass ([`crate::AdaptiveMode::Inline`]).
pub const PIXEL_RESOLVED: u32 = 4;
/// [`PixelOut::flags`]: the ray misses the whole grid's box (set with
/// [`PARAM_PARTS`]): no out-of-core part can hit it, so the walk over
/// parts drops it after the first.
pub const PIXEL_OUTSIDE: u32 = 8;

/// Words of the collection buffer's header (`collect.comp`): the overflow
/// and uncertain counters, the pixel count and the capacity of a list, the
/// counter of pixels answered in part in f64 in the pass (word 4), the
/// out-of-core walk's step (words 5-10) and overflow counter (word 11),
/// padding to 256 bytes (the largest storage-buffer offset alignment).
pub const COLLECT_HEADER: u64 = 64;
/// `collect.comp`'s modes: the frame's recast lists (overflow, uncertain);
/// the out-of-core walk's collection after a part's pass, after its
/// overflow recast, and the step writing a list's dispatch sizes.
pub const COLLECT_MODE_FRAME: u32 = 0;
/// See [`COLLECT_MODE_FRAME`].
pub const COLLECT_MODE_PART: u32 = 1;
/// See [`COLLECT_MODE_FRAME`].
pub const COLLECT_MODE_PART_BIG: u32 = 2;
/// See [`COLLECT_MODE_FRAME`].
pub const COLLECT_MODE_FINISH: u32 = 3;
/// The high bit of an entry of a device-written list: an earlier
/// out-of-core part left the pixel uncertain (the cast ORs
/// [`PIXEL_UNCERTAIN`] into its answer).
pub const ENTRY_CARRY: u32 = 1 << 31;

/// `PresentParams::flags` (`present.comp`): the target wants B, G, R, A
/// bytes.
pub const PRESENT_BGRA: u32 = 1;
/// `PresentParams::flags`: colour each pixel by the per-pixel colours
/// (`Presenter::set_pixel_colors`), not by its triangle's.
pub const PRESENT_PIXEL_TINT: u32 = 2;

/// The constants above as the shaders `#define` them (name, value), for
/// the test that holds both sides equal.
pub const SHADER_CONSTANTS: &[(&str, u64)] = &[
    ("TRI_FLAG_STOCK", grid::flat::TRI_FLAG_STOCK as u64),
    ("TRI_FLAG_BOX", grid::flat::TRI_FLAG_BOX as u64),
    ("PARAM_LIST", PARAM_LIST as u64),
    ("PARAM_RESTART", PARAM_RESTART as u64),
    ("PARAM_COUNTED", PARAM_COUNTED as u64),
    ("PARAM_PARTS", PARAM_PARTS as u64),
    ("PARAM_ORTHO", PARAM_ORTHO as u64),
    ("LIST_HEAD", LIST_HEAD as u64),
    ("PIXEL_UNCERTAIN", PIXEL_UNCERTAIN as u64),
    ("PIXEL_OVERFLOW", PIXEL_OVERFLOW as u64),
    ("PIXEL_RESOLVED", PIXEL_RESOLVED as u64),
    ("PIXEL_OUTSIDE", PIXEL_OUTSIDE as u64),
    ("COLLECT_HEADER", COLLECT_HEADER),
    ("COLLECT_MODE_FRAME", COLLECT_MODE_FRAME as u64),
    ("COLLECT_MODE_PART", COLLECT_MODE_PART as u64),
    ("COLLECT_MODE_PART_BIG", COLLECT_MODE_PART_BIG as u64),
    ("COLLECT_MODE_FINISH", COLLECT_MODE_FINISH as u64),
    ("ENTRY_CARRY", ENTRY_CARRY as u64),
    ("PART_TABLE_BINDING", TABLE_BINDING as u64),
    ("JOINED_MAX", JOINED_MAX as u64),
    ("TABLE_LEAF", TABLE_LEAF as u64),
    ("PRESENT_BGRA", PRESENT_BGRA as u64),
    ("PRESENT_PIXEL_TINT", PRESENT_PIXEL_TINT as u64),
    ("DESIGN_SLOT_HOST", DESIGN_SLOT_HOST as u64),
];

macro_rules! pod {
    ($($t:ty = $size:expr),* $(,)?) => {$(
        // SAFETY: repr(C), every field is Pod, and the size assertion below
        // proves there is no implicit padding.
        unsafe impl Zeroable for $t {}
        unsafe impl Pod for $t {}
        const _: () = assert!(std::mem::size_of::<$t>() == $size);
    )*};
}
pod!(Params<f32> = 128, Params<f64> = 192);
const _: () = assert!(std::mem::size_of::<PixelOut>() == 24);

impl<S: Real> Params<S> {
    /// The parameters of `camera`'s frame, rounded to `S`, for a pipeline
    /// of work-group size `workgroup`.
    pub fn new(camera: &Camera, workgroup: [u32; 2]) -> Self {
        let fr = camera.frame();
        let a = |v: grid::glam::DVec3| [S::from_f64(v.x), S::from_f64(v.y), S::from_f64(v.z)];
        Self {
            eye: a(camera.eye),
            f: a(fr.f),
            r: a(fr.r),
            v: a(fr.v),
            th: S::from_f64(fr.th),
            aspect: S::from_f64(fr.aspect),
            near: S::from_f64(camera.near),
            far: S::from_f64(camera.far),
            width: camera.width,
            height: camera.height,
            flags: if camera.ortho.is_some() {
                PARAM_ORTHO
            } else {
                0
            },
            list_count: 0,
            workgroup,
            loop_budget: 0,
            restart_offset: 0,
            part_lo: [0; 3],
            part_hi: [u32::MAX; 3],
            list_spread: 1,
            list_base: 0,
        }
    }
}

/// One region of a live update's scatter (`scatter.comp`'s `Regions`):
/// the destination's device address, the first source word, the words.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub(crate) struct ScatterRegion {
    pub(crate) dst: [u32; 2],
    pub(crate) src_word: u32,
    pub(crate) words: u32,
}

/// `scatter.comp`'s push constants: the staging buffer's address, the
/// region table's, the first region of the dispatch.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub(crate) struct ScatterPush {
    pub(crate) src: [u32; 2],
    pub(crate) regions: [u32; 2],
    pub(crate) first: u32,
}

/// The design query's bindings (`design.comp`): the tree's nodes, the
/// triangles' corners and plane normals, the points, the slots found.
pub(crate) const DESIGN_BINDINGS: u32 = 5;

/// `design.comp`'s push constants.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub(crate) struct DesignPush {
    /// Query points.
    pub(crate) points: u32,
}

/// `design.comp`'s slot of a point it left to the host (its stack ran
/// out), beside `u32::MAX` for none (an empty design).
pub const DESIGN_SLOT_HOST: u32 = 0xffff_fffe;

/// Words of a scatter region at most: a longer range takes several work
/// groups.
const SCATTER_WORDS: u64 = 4096;

/// The scatter's region table for `copies` (destination buffer, offset in
/// the packed bytes, offset in the destination, size) whose destinations
/// are at `address`, ranges longer than [`SCATTER_WORDS`] split: `None`
/// where a range is not whole words.
pub(crate) fn scatter_regions<B: Copy>(
    copies: &[(B, u64, u64, u64)],
    address: impl Fn(B) -> u64,
) -> Option<Vec<ScatterRegion>> {
    let mut out = Vec::with_capacity(copies.len());
    for &(dst, from, to, size) in copies {
        if from % 4 != 0 || to % 4 != 0 || size % 4 != 0 {
            return None;
        }
        let base = address(dst) + to;
        let mut k = 0;
        while k < size / 4 {
            let words = (size / 4 - k).min(SCATTER_WORDS);
            let a = base + 4 * k;
            out.push(ScatterRegion {
                dst: [a as u32, (a >> 32) as u32],
                src_word: u32::try_from(from / 4 + k).ok()?,
                words: words as u32,
            });
            k += words;
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The scatter's regions: word offsets from byte offsets, destination
    /// addresses per buffer, long ranges split at `SCATTER_WORDS`, ranges
    /// that are not whole words refused (the copies take them).
    #[test]
    fn scatter_regions_split_long_ranges_and_refuse_partial_words() {
        let (a, b) = (1u32, 2u32);
        let address = |buf: u32| if buf == a { 0x1_0000_0000 } else { 0x2000 };
        let long = 4 * SCATTER_WORDS + 8;
        let r = scatter_regions(&[(a, 0, 16, 8), (b, 8, 4, long)], address).unwrap();
        let at = |x: u64| [x as u32, (x >> 32) as u32];
        assert_eq!(
            r,
            vec![
                ScatterRegion {
                    dst: at(0x1_0000_0010),
                    src_word: 0,
                    words: 2
                },
                ScatterRegion {
                    dst: at(0x2004),
                    src_word: 2,
                    words: SCATTER_WORDS as u32
                },
                ScatterRegion {
                    dst: at(0x2004 + 4 * SCATTER_WORDS),
                    src_word: 2 + SCATTER_WORDS as u32,
                    words: 2
                },
            ]
        );
        assert_eq!(scatter_regions(&[(a, 0, 0, 6)], address), None);
        assert_eq!(scatter_regions(&[(a, 2, 0, 8)], address), None);
        assert_eq!(scatter_regions(&[(a, 0, 0, 0)], address), Some(Vec::new()));
        // scatter.comp reads a region as a uvec4 and the push constants at
        // offsets 0, 8, 16.
        assert_eq!(std::mem::size_of::<ScatterRegion>(), 16);
        assert_eq!(std::mem::size_of::<ScatterPush>(), 20);
    }
}
