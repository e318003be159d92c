//! The `vk-*` casters' frames: the state they keep beside the device (the
//! uploaded scenes, the frame's buffers) and the records of a frame, with
//! the work in files below: the scene upload ([`scene`]), recording a pass
//! ([`record`]), the frame read back with its host-listed recasts
//! ([`frame`]), the frame kept on the device ([`on_device`]), measurements
//! ([`stats`]) and the layout self-test ([`selftest`]).

mod design;
mod frame;
mod live;
mod on_device;
mod open;
mod record;
mod scene;
mod selftest;
mod stats;

use crate::abi::layout::{
    Params, PixelOut, COLLECT_HEADER, COLLECT_MODE_FINISH, COLLECT_MODE_FRAME, COLLECT_MODE_PART,
    COLLECT_MODE_PART_BIG, ENTRY_CARRY, LIST_HEAD, PARAM_COUNTED, PARAM_LIST, PARAM_PARTS,
    PARAM_RESTART, PIXEL_OUTSIDE, PIXEL_OVERFLOW, PIXEL_RESOLVED, PIXEL_UNCERTAIN,
};
use crate::abi::layout::{
    BINDINGS, F64_SCENE_BINDINGS, JOINED_MAX, PARAMS64_AT, PARAMS64_BINDING, SCENE_BINDINGS,
    SCENE_BUFFERS, TABLE_AT, TABLE_BINDING, TABLE_LEAF, TABLE_NODES, TABLE_WORDS,
};
use crate::abi::{Program, Stats, Variant};
use crate::pipelines::{PipelineKey, Pipelines};
use crate::plan::{FrameInput, FramePlan, SceneSummary};
use crate::registry::{find, CasterInfo};
use crate::vk::commands::memory_barrier;
use crate::vk::{Buffer, Device, Memory};
use crate::{Settings, VkError};
use ash::vk;
use bytemuck::Pod;
use grid::flat::{CellRecord, FlatGrid, GridMeta, TriRecord};
use grid::split::{Budget, SplitTree};
use grid::{Camera, Hit, HitBuffer, Precision, PrecisionMode, Real};
use std::time::Instant;

/// The most footprint cells a `vk-packet` packet may span on a CPU device
/// (llvmpipe) before it is cast ray by ray.
const LLVMPIPE_PACKET_CELLS: u32 = 2048;

/// Counters of [`Gpu::cast_stats`]: the eight of
/// `cast_cpu::count::RayStats`, then the clocked build's three (the
/// subgroup clock's ticks over the rays, in 16s: whole rays, the walk's
/// steps to occupied cells, changes of out-of-core part; zero where the
/// device has no shader clock).
pub const STAT_COUNTERS: usize = 11;

/// The driver for one device: the device (`crate::vk`), its pipelines
/// and what the casters keep there (scenes, live mirrors, the frame's
/// buffers). Each layer's objects free themselves; the device goes last.
pub struct Gpu {
    /// Dropped first: its buffers.
    pub(crate) state: State,
    pub(crate) pipes: Pipelines,
    pub(crate) dev: Device,
    pub(crate) settings: Settings,
}

impl Gpu {
    /// An error where the device cannot cast in `precision`.
    pub(crate) fn need(&self, precision: Precision) -> Result<(), VkError> {
        self.dev.need_f64(precision == Precision::F64)
    }

    /// The pixel answers of the last cast, on the device (the presenter
    /// shades them).
    pub(crate) fn pixel_answers(&self) -> &Buffer {
        self.state.frame.get(Slot::Out)
    }
}

impl Drop for Gpu {
    fn drop(&mut self) {
        // The buffers and pipelines are dropped after this, with no work
        // left that uses them.
        self.dev.wait_idle();
    }
}

/// One cast frame.
#[derive(Clone, Debug)]
pub struct Frame {
    /// The hit buffer (docs/CONVENTIONS.md).
    pub hits: HitBuffer,
    /// GPU time of the main dispatch (timestamps), ms; the host's time
    /// around the submission where the device has no timestamps.
    pub cast_ms: f64,
    /// GPU time of the list passes (overflow and adaptive recasts), ms.
    pub recast_ms: f64,
    /// Everything: parameters, dispatches, read-back and hit buffer, ms.
    pub frame_ms: f64,
    /// Pixels whose answer was uncertain in the cast precision.
    pub uncertain: usize,
    /// Pixels given f64 answers (adaptive): in the f32 pass or recast.
    pub recast: usize,
    /// Of `recast`, the pixels whose uncertain cells the adaptive build
    /// answered in f64 within the f32 pass ([`crate::AdaptiveMode::Inline`]);
    /// the others were recast by a list pass.
    pub in_pass: usize,
    /// Pixels recast with the large per-ray buffers.
    pub overflow_recast: usize,
    /// Pixels that overflowed even the large buffers (answered as misses;
    /// none on any scene we know).
    pub unresolved: Vec<u32>,
    /// Per pixel, the out-of-core part holding its hit (its index among
    /// the scene's parts; `u32::MAX`: a miss; empty for the test casters
    /// and for parts walked in one pass, [`crate::Settings::joined`]).
    pub hit_part: Vec<u32>,
    /// The scene's out-of-core parts were walked in one pass
    /// ([`crate::Settings::joined`]).
    pub joined: bool,
}

impl Frame {
    /// The frame's times and counts without its answers, as
    /// [`Gpu::cast_on_device`] reports them (listed by the host).
    pub fn summary(&self) -> DeviceFrame {
        DeviceFrame {
            cast_ms: self.cast_ms,
            recast_ms: self.recast_ms,
            frame_ms: self.frame_ms,
            uncertain: self.uncertain,
            recast: self.recast,
            in_pass: self.in_pass,
            overflow_recast: self.overflow_recast,
            unresolved: self.unresolved.len(),
            host_lists: true,
            joined: self.joined,
        }
    }
}

/// A box of cells `[lo, hi)`.
pub(crate) type CellBox = ([u32; 3], [u32; 3]);

/// The `part` of a pass that walks every part of the scene at once (the
/// joined walk: `-joined` variants, every part reached through the part
/// table's buffer addresses).
const JOINED: usize = usize::MAX;

/// The buffers of a part (indices among [`SCENE_BUFFERS`]) whose addresses
/// the part table holds: all but the metadata, which every part shares.
const TABLE_BUFFERS: [usize; 5] = [1, 2, 3, 4, 5];

/// The out-of-core parts of a split grid front to back for `eye` (world
/// coordinates), by the split's BSP over cell coordinates.
pub(crate) fn eye_order(
    tree: &SplitTree,
    origin: [f64; 3],
    inv_cell: [f64; 3],
    eye: grid::glam::DVec3,
) -> Vec<usize> {
    let e = eye.to_array();
    tree.front_to_back([0, 1, 2].map(|k| (e[k] - origin[k]) * inv_cell[k]))
}

/// The joined walk's part table (common.glsl): the count and where the
/// boxes and the addresses start (words), the split tree's nodes from word
/// 3 (the root first; axis, the upper side's first cell, the lower child,
/// the upper child; a child with [`TABLE_LEAF`] set is that part, else a
/// node), every part's box, then every part's buffer addresses (cells,
/// references, reference points, triangles, occupancy; low word first).
/// A ray finds the part of a cell by the tree, so the walk goes on from
/// part to part as the in-core walk goes from cell to cell.
fn joined_table(tree: &SplitTree, boxes: &[CellBox], addresses: &[[u64; 5]]) -> Vec<u32> {
    let max = JOINED_MAX as usize;
    let (boxes_at, addresses_at) = (TABLE_NODES + 4 * max, TABLE_NODES + 10 * max);
    let mut t = vec![0u32; TABLE_WORDS as usize];
    t[..3].copy_from_slice(&[boxes.len() as u32, boxes_at as u32, addresses_at as u32]);
    let mut nodes: Vec<[u32; 4]> = Vec::new();
    // The node of `tree` appended (its children after it), or a leaf's
    // child word.
    fn put(tree: &SplitTree, nodes: &mut Vec<[u32; 4]>) -> u32 {
        match tree {
            SplitTree::Leaf(p) => TABLE_LEAF | *p as u32,
            SplitTree::Node { axis, at, lo, hi } => {
                let k = nodes.len();
                nodes.push([*axis as u32, *at, 0, 0]);
                let l = put(lo, nodes);
                let h = put(hi, nodes);
                nodes[k][2] = l;
                nodes[k][3] = h;
                k as u32
            }
        }
    }
    let root = put(tree, &mut nodes);
    if nodes.is_empty() {
        // One part: a root whose both sides are it.
        nodes.push([0, 0, root, root]);
    }
    for (k, n) in nodes.iter().enumerate() {
        t[TABLE_NODES + 4 * k..TABLE_NODES + 4 * k + 4].copy_from_slice(n);
    }
    for (p, (lo, hi)) in boxes.iter().enumerate() {
        let at = boxes_at + 6 * p;
        t[at..at + 3].copy_from_slice(lo);
        t[at + 3..at + 6].copy_from_slice(hi);
    }
    for (p, a) in addresses.iter().enumerate() {
        for (k, &x) in a.iter().enumerate() {
            let at = addresses_at + 10 * p + 2 * k;
            t[at] = x as u32;
            t[at + 1] = (x >> 32) as u32;
        }
    }
    t
}

/// A frame's mode as (the first pass in f64, the adaptive precision).
/// GPU times and recast counts of a frame, summed over its passes.
#[derive(Default)]
struct Acc {
    cast_ms: f64,
    recast_ms: f64,
    overflow_recast: usize,
    unresolved: Vec<u32>,
    /// Per pixel, the (global) part holding the hit.
    hit_part: Vec<u32>,
}

/// What a dispatch's submission does after the pass.
#[derive(Clone, Copy)]
enum Tail {
    /// Copies the first bytes of the pixel answers to the read-back buffer.
    ReadBack(u64),
    /// Lists the pixels to recast (`collect.comp`, over the `pixels` of the
    /// frame into lists of `cap` entries) and copies the counters to the
    /// read-back buffer.
    Collect {
        pipeline: vk::Pipeline,
        pixels: u32,
        cap: u32,
    },
}

/// How a pass picks its pixels: the whole image (`count` 0) or the first
/// `count` entries of the bound list, with their start parameters from
/// word `restart_offset` of it.
#[derive(Clone, Copy, Default)]
struct Listing {
    count: u32,
    restart_offset: Option<u32>,
    /// The list's count and entries are where the device wrote them, a
    /// list head at this word of the list binding ([`PARAM_COUNTED`]).
    counted: Option<u32>,
}

/// Words of the header the host reads back after a collection: words
/// 0-11 (`collect.comp`).
const COLLECT_WORDS: usize = 12;

/// Bytes of the header the host reads back after a collection.
const COLLECT_READ: u64 = COLLECT_WORDS as u64 * 4;

/// The most rays a list pass spreads over several invocations each
/// ([`crate::Settings::list_spread`]): beyond, the pass has work enough to
/// hide latency.
pub const SPREAD_MAX_RAYS: u32 = 1 << 16;

/// The work groups of the collection over `pixels` (64 invocations each,
/// rows of at most 65 535 groups).
fn collect_groups(pixels: u32) -> [u32; 2] {
    list_groups(pixels.div_ceil(64))
}

/// `groups` work groups as rows of at most 65 535 (at least one).
fn list_groups(groups: u32) -> [u32; 2] {
    let groups = groups.max(1);
    let gx = groups.min(65_535);
    [gx, groups.div_ceil(gx)]
}

/// A frame cast by [`Gpu::cast_on_device`]: the answers stay on the device
/// ([`Gpu::read_hits`] reads them; the presenter shades them there).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DeviceFrame {
    /// GPU time of the main dispatch, ms (as [`Frame::cast_ms`]).
    pub cast_ms: f64,
    /// GPU time of the list collections and the list passes, ms.
    pub recast_ms: f64,
    /// Everything on the host's clock, ms.
    pub frame_ms: f64,
    /// As [`Frame::uncertain`].
    pub uncertain: usize,
    /// As [`Frame::recast`].
    pub recast: usize,
    /// As [`Frame::in_pass`].
    pub in_pass: usize,
    /// As [`Frame::overflow_recast`].
    pub overflow_recast: usize,
    /// Pixels that overflowed even the large buffers ([`Frame::unresolved`]).
    pub unresolved: usize,
    /// The frame went the host's way ([`Gpu::cast`]'s passes with their
    /// read-backs): an adaptive frame over a scene in several out-of-core
    /// parts walked pass by pass, or a recast that overflowed in f64.
    pub host_lists: bool,
    /// The scene's out-of-core parts were walked in one pass, every part
    /// reached by its buffer addresses ([`crate::Settings::joined`]).
    pub joined: bool,
}

/// The scene's buffers on the device in one precision.
pub(crate) struct SceneBufs {
    /// The out-of-core parts' buffers (one part when the grid fits).
    pub(crate) parts: Vec<[Buffer; SCENE_BUFFERS]>,
    /// Their cell boxes, `[lo, hi)`.
    boxes: Vec<CellBox>,
    /// Their indices among the parts of the whole scene (sort-last: a
    /// driver holds some of them).
    global_ids: Vec<u32>,
    /// The parts are a share of the scene's (sort-last): its frames name
    /// each hit's part ([`Frame::hit_part`]), so they are walked part by
    /// part.
    share: bool,
    /// Their device addresses of cells, references, reference points,
    /// triangles and occupancy, for the joined walk (empty without buffer
    /// addresses).
    addresses: Vec<[u64; 5]>,
    /// Their BSP, for the front-to-back order.
    tree: SplitTree,
    /// Grid origin and reciprocal cell size (the eye's cell coordinates).
    origin: [f64; 3],
    inv_cell: [f64; 3],
    pub(crate) structures: Vec<u32>,
    pub(crate) bytes: u64,
    /// f32 resolves the grid (`GridMeta::f32_resolves`; true for f64).
    f32_resolves: bool,
    /// The whole grid's dimensions and counts (cells, references,
    /// triangles, structures): the adaptive build indexes the f64 scene
    /// with the f32 scene's cells and references, so both must agree.
    shape: [u32; 7],
}

/// What the pixel answers on the device are a frame of.
#[derive(Clone, Copy)]
struct LastFrame {
    size: [u32; 2],
    scene: Option<Precision>,
}

/// The buffers a frame binds, one per [`Slot`].
pub(crate) struct FrameBuffers {
    bufs: [Buffer; Slot::ALL.len()],
}

/// A buffer of the frame, with what it is made as.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Slot {
    /// The pixel answers of the last cast (the presenter shades them).
    Out,
    /// The host's copy of the pixel answers.
    ReadBack,
    /// The frame parameters, the f64 parameters and the part table.
    Params,
    /// The host's list of pixels for a pass.
    List,
    /// Bound where a binding has nothing to hold.
    Dummy,
    /// The lists of a frame kept on the device (`collect.comp`).
    Collect,
    /// The instrumented build's counters (`Gpu::cast_stats`).
    Stats,
}

impl Slot {
    const ALL: [Slot; 7] = [
        Slot::Out,
        Slot::ReadBack,
        Slot::Params,
        Slot::List,
        Slot::Dummy,
        Slot::Collect,
        Slot::Stats,
    ];

    /// Name, usage, memory and least size.
    fn spec(self) -> (&'static str, vk::BufferUsageFlags, Memory, u64) {
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let dst = vk::BufferUsageFlags::TRANSFER_DST;
        let src = vk::BufferUsageFlags::TRANSFER_SRC;
        match self {
            // TRANSFER_DST: Gpu::upload_pixels.
            Slot::Out => ("pixels", storage | src | dst, Memory::GpuOnly, 16),
            Slot::ReadBack => ("read-back", dst, Memory::Readback, 16),
            Slot::Params => (
                "params",
                storage | dst,
                Memory::GpuOnly,
                TABLE_AT + TABLE_WORDS * 4,
            ),
            Slot::List => ("list", storage | dst, Memory::GpuOnly, 16),
            Slot::Dummy => ("dummy", storage, Memory::GpuOnly, 256),
            Slot::Collect => (
                "collection",
                storage | dst | src | vk::BufferUsageFlags::INDIRECT_BUFFER,
                Memory::GpuOnly,
                16,
            ),
            Slot::Stats => ("stats", storage, Memory::Upload, 4 * STAT_COUNTERS as u64),
        }
    }
}

impl FrameBuffers {
    /// Every slot at its least size, made together with the driver: a
    /// frame never runs without them.
    fn new(dev: &mut Device) -> Result<Self, VkError> {
        let mut made = Vec::with_capacity(Slot::ALL.len());
        for s in Slot::ALL {
            let (name, usage, memory, least) = s.spec();
            made.push(dev.buffer(name, least, usage, memory)?);
        }
        match made.try_into() {
            Ok(bufs) => Ok(Self { bufs }),
            Err(_) => unreachable!("one buffer a slot"),
        }
    }

    pub(crate) fn get(&self, s: Slot) -> &Buffer {
        &self.bufs[s as usize]
    }

    /// The read-back buffer's bytes (its memory is host-visible and kept
    /// mapped by the allocator).
    fn read_back(&self) -> &[u8] {
        self.get(Slot::ReadBack)
            .mapped()
            .expect("read-back memory is mapped")
    }

    fn get_mut(&mut self, s: Slot) -> &mut Buffer {
        &mut self.bufs[s as usize]
    }

    /// Makes sure slot `s` holds at least `size` bytes (a larger buffer
    /// replaces a smaller one; its contents are not kept).
    fn ensure(&mut self, dev: &mut Device, s: Slot, size: u64) -> Result<(), VkError> {
        if self.get(s).size >= size {
            return Ok(());
        }
        let (name, usage, memory, _) = s.spec();
        *self.get_mut(s) = dev.buffer(name, size, usage, memory)?;
        Ok(())
    }
}

/// Per-driver state beside the device.
pub(crate) struct State {
    pub(crate) scenes: [Option<SceneBufs>; 2],
    /// Incremental-update mirrors of live scenes (`Gpu::upload_live`).
    pub(crate) live: [Option<crate::scene::live::Live>; 2],
    /// An update prepared during a cast (`Gpu::cast_on_device_while`),
    /// not yet copied (`Gpu::finish_update`).
    pub(crate) pending_update: Option<crate::scene::live::Prepared>,
    pub(crate) frame: FrameBuffers,
    /// What the next dispatch writes into the parameters first.
    params_bytes: Vec<u8>,
    /// A design's tree for the deviation query (`Gpu::upload_design`).
    pub(crate) design: Option<DesignBufs>,
    /// The size of the frame the pixel answers hold, and the scene it was
    /// cast from (f64, else f32; none for the test casters).
    last_frame: Option<LastFrame>,
}

impl State {
    fn new(dev: &mut Device) -> Result<Self, VkError> {
        Ok(Self {
            scenes: [None, None],
            live: [None, None],
            pending_update: None,
            frame: FrameBuffers::new(dev)?,
            params_bytes: Vec::new(),
            design: None,
            last_frame: None,
        })
    }
}

/// A design's tree on the device (`Gpu::upload_design`), and the query's
/// buffers of points and slots, kept for the next query (grown to fit).
pub(crate) struct DesignBufs {
    pub(crate) nodes: Buffer,
    pub(crate) corners: Buffer,
    pub(crate) planes: Buffer,
    /// Triangle slots.
    pub(crate) slots: u32,
    /// Points in, slots out, slots read back; room for `room` points.
    pub(crate) io: Option<(Buffer, Buffer, Buffer)>,
    pub(crate) room: u64,
}

/// What `Gpu::design_slots` found.
#[derive(Clone, Debug, Default)]
pub struct DesignQuery {
    /// Per point, the slot of the nearest triangle (see
    /// `Gpu::design_slots`).
    pub slots: Vec<u32>,
    /// The dispatch's time on the device (timestamps), ms.
    pub gpu_ms: Option<f64>,
}

/// Records the copy of the first `bytes` of `src` into `dst` (at least one
/// word) and a barrier that makes them visible to the host.
///
/// # Safety
/// `cmd` is in the recording state on device `d`; the buffers are live,
/// `src` readable by transfers (after a barrier the caller recorded).
unsafe fn copy_for_host(
    d: &ash::Device,
    cmd: vk::CommandBuffer,
    src: vk::Buffer,
    dst: vk::Buffer,
    bytes: u64,
) {
    let region = [vk::BufferCopy::default().size(bytes.max(4))];
    // SAFETY: the caller's live command buffer and buffers.
    unsafe {
        d.cmd_copy_buffer(cmd, src, dst, &region);
        memory_barrier(
            d,
            cmd,
            (
                vk::PipelineStageFlags::TRANSFER,
                vk::AccessFlags::TRANSFER_WRITE,
            ),
            (vk::PipelineStageFlags::HOST, vk::AccessFlags::HOST_READ),
        );
    }
}

/// [`copy_for_host`] of what compute shaders wrote, after the barrier
/// that orders their writes before the copy.
///
/// # Safety
/// As [`copy_for_host`].
unsafe fn copy_written_for_host(
    d: &ash::Device,
    cmd: vk::CommandBuffer,
    src: vk::Buffer,
    dst: vk::Buffer,
    bytes: u64,
) {
    // SAFETY: the caller's live command buffer and buffers.
    unsafe {
        memory_barrier(
            d,
            cmd,
            (
                vk::PipelineStageFlags::COMPUTE_SHADER,
                vk::AccessFlags::SHADER_WRITE,
            ),
            (
                vk::PipelineStageFlags::TRANSFER,
                vk::AccessFlags::TRANSFER_READ,
            ),
        );
        copy_for_host(d, cmd, src, dst, bytes);
    }
}

/// Copies bytes into records (the mapped bytes need not be aligned).
fn collect<T: Pod>(bytes: &[u8]) -> Vec<T> {
    let mut v = vec![T::zeroed(); bytes.len() / std::mem::size_of::<T>()];
    bytemuck::cast_slice_mut::<T, u8>(&mut v).copy_from_slice(bytes);
    v
}

fn bytes_of<T: Pod>(v: &[T]) -> &[u8] {
    bytemuck::cast_slice(v)
}

/// The words of a value (an f64 as its low then high word).
fn words_of<T: Pod>(x: T) -> Vec<u32> {
    bytemuck::cast_slice::<u8, u32>(bytemuck::bytes_of(&x)).to_vec()
}

/// The hit buffer of the pixel answers (structure looked up by triangle;
/// the test casters have none and answer 0). Rows in parallel: this is
/// most of the host's share of a frame (a direction and a depth per hit).
fn to_hit_buffer(camera: &Camera, px: &[PixelOut], structures: &[u32]) -> HitBuffer {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let frame = camera.frame();
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(h.max(1));
    let rows_per = h.div_ceil(threads.max(1)).max(1);
    let parts: Vec<HitBuffer> = std::thread::scope(|sc| {
        let handles: Vec<_> = (0..h)
            .step_by(rows_per)
            .map(|j0| {
                let j1 = (j0 + rows_per).min(h);
                sc.spawn(move || {
                    let mut part = HitBuffer::new(camera.width, (j1 - j0) as u32);
                    for j in j0..j1 {
                        for i in 0..w {
                            let p = px[j * w + i];
                            if p.tri == u32::MAX {
                                continue;
                            }
                            let d = frame.ray_dir(camera.width, camera.height, i as u32, j as u32);
                            let hit = Hit {
                                t: p.t as f64,
                                triangle: p.tri,
                                structure: structures.get(p.tri as usize).copied().unwrap_or(0),
                                u: p.u as f64,
                                v: p.v as f64,
                            };
                            part.set((j - j0) * w + i, Some(hit), frame.cos_f(d), camera);
                        }
                    }
                    part
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("hit buffer thread"))
            .collect()
    });
    let mut hits = HitBuffer::new(camera.width, camera.height);
    let mut at = 0;
    for part in parts {
        let n = part.len();
        hits.t[at..at + n].copy_from_slice(&part.t);
        hits.z[at..at + n].copy_from_slice(&part.z);
        hits.depth[at..at + n].copy_from_slice(&part.depth);
        hits.u[at..at + n].copy_from_slice(&part.u);
        hits.v[at..at + n].copy_from_slice(&part.v);
        hits.triangle[at..at + n].copy_from_slice(&part.triangle);
        hits.structure[at..at + n].copy_from_slice(&part.structure);
        at += n;
    }
    hits
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::abi::Adaptive;
    use crate::registry::registry;

    /// What a driver and its presenter made is freed whichever goes
    /// first, even with an update's copies still deferred (buffers dropped
    /// then wait for a submission that never comes): the validation layer,
    /// which names every object a destroyed device still has, names none.
    /// A buffer leaked on purpose is named, so the check sees leaks.
    #[test]
    fn a_driver_dropped_before_its_presenter_with_copies_deferred_leaks_nothing() {
        let scene = grid::generate::generate("menger:2").unwrap();
        let shape = grid::GridBuilder::new(&scene).shape().unwrap();
        for leak in [false, true] {
            let mut cg = classify::ClassifiedGrid::new(&scene, shape);
            let settings = Settings {
                validation: true,
                ..Settings::default()
            };
            let mut g = Gpu::new(&settings).unwrap();
            let sink = g.dev.vulkan().messages.clone();
            g.upload_live::<f32>(&scene, &cg).unwrap();
            let p = crate::Presenter::headless(&mut g, 32, 24).unwrap();
            let changes = cg.add_volumes(&scene, 1..4, 1);
            let u = g.update_live::<f32>(&scene, &cg, &changes.cells).unwrap();
            assert!(u.bytes > 0 && !u.rebuilt);
            if leak {
                // SAFETY: a plain creation on a live device, never used.
                let b = unsafe {
                    g.dev.device().create_buffer(
                        &vk::BufferCreateInfo::default()
                            .size(64)
                            .usage(vk::BufferUsageFlags::STORAGE_BUFFER),
                        None,
                    )
                };
                b.unwrap();
            }
            drop(g);
            drop(p);
            let m = crate::vk::buffer::lock(&sink).clone();
            let named = m
                .iter()
                .filter(|m| m.contains("not been destroyed"))
                .count();
            if leak {
                assert!(named > 0, "the leaked buffer is not named: {m:?}");
            } else {
                assert!(m.is_empty(), "{}", m.join("\n"));
            }
        }
    }

    /// The joined twin of the adaptive recast's f32 pass (`single-r64-joined`)
    /// was not taken for an adaptive build, so its pass read no f64
    /// parameters and missed every ray (576 of 2 173 pixels of `menger:2`
    /// in parts, tests/on_device.rs).
    #[test]
    fn joined_twins_of_adaptive_builds_take_the_f64_parameters() {
        let single = Variant::of(Program::Single);
        for v in [Adaptive::Recast, Adaptive::Inline].map(|a| single.adaptive(a)) {
            for v in [v, v.big()] {
                assert!(v.is_adaptive(), "{}", v.name());
                assert!(v.joined().is_adaptive(), "{}", v.name());
            }
        }
        for v in [single, single.big(), single.joined(), single.big().joined()] {
            assert!(!v.is_adaptive(), "{}", v.name());
        }
    }

    /// Every joined twin a caster takes is compiled, in both precisions,
    /// with its Möller–Trumbore twin; the registry's variants and their
    /// large-buffer and list variants too.
    #[test]
    fn every_variant_a_caster_takes_is_built() {
        let single = Variant::of(Program::Single);
        for v in [single, single.adaptive(Adaptive::Recast)] {
            for v in [v, v.big()].map(Variant::joined) {
                for mt in [false, true] {
                    for p in [Precision::F32, Precision::F64] {
                        let v = v.mt(mt);
                        assert!(crate::shaders::compiled(&v, p).is_some(), "{}", v.name());
                    }
                }
            }
        }
        for c in registry() {
            let mut vs = vec![c.variant, c.list_variant()];
            vs.extend(c.big);
            for v in vs {
                assert!(v.exists(), "{}: {}", c.name, v.name());
            }
        }
    }

    /// The part table: the count and the offsets the shader reads first,
    /// the tree's nodes, the boxes and the addresses at those offsets.
    #[test]
    fn the_part_table_puts_each_field_where_its_header_says() {
        let boxes = [
            ([0, 0, 0], [2, 4, 4]),
            ([2, 0, 0], [4, 2, 4]),
            ([2, 2, 0], [4, 4, 4]),
        ];
        let leaf = |p| Box::new(SplitTree::Leaf(p));
        let tree = SplitTree::Node {
            axis: 0,
            at: 2,
            lo: leaf(0),
            hi: Box::new(SplitTree::Node {
                axis: 1,
                at: 2,
                lo: leaf(1),
                hi: leaf(2),
            }),
        };
        let addresses = [
            [0x1_0000_0010, 2, 3, 4, 5],
            [6, 7, 8, 9, 0xA_0000_000B],
            [0; 5],
        ];
        let t = joined_table(&tree, &boxes, &addresses);
        assert_eq!(t.len() as u64, TABLE_WORDS);
        assert_eq!(&t[..3], &[3, 3 + 4 * JOINED_MAX, 3 + 10 * JOINED_MAX]);
        // The root, then its upper side's node.
        assert_eq!(&t[3..7], &[0, 2, TABLE_LEAF, 1]);
        assert_eq!(&t[7..11], &[1, 2, TABLE_LEAF | 1, TABLE_LEAF | 2]);
        let b = t[1] as usize + 6;
        assert_eq!(&t[b..b + 6], &[2, 0, 0, 4, 2, 4]);
        let a = t[2] as usize;
        assert_eq!(&t[a..a + 2], &[0x10, 0x1]);
        // A single part: a root with it on both sides.
        let one = joined_table(&SplitTree::Leaf(0), &boxes[..1], &addresses[..1]);
        assert_eq!(&one[3..7], &[0, 0, TABLE_LEAF, TABLE_LEAF]);
        assert_eq!(&t[a + 18..a + 20], &[0xB, 0xA]);
    }
}
