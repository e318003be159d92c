//! The `vk-*` casters: the registry, the scene upload, the frame (one
//! dispatch, timestamps around it, the read-back), the list passes that
//! recast chosen pixels (overflowing per-ray buffers with the large-buffer
//! variant; the adaptive precision's uncertain rays in f64), and the
//! layout self-test.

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
use crate::gpu::{memory_barrier, Buffer, PipelineKey};
use crate::plan::{FrameInput, FramePlan, SceneSummary};
use crate::registry::{find, CasterInfo};
use crate::{Gpu, VkError};
use ash::vk;
use bytemuck::Pod;
use gpu_allocator::MemoryLocation;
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
fn split(mode: PrecisionMode) -> (bool, bool) {
    (mode == PrecisionMode::F64, mode == PrecisionMode::Adaptive)
}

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
    scene: Option<bool>,
}

/// Per-driver buffers.
#[derive(Default)]
pub(crate) struct State {
    pub(crate) scenes: [Option<SceneBufs>; 2],
    /// Incremental-update mirrors of live scenes (`Gpu::upload_live`).
    pub(crate) live: [Option<crate::live::Live>; 2],
    /// An update prepared during a cast (`Gpu::cast_on_device_while`),
    /// not yet copied (`Gpu::finish_update`).
    pub(crate) pending_update: Option<crate::live::Prepared>,
    dummy: Option<Buffer>,
    /// The pixel answers of the last cast (the presenter shades them).
    pub(crate) out: Option<Buffer>,
    readback: Option<Buffer>,
    params: Option<Buffer>,
    /// What the next dispatch writes into `params` first.
    params_bytes: Vec<u8>,
    list: Option<Buffer>,
    /// The instrumented build's counters (`Gpu::cast_stats`).
    stats: Option<Buffer>,
    /// The size of the frame the pixel answers hold, and the scene it was
    /// cast from (f64, else f32; none for the test casters).
    last_frame: Option<LastFrame>,
    /// The lists of a frame kept on the device (`Gpu::cast_on_device`,
    /// `collect.comp`).
    collect: Option<Buffer>,
    /// The staging buffer kept between copies (`Gpu::copy_into`).
    pub(crate) staging: Option<Buffer>,
    /// Copies recorded at the start of the next submission
    /// (`Gpu::copy_deferred`), from this staging buffer.
    pub(crate) deferred: Option<crate::gpu::Deferred>,
}

impl State {
    pub(crate) fn into_buffers(self) -> Vec<Buffer> {
        let mut v = Vec::new();
        for s in self.scenes.into_iter().flatten() {
            v.extend(s.parts.into_iter().flatten());
        }
        v.extend(
            [
                self.dummy,
                self.out,
                self.readback,
                self.params,
                self.list,
                self.stats,
                self.collect,
                self.staging,
                self.deferred.map(|d| d.staging),
            ]
            .into_iter()
            .flatten(),
        );
        v
    }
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

fn slot(f64: bool) -> usize {
    usize::from(f64)
}

fn bytes_of<T: Pod>(v: &[T]) -> &[u8] {
    bytemuck::cast_slice(v)
}

/// The words of a value (an f64 as its low then high word).
fn words_of<T: Pod>(x: T) -> Vec<u32> {
    bytemuck::cast_slice::<u8, u32>(bytemuck::bytes_of(&x)).to_vec()
}

impl Gpu {
    /// Uploads a flattened grid in its precision (replacing an earlier one
    /// in that precision) through staging buffers.
    pub fn upload_scene<S: Real + Pod>(&mut self, flat: &FlatGrid<S>) -> Result<(), VkError>
    where
        GridMeta<S>: Pod,
        TriRecord<S>: Pod,
    {
        self.check()?;
        let f64 = std::mem::size_of::<S>() == 8;
        self.need_f64(f64)?;
        // Out-of-core: parts that fit the budget and the device's binding
        // limit (one part, the whole grid, when it fits).
        let budget = Budget {
            part_bytes: self.settings.memory_budget.unwrap_or(u64::MAX),
            binding_bytes: self.binding_limit(),
        };
        let (parts, tree) = flat
            .split(&budget)
            .map_err(|e| VkError::Memory(e.to_string()))?;
        let flats: Vec<&FlatGrid<S>> = parts.iter().map(|p| &p.flat).collect();
        let boxes: Vec<CellBox> = parts.iter().map(|p| (p.lo, p.hi)).collect();
        self.install(flat, &flats, boxes, tree)
    }

    /// Uploads `parts` (with their BSP) as the scene of `whole`'s
    /// precision, replacing the earlier one.
    fn install<S: Real + Pod>(
        &mut self,
        whole: &FlatGrid<S>,
        parts: &[&FlatGrid<S>],
        boxes: Vec<CellBox>,
        tree: SplitTree,
    ) -> Result<(), VkError>
    where
        GridMeta<S>: Pod,
        TriRecord<S>: Pod,
    {
        let mut uploaded: Vec<[Buffer; SCENE_BUFFERS]> = Vec::new();
        for f in parts {
            let bufs: [(&'static str, &[u8]); SCENE_BUFFERS] = [
                ("meta", bytemuck::bytes_of(&f.meta)),
                ("cells", bytes_of::<CellRecord>(&f.cells)),
                ("ref_tris", bytes_of(&f.ref_tris)),
                ("ref_points", bytes_of(&f.ref_points)),
                ("triangles", bytes_of(&f.triangles)),
                ("occupancy", bytes_of(&f.occupancy.bits)),
            ];
            let mut done: Vec<Buffer> = Vec::new();
            for (what, b) in &bufs {
                match self.upload(what, b) {
                    Ok(buf) => done.push(buf),
                    Err(e) => {
                        for b in done.into_iter().chain(uploaded.into_iter().flatten()) {
                            self.free(b);
                        }
                        return Err(e);
                    }
                }
            }
            match done.try_into() {
                Ok(b) => uploaded.push(b),
                Err(_) => unreachable!("one buffer each"),
            }
        }
        self.install_buffers(whole, uploaded, boxes, tree);
        Ok(())
    }

    /// Uploads the parts `ids` of a split scene (sort-last: this driver's
    /// share), walked in the global front-to-back order of `tree`.
    pub(crate) fn upload_parts<S: Real + Pod>(
        &mut self,
        whole: &FlatGrid<S>,
        parts: &[grid::split::Part<S>],
        ids: &[usize],
        tree: &SplitTree,
    ) -> Result<(), VkError>
    where
        GridMeta<S>: Pod,
        TriRecord<S>: Pod,
    {
        self.check()?;
        self.need_f64(std::mem::size_of::<S>() == 8)?;
        let local = tree
            .restrict(ids)
            .ok_or_else(|| VkError::Setting("a driver without parts".into()))?;
        let flats: Vec<&FlatGrid<S>> = ids.iter().map(|&i| &parts[i].flat).collect();
        let boxes: Vec<CellBox> = ids.iter().map(|&i| (parts[i].lo, parts[i].hi)).collect();
        self.install(whole, &flats, boxes, local)?;
        if let Some(s) = self.state.scenes[slot(std::mem::size_of::<S>() == 8)].as_mut() {
            s.global_ids = ids.iter().map(|&i| i as u32).collect();
            s.share = true;
        }
        Ok(())
    }

    /// Installs uploaded part buffers as the scene of `whole`'s precision.
    pub(crate) fn install_buffers<S: Real>(
        &mut self,
        whole: &FlatGrid<S>,
        parts: Vec<[Buffer; SCENE_BUFFERS]>,
        boxes: Vec<CellBox>,
        tree: SplitTree,
    ) {
        let f64 = std::mem::size_of::<S>() == 8;
        if let Some(old) = self.state.scenes[slot(f64)].take() {
            for b in old.parts.into_iter().flatten() {
                self.free(b);
            }
        }
        self.state.live[slot(f64)] = None;
        // A prepared update of the scene replaced is void.
        if self
            .state
            .pending_update
            .as_ref()
            .is_some_and(|p| p.f64 == f64)
        {
            self.state.pending_update = None;
        }
        let bytes = parts.iter().flatten().map(|b| b.size).sum();
        let m = &whole.meta;
        let f32_resolves = m.f32_resolves();
        let global_ids = (0..parts.len() as u32).collect();
        let addresses = if self.joined {
            parts
                .iter()
                .map(|p| TABLE_BUFFERS.map(|k| self.address(&p[k])))
                .collect()
        } else {
            Vec::new()
        };
        self.state.scenes[slot(f64)] = Some(SceneBufs {
            parts,
            boxes,
            global_ids,
            share: false,
            addresses,
            tree,
            origin: m.origin.map(|x| x.to_f64()),
            inv_cell: m.inv_cell_size.map(|x| x.to_f64()),
            structures: whole.triangles.iter().map(|t| t.structure).collect(),
            bytes,
            f32_resolves,
            shape: [
                m.dims[0],
                m.dims[1],
                m.dims[2],
                m.n_cells,
                m.n_refs,
                m.n_triangles,
                m.n_structures,
            ],
        });
    }

    /// How many out-of-core parts the scene in `precision` was split into
    /// (0: none uploaded).
    pub fn scene_parts(&self, precision: Precision) -> usize {
        self.state.scenes[slot(precision == Precision::F64)]
            .as_ref()
            .map_or(0, |s| s.parts.len())
    }

    /// Bytes of the scene uploaded in `precision` (0: none).
    pub fn scene_bytes(&self, precision: Precision) -> u64 {
        self.state.scenes[slot(precision == Precision::F64)]
            .as_ref()
            .map_or(0, |s| s.bytes)
    }

    /// Makes sure `which` holds at least `size` bytes.
    fn ensure(
        &mut self,
        which: fn(&mut crate::caster::State) -> &mut Option<Buffer>,
        name: &str,
        size: u64,
        usage: vk::BufferUsageFlags,
        location: MemoryLocation,
    ) -> Result<(), VkError> {
        let have = which(&mut self.state).as_ref().map_or(0, |b| b.size);
        if have >= size && have > 0 {
            return Ok(());
        }
        if let Some(old) = which(&mut self.state).take() {
            self.free(old);
        }
        let b = self.buffer(name, size, usage, location)?;
        *which(&mut self.state) = Some(b);
        Ok(())
    }

    fn frame_buffers(&mut self, pixels: u64, list: u64) -> Result<(), VkError> {
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let out_bytes = pixels * std::mem::size_of::<PixelOut>() as u64;
        self.ensure(
            |s| &mut s.out,
            "pixels",
            out_bytes,
            // TRANSFER_DST: Gpu::upload_pixels.
            storage | vk::BufferUsageFlags::TRANSFER_SRC | vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuOnly,
        )?;
        self.ensure(
            |s| &mut s.readback,
            "read-back",
            out_bytes,
            vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuToCpu,
        )?;
        self.ensure(
            |s| &mut s.params,
            "params",
            TABLE_AT + TABLE_WORDS * 4,
            storage | vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuOnly,
        )?;
        self.ensure(
            |s| &mut s.list,
            "list",
            list * 4,
            storage | vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuOnly,
        )?;
        self.ensure(
            |s| &mut s.dummy,
            "dummy",
            256,
            storage,
            MemoryLocation::GpuOnly,
        )
    }

    /// One dispatch of `pipeline` over `groups` work groups with the scene
    /// of `f64` (or dummies), timestamps around it, then `tail`: the copy of
    /// the first bytes of the output into the read-back buffer, or the list
    /// collection. The list binding is the host's list buffer, or (`list_at`)
    /// the collection buffer from that byte offset.
    #[allow(clippy::too_many_arguments)]
    fn dispatch(
        &mut self,
        pipeline: vk::Pipeline,
        f64: bool,
        part: usize,
        groups: [u32; 2],
        tail: Tail,
        list_at: Option<u64>,
        repeat: u32,
    ) -> Result<(), VkError> {
        self.dispatch_then(
            pipeline,
            f64,
            part,
            groups,
            tail,
            list_at,
            repeat,
            &mut || {},
        )
    }

    /// [`Self::dispatch`] running `between` on the host while the device
    /// works ([`Gpu::submit_then`]).
    #[allow(clippy::too_many_arguments)]
    fn dispatch_then(
        &mut self,
        pipeline: vk::Pipeline,
        f64: bool,
        part: usize,
        groups: [u32; 2],
        tail: Tail,
        list_at: Option<u64>,
        repeat: u32,
        between: &mut dyn FnMut(),
    ) -> Result<(), VkError> {
        let st = &self.state;
        let collect = st.collect.as_ref().map(|b| b.raw);
        let list = match list_at {
            Some(at) => (collect.expect("collection buffer"), at),
            None => (st.list.as_ref().expect("list").raw, 0),
        };
        let eight = match tail {
            Tail::Collect { .. } => Some(collect.expect("collection buffer")),
            Tail::ReadBack(_) => st.stats.as_ref().map(|b| b.raw),
        };
        let raw = self.bindings(f64, part, list, eight);
        // The last parameters set (a dispatch without new ones repeats
        // them).
        let params_bytes = self.state.params_bytes.clone();
        let st = &self.state;
        let params_raw = st.params.as_ref().expect("params").raw;
        let out = st.out.as_ref().expect("out");
        let readback = st.readback.as_ref().expect("read-back").raw;
        let out_raw = out.raw;
        // SAFETY: the set is not in use (every submission is waited for).
        unsafe { crate::gpu::write_storage_set(self.device(), self.set, &raw) };
        let (layout, set, queries) = (self.pipeline_layout, self.set, self.queries);
        let stamps = repeat + 1 + u32::from(matches!(tail, Tail::Collect { .. }));
        self.submit_then(
            |d, cmd| {
                // SAFETY: recording into the begun command buffer with live
                // objects of this device.
                unsafe {
                    if !params_bytes.is_empty() {
                        // At most 65 536 bytes, a multiple of 4: Params is
                        // 128 or 192.
                        d.cmd_update_buffer(cmd, params_raw, 0, &params_bytes);
                        memory_barrier(
                            d,
                            cmd,
                            (
                                vk::PipelineStageFlags::TRANSFER,
                                vk::AccessFlags::TRANSFER_WRITE,
                            ),
                            (
                                vk::PipelineStageFlags::COMPUTE_SHADER,
                                vk::AccessFlags::SHADER_READ,
                            ),
                        );
                    }
                    if let Some(q) = queries {
                        d.cmd_reset_query_pool(cmd, q, 0, stamps);
                    }
                    if let (Tail::Collect { pixels, cap, .. }, Some(c)) = (tail, collect) {
                        // The counters start at zero; the pixel count, the
                        // lists' capacity and the frame mode for the shader.
                        let words: [u32; 6] = [0, 0, pixels, cap, 0, COLLECT_MODE_FRAME];
                        d.cmd_update_buffer(cmd, c, 0, bytemuck::bytes_of(&words));
                        memory_barrier(
                            d,
                            cmd,
                            (
                                vk::PipelineStageFlags::TRANSFER,
                                vk::AccessFlags::TRANSFER_WRITE,
                            ),
                            (
                                vk::PipelineStageFlags::COMPUTE_SHADER,
                                vk::AccessFlags::SHADER_READ | vk::AccessFlags::SHADER_WRITE,
                            ),
                        );
                    }
                    if let Some(q) = queries {
                        d.cmd_write_timestamp(cmd, vk::PipelineStageFlags::TOP_OF_PIPE, q, 0);
                    }
                    d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, pipeline);
                    d.cmd_bind_descriptor_sets(
                        cmd,
                        vk::PipelineBindPoint::COMPUTE,
                        layout,
                        0,
                        &[set],
                        &[],
                    );
                    for i in 0..repeat {
                        if i > 0 {
                            // Each repetition after the previous one (they
                            // write the same pixels): timed one by one.
                            memory_barrier(
                                d,
                                cmd,
                                (
                                    vk::PipelineStageFlags::COMPUTE_SHADER,
                                    vk::AccessFlags::SHADER_WRITE,
                                ),
                                (
                                    vk::PipelineStageFlags::COMPUTE_SHADER,
                                    vk::AccessFlags::SHADER_WRITE,
                                ),
                            );
                        }
                        d.cmd_dispatch(cmd, groups[0].max(1), groups[1].max(1), 1);
                        if let Some(q) = queries {
                            d.cmd_write_timestamp(
                                cmd,
                                vk::PipelineStageFlags::BOTTOM_OF_PIPE,
                                q,
                                i + 1,
                            );
                        }
                    }
                    let (src, bytes) = match tail {
                        Tail::ReadBack(bytes) => (out_raw, bytes),
                        Tail::Collect {
                            pipeline: cp,
                            pixels,
                            ..
                        } => {
                            // The answers, to the collection.
                            memory_barrier(
                                d,
                                cmd,
                                (
                                    vk::PipelineStageFlags::COMPUTE_SHADER,
                                    vk::AccessFlags::SHADER_WRITE,
                                ),
                                (
                                    vk::PipelineStageFlags::COMPUTE_SHADER,
                                    vk::AccessFlags::SHADER_READ,
                                ),
                            );
                            d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, cp);
                            let [gx, gy] = collect_groups(pixels);
                            d.cmd_dispatch(cmd, gx, gy, 1);
                            if let Some(q) = queries {
                                d.cmd_write_timestamp(
                                    cmd,
                                    vk::PipelineStageFlags::BOTTOM_OF_PIPE,
                                    q,
                                    repeat + 1,
                                );
                            }
                            (collect.expect("collection buffer"), COLLECT_READ)
                        }
                    };
                    // To the copy, and to the host (the instrumented build's
                    // counters are read where the shader wrote them).
                    memory_barrier(
                        d,
                        cmd,
                        (
                            vk::PipelineStageFlags::COMPUTE_SHADER,
                            vk::AccessFlags::SHADER_WRITE,
                        ),
                        (
                            vk::PipelineStageFlags::TRANSFER | vk::PipelineStageFlags::HOST,
                            vk::AccessFlags::TRANSFER_READ | vk::AccessFlags::HOST_READ,
                        ),
                    );
                    copy_for_host(d, cmd, src, readback, bytes);
                }
            },
            between,
        )
    }

    /// The descriptors of a pass over part `part` of the scene in `f64`'s
    /// precision: its scene buffers (and the f64 scene's first part beside
    /// an f32 pass, for the adaptive build), the parameters, the pixels,
    /// `list` (buffer, offset) at the list binding and `eight` (the
    /// collection or the instrumented build's counters) at binding 8;
    /// the dummy buffer elsewhere.
    fn bindings(
        &self,
        f64: bool,
        part: usize,
        list: (vk::Buffer, u64),
        eight: Option<vk::Buffer>,
    ) -> [(vk::Buffer, u64, u64); BINDINGS as usize] {
        let st = &self.state;
        let dummy = st.dummy.as_ref().expect("frame buffers").raw;
        let mut raw = [(dummy, 0, vk::WHOLE_SIZE); BINDINGS as usize];
        if let Some(s) = &st.scenes[slot(f64)] {
            // The joined walk reads the metadata (every part's) at binding 0.
            let part = if part == JOINED { 0 } else { part };
            for (k, b) in s.parts[part].iter().enumerate() {
                raw[SCENE_BINDINGS[k] as usize] = (b.raw, 0, vk::WHOLE_SIZE);
            }
        }
        // The f64 scene beside an f32 pass, for the adaptive build (its
        // first part: the build runs where the scene is one part).
        if let (false, Some(s)) = (f64, &st.scenes[1]) {
            for (k, binding) in F64_SCENE_BINDINGS {
                raw[binding as usize] = (s.parts[0][k].raw, 0, vk::WHOLE_SIZE);
            }
        }
        let params = st.params.as_ref().expect("params").raw;
        raw[5] = (params, 0, vk::WHOLE_SIZE);
        raw[PARAMS64_BINDING as usize] = (params, PARAMS64_AT, vk::WHOLE_SIZE);
        raw[6] = (st.out.as_ref().expect("out").raw, 0, vk::WHOLE_SIZE);
        raw[7] = (list.0, list.1, vk::WHOLE_SIZE);
        raw[TABLE_BINDING as usize] = (params, TABLE_AT, vk::WHOLE_SIZE);
        if let Some(b) = eight {
            raw[8] = (b, 0, vk::WHOLE_SIZE);
        }
        raw
    }

    /// The plan of a frame of `info` (`f64`, or `adaptive`; `subset`:
    /// some pixels only) over the scenes uploaded now ([`crate::plan`]).
    fn plan(&self, info: &CasterInfo, f64: bool, adaptive: bool, subset: bool) -> FramePlan {
        let summary = |p: bool| {
            self.state.scenes[slot(p)].as_ref().map(|s| SceneSummary {
                parts: s.parts.len(),
                share: s.share,
                live: self.state.live[slot(p)].is_some(),
                shape: s.shape,
                f32_resolves: s.f32_resolves,
            })
        };
        crate::plan::frame(&FrameInput {
            caster: *info,
            f64,
            adaptive,
            subset,
            scenes: [summary(false), summary(true)],
            device_joins: self.joined,
            settings_joined: self.settings.joined,
            adaptive_mode: self.settings.adaptive,
        })
    }

    /// [`Self::write_params`] in `f64`'s precision.
    fn write_params_of(&mut self, f64: bool, camera: &Camera, listing: Listing, part: usize) {
        if f64 {
            self.write_params::<f64>(camera, listing, part);
        } else {
            self.write_params::<f32>(camera, listing, part);
        }
    }

    fn write_params<S: Real>(&mut self, camera: &Camera, listing: Listing, part: usize)
    where
        Params<S>: Pod,
    {
        let mut p = Params::<S>::new(camera, self.settings.workgroup);
        if let Some(s) = &self.state.scenes[slot(std::mem::size_of::<S>() == 8)] {
            (p.part_lo, p.part_hi) = if part == JOINED {
                ([0; 3], [s.shape[0], s.shape[1], s.shape[2]])
            } else {
                s.boxes[part]
            };
            if s.parts.len() > 1 {
                p.flags |= PARAM_PARTS;
            }
        }
        if self.info().kind == crate::DeviceKind::Cpu {
            // llvmpipe's loop limit (65 535 iterations per invocation, all
            // loops together) leaves room for about this many footprint
            // cells besides the rays' own work.
            p.loop_budget = LLVMPIPE_PACKET_CELLS;
        }
        if let Some(base) = listing.counted {
            p.flags |= PARAM_LIST | PARAM_COUNTED;
            p.list_base = base;
        } else if listing.count > 0 {
            p.flags |= PARAM_LIST;
            p.list_count = listing.count;
            p.list_spread = self.list_spread(listing.count);
            if let Some(at) = listing.restart_offset {
                p.flags |= PARAM_RESTART;
                p.restart_offset = at;
            }
        }
        self.set_params(bytemuck::bytes_of(&p));
    }

    /// The host's list for the next pass, into the device-local list
    /// buffer: copied first in the pass's submission (from the kept
    /// staging buffer), so the listed rays read it from device memory.
    fn write_list(&mut self, bytes: &[u8]) -> Result<(), VkError> {
        let raw = self.state.list.as_ref().expect("list").raw;
        self.copy_deferred(bytes, &[(raw, 0, 0, bytes.len() as u64)])
    }

    /// The parameters of the next dispatch: `dispatch` writes them into the
    /// device-local parameter buffer at the start of its command buffer
    /// (`vkCmdUpdateBuffer`), so every invocation reads them from device
    /// memory, never over the bus from a host-visible heap.
    fn set_params(&mut self, bytes: &[u8]) {
        self.state.params_bytes.clear();
        self.state.params_bytes.extend_from_slice(bytes);
    }

    /// Variant `variant` of `info` with the triangle test the settings
    /// choose for it, in f64 or f32.
    fn with_test(&self, info: &CasterInfo, variant: Variant, f64: bool) -> Variant {
        variant.mt(info.counting
            && self
                .settings
                .triangle_test
                .moller_trumbore_in(&variant, f64))
    }

    /// Casts `variant` over the whole image (`list` empty) or the listed
    /// pixels; returns the GPU milliseconds. The output stays on the
    /// device and in the read-back buffer.
    fn pass(
        &mut self,
        info: &CasterInfo,
        variant: Variant,
        f64: bool,
        part: usize,
        camera: &Camera,
        list: &[u32],
        restart: bool,
    ) -> Result<f64, VkError> {
        let (pipeline, groups) =
            self.prepare_pass(info, variant, f64, part, camera, list, restart)?;
        let pixels = camera.width as u64 * camera.height as u64;
        let t = Instant::now();
        self.dispatch(
            pipeline,
            f64,
            part,
            groups,
            Tail::ReadBack(pixels * std::mem::size_of::<PixelOut>() as u64),
            None,
            1,
        )?;
        Ok(self
            .timestamps_ms()
            .unwrap_or_else(|| t.elapsed().as_secs_f64() * 1e3))
    }

    /// The pipeline, written parameters and work groups of a pass of
    /// `variant` over the whole image (`list` empty) or the listed pixels
    /// (with `restart`, their start parameters follow them).
    fn prepare_pass(
        &mut self,
        info: &CasterInfo,
        variant: Variant,
        f64: bool,
        part: usize,
        camera: &Camera,
        list: &[u32],
        restart: bool,
    ) -> Result<(vk::Pipeline, [u32; 2]), VkError> {
        if !list.is_empty() {
            self.write_list(bytes_of(list))?;
        }
        let count = if restart { list.len() / 2 } else { list.len() } as u32;
        let listing = Listing {
            count,
            restart_offset: restart.then_some(count),
            counted: None,
        };
        self.prepare_listed(info, variant, f64, part, camera, listing)
    }

    /// Invocations per listed ray for a list pass of `count` rays
    /// ([`Settings::list_spread`](crate::Settings::list_spread)).
    fn list_spread(&self, count: u32) -> u32 {
        if count <= SPREAD_MAX_RAYS {
            self.settings.list_spread.clamp(1, 32)
        } else {
            1
        }
    }

    /// The pipeline, written parameters and work groups of a pass of
    /// `variant` over the whole image (`listing.count` 0) or the pixels of
    /// the bound list.
    fn prepare_listed(
        &mut self,
        info: &CasterInfo,
        variant: Variant,
        f64: bool,
        part: usize,
        camera: &Camera,
        listing: Listing,
    ) -> Result<(vk::Pipeline, [u32; 2]), VkError> {
        let wg = self.settings.workgroup;
        let key = PipelineKey {
            variant: self.with_test(info, variant, f64),
            f64,
            workgroup: wg,
        };
        let pipeline = self.pipeline(key)?;
        if f64 {
            self.write_params::<f64>(camera, listing, part);
        } else {
            self.write_params::<f32>(camera, listing, part);
            if variant.is_adaptive() {
                // The f64 instance's parameters follow at PARAMS64_AT.
                let mut p = Params::<f64>::new(camera, wg);
                if let Some(s) = &self.state.scenes[1] {
                    (p.part_lo, p.part_hi) = s.boxes[0];
                }
                let mut bytes = std::mem::take(&mut self.state.params_bytes);
                bytes.resize(PARAMS64_AT as usize, 0);
                bytes.extend_from_slice(bytemuck::bytes_of(&p));
                self.set_params(&bytes);
            }
        }
        if part == JOINED {
            // The part table follows at TABLE_AT.
            let s = self.state.scenes[slot(f64)]
                .as_ref()
                .expect("a scene in parts");
            let table = joined_table(&s.tree, &s.boxes, &s.addresses);
            let mut bytes = std::mem::take(&mut self.state.params_bytes);
            bytes.resize(TABLE_AT as usize, 0);
            bytes.extend_from_slice(bytes_of(&table));
            self.set_params(&bytes);
        }
        let groups = if listing.count == 0 {
            [camera.width.div_ceil(wg[0]), camera.height.div_ceil(wg[1])]
        } else {
            // Two-dimensional past 65 535 groups (the least
            // maxComputeWorkGroupCount[0] Vulkan allows, lavapipe's); the
            // shader numbers groups row by row.
            let slots = listing.count * self.list_spread(listing.count);
            list_groups(slots.div_ceil(wg[0] * wg[1]))
        };
        Ok((pipeline, groups))
    }

    /// Casts the listed pixels (all when `list` is `None`) through the
    /// scene's out-of-core parts front to back for the camera's eye: each
    /// part gets the pixels no nearer part hit, and the pixels that
    /// overflow a part's per-ray buffers are recast there with the large
    /// ones. One part (the grid fits) is one pass.
    fn run_parts(
        &mut self,
        info: &CasterInfo,
        f64: bool,
        camera: &Camera,
        list: Option<Vec<u32>>,
        restart: Option<&[f32]>,
        main: bool,
        acc: &mut Acc,
    ) -> Result<Vec<PixelOut>, VkError> {
        let n = camera.width as usize * camera.height as usize;
        let order = match (&self.state.scenes[slot(f64)], info.needs_scene) {
            // The joined walk: every part in one pass.
            _ if info.variant.joined => vec![JOINED],
            (Some(s), true) => eye_order(&s.tree, s.origin, s.inv_cell, camera.order_point()),
            _ => vec![0],
        };
        let list_variant = info.list_variant();
        // A listed pass's buffer: the pixels, then (restart) their start
        // parameters as f32 bits.
        let listing = |l: &[u32]| -> Vec<u32> {
            let mut v = l.to_vec();
            if let Some(r) = restart {
                v.extend(l.iter().map(|&i| r[i as usize].to_bits()));
            }
            v
        };
        let first_is_frame = list.is_none();
        let global: Vec<u32> = self.state.scenes[slot(f64)]
            .as_ref()
            .map_or_else(|| vec![0], |s| s.global_ids.clone());
        if acc.hit_part.len() != n {
            acc.hit_part = vec![u32::MAX; n];
        }
        match &list {
            Some(l) => l.iter().for_each(|&i| acc.hit_part[i as usize] = u32::MAX),
            None => acc.hit_part.iter_mut().for_each(|h| *h = u32::MAX),
        }
        let mut pending = list;
        let mut px: Vec<PixelOut> = Vec::new();
        // Uncertainty and the first uncertain cell accumulate over the
        // parts a ray passes (each pass writes only its own).
        let mut unc = vec![0u32; n];
        let mut first_unc = vec![0f32; n];
        for (k, &part) in order.iter().enumerate() {
            if pending.as_ref().is_some_and(|l| l.is_empty()) {
                break;
            }
            let set: Vec<u32> = pending.take().unwrap_or_else(|| (0..n as u32).collect());
            let (variant, buf) = if k == 0 && first_is_frame {
                (info.variant, Vec::new())
            } else {
                (list_variant, listing(&set))
            };
            let ms = self.pass(info, variant, f64, part, camera, &buf, restart.is_some())?;
            if k == 0 && main {
                acc.cast_ms += ms;
            } else {
                acc.recast_ms += ms;
            }
            px = self.read_pixels(n);
            let over: Vec<u32> = set
                .iter()
                .copied()
                .filter(|&i| px[i as usize].flags & PIXEL_OVERFLOW != 0)
                .collect();
            if !over.is_empty() {
                match info.big {
                    Some(big) => {
                        acc.overflow_recast += over.len();
                        let buf = listing(&over);
                        acc.recast_ms +=
                            self.pass(info, big, f64, part, camera, &buf, restart.is_some())?;
                        px = self.read_pixels(n);
                        acc.unresolved.extend(
                            over.iter()
                                .filter(|&&i| px[i as usize].flags & PIXEL_OVERFLOW != 0),
                        );
                    }
                    None => acc.unresolved.extend(&over),
                }
            }
            for &i in &set {
                let p = px[i as usize];
                let i = i as usize;
                if p.tri != u32::MAX && part != JOINED {
                    acc.hit_part[i] = global.get(part).copied().unwrap_or(0);
                }
                unc[i] |= p.flags & PIXEL_UNCERTAIN;
                if first_unc[i] == 0.0 {
                    first_unc[i] = p.restart;
                }
            }
            pending = Some(
                set.into_iter()
                    .filter(|&i| {
                        let p = px[i as usize];
                        p.tri == u32::MAX && p.flags & (PIXEL_OVERFLOW | PIXEL_OUTSIDE) == 0
                    })
                    .collect(),
            );
        }
        for (i, p) in px.iter_mut().enumerate() {
            p.flags |= unc[i];
            if first_unc[i] != 0.0 {
                p.restart = first_unc[i];
            }
        }
        Ok(px)
    }

    fn read_pixels(&self, n: usize) -> Vec<PixelOut> {
        let m = self
            .state
            .readback
            .as_ref()
            .and_then(|b| b.mapped())
            .expect("mapped read-back");
        collect(&m[..n * std::mem::size_of::<PixelOut>()])
    }

    /// `repeat` dispatches of `variant`'s main pass over the whole frame
    /// (over scene part `part`, or every part for the joined walk's
    /// [`JOINED`]), without list passes or read-back of the answers;
    /// `setup` runs once the frame buffers exist. `who` names the request
    /// in errors.
    #[allow(clippy::too_many_arguments)]
    fn main_pass(
        &mut self,
        who: &str,
        info: &CasterInfo,
        variant: Variant,
        f64: bool,
        camera: &Camera,
        part: usize,
        repeat: u32,
        setup: impl FnOnce(&mut Self) -> Result<(), VkError>,
    ) -> Result<(), VkError> {
        if info.needs_scene && self.state.scenes[slot(f64)].is_none() {
            return Err(VkError::Setting(format!("{who} needs a scene uploaded")));
        }
        let px = camera.width as u64 * camera.height as u64;
        self.frame_buffers(px, 2 * px)?;
        setup(self)?;
        let (pipeline, groups) = self.prepare_pass(info, variant, f64, part, camera, &[], false)?;
        self.dispatch(pipeline, f64, part, groups, Tail::ReadBack(4), None, repeat)
    }

    /// Steady-state GPU time of caster `name`'s main pass: `n` dispatches
    /// back to back in one submission (at most 64),
    /// each timed by timestamps, so the clocks stay up between them (a
    /// frame with its read-back leaves the GPU idle long enough to slow
    /// down). List passes (adaptive, overflow) are not included; a scene in
    /// several parts times its first part only.
    pub fn time_dispatches(
        &mut self,
        name: &str,
        precision: Precision,
        camera: &Camera,
        n: u32,
    ) -> Result<Vec<f64>, VkError> {
        self.check()?;
        let info = *find(name).ok_or_else(|| VkError::UnknownCaster(name.into()))?;
        let f64 = precision == Precision::F64;
        self.need_f64(f64)?;
        if self.queries.is_none() {
            return Err(VkError::Setting(format!(
                "{} has no timestamps on its compute queue",
                self.info().name
            )));
        }
        let n = n.clamp(1, crate::gpu::MAX_REPEAT);
        self.main_pass(name, &info, info.variant, f64, camera, 0, n, |_| Ok(()))?;
        self.timestamps_each(n)
            .ok_or_else(|| VkError::Setting("timestamps unavailable".into()))
    }

    /// The instrumented build of `vk-single`: one main pass over the frame
    /// (the first out-of-core part) counting the work of its rays, in the
    /// order of `cast_cpu::count::RayStats` — rays entering the grid,
    /// cells walked, surface cells, references read, primary tests,
    /// crossings, structures decided by secondary rays and their
    /// references — then, where the device has the subgroup clock
    /// (`VK_KHR_shader_clock`), the clock's ticks (in 16s) of whole rays,
    /// of the walk between occupied cells and of changes of part. The
    /// inputs of the performance model (bench/PERF.md), counted on the
    /// device.
    pub fn cast_stats(
        &mut self,
        precision: Precision,
        camera: &Camera,
    ) -> Result<[u64; STAT_COUNTERS], VkError> {
        self.check()?;
        let info = *find("vk-single").expect("registered");
        let f64 = precision == Precision::F64;
        self.need_f64(f64)?;
        // A scene in parts: counted by the joined walk where it applies,
        // else in the first part only.
        let stats = if self.clock {
            Stats::Clock
        } else {
            Stats::Counters
        };
        let v = Variant::of(Program::Single).stats(stats);
        let (variant, part) = if self.plan(&info, f64, false, false).joined {
            (v.joined(), JOINED)
        } else {
            (v, 0)
        };
        self.main_pass("cast_stats", &info, variant, f64, camera, part, 1, |gpu| {
            gpu.ensure(
                |s| &mut s.stats,
                "stats",
                4 * STAT_COUNTERS as u64,
                vk::BufferUsageFlags::STORAGE_BUFFER,
                MemoryLocation::CpuToGpu,
            )?;
            let mut b = gpu.state.stats.take().expect("made");
            let r = gpu.write(&mut b, &[0u8; 4 * STAT_COUNTERS]);
            gpu.state.stats = Some(b);
            r
        })?;
        let m = self
            .state
            .stats
            .as_ref()
            .and_then(|b| b.mapped())
            .ok_or_else(|| VkError::Memory("stats not mapped".into()))?;
        let words: Vec<u32> = collect(&m[..4 * STAT_COUNTERS]);
        let mut out = [0u64; STAT_COUNTERS];
        for (o, w) in out.iter_mut().zip(words) {
            *o = w as u64;
        }
        Ok(out)
    }

    /// The driver's statistics of the main pass's pipeline of caster
    /// `name` in `precision` (`adaptive`: the adaptive frame's, which is
    /// the adaptive build where the uploaded scenes allow it; the joined
    /// walk's twin over out-of-core parts) as the next cast would build it: `(name, value)` pairs as the driver reports
    /// them, such as registers and spills. An error where the device does
    /// not report them (`VK_KHR_pipeline_executable_properties`).
    pub fn pipeline_statistics(
        &mut self,
        name: &str,
        mode: impl Into<PrecisionMode>,
    ) -> Result<Vec<(String, String)>, VkError> {
        self.check()?;
        let info = *find(name).ok_or_else(|| VkError::UnknownCaster(name.into()))?;
        let (f64, adaptive) = split(mode.into());
        self.need_f64(f64 || adaptive)?;
        let plan = self.plan(&info, f64, adaptive, false);
        let (info, f64) = (plan.caster, plan.f64);
        let key = PipelineKey {
            variant: self.with_test(&info, info.variant, f64),
            f64,
            workgroup: self.settings.workgroup,
        };
        self.statistics_of(key)
    }

    /// Casts one frame with caster `name` in `mode` (a [`Precision`], or
    /// [`PrecisionMode::Adaptive`]: the frame in f32, then the pixels whose
    /// f32 answer was uncertain recast in f64; both scenes must be
    /// uploaded).
    pub fn cast(
        &mut self,
        name: &str,
        mode: impl Into<PrecisionMode>,
        camera: &Camera,
    ) -> Result<Frame, VkError> {
        self.cast_subset(name, mode.into(), camera, None)
    }

    /// The caster `name`, checked for a frame of `camera` in f64 (else
    /// f32) or the adaptive precision: known, a valid camera, the scenes it
    /// reads uploaded.
    fn frame_info(
        &mut self,
        name: &str,
        mode: PrecisionMode,
        camera: &Camera,
    ) -> Result<CasterInfo, VkError> {
        let (f64, adaptive) = split(mode);
        self.check()?;
        let info = *find(name).ok_or_else(|| VkError::UnknownCaster(name.into()))?;
        camera
            .validate()
            .map_err(|e| VkError::Setting(e.to_string()))?;
        self.need_f64(f64 || adaptive)?;
        if adaptive && !info.adaptive {
            return Err(VkError::Setting(format!(
                "{name} has no adaptive precision"
            )));
        }
        let needed: &[bool] = if adaptive { &[false, true] } else { &[f64] };
        for &p in needed {
            if info.needs_scene && self.state.scenes[slot(p)].is_none() {
                return Err(VkError::Setting(format!(
                    "{name} needs a scene uploaded in {}",
                    if p { "f64" } else { "f32" }
                )));
            }
        }
        Ok(info)
    }

    /// Casts one frame as [`Gpu::cast`] (`adaptive`: as
    /// [`Gpu::cast`] adaptive, `precision` aside) and leaves it on the
    /// device: a collection pass lists the pixels to recast there
    /// (overflowing per-ray buffers, uncertain answers), the list passes
    /// read those lists, and only two counters come back to the host per
    /// pass — no read-back of the pixel buffer and no hit buffer, most of
    /// [`Frame::frame_ms`] at 1024×768. The answers are [`Gpu::cast`]'s bit
    /// for bit (tested); [`Gpu::read_hits`] reads them, the presenter shades
    /// them where they are. A scene in several out-of-core parts is walked
    /// in one pass by `vk-single` where the device has buffer addresses
    /// ([`crate::Settings::joined`], [`DeviceFrame::joined`]): each ray
    /// walks the whole grid as in core, each cell read from the part that
    /// holds it (the split tree in the part table names it), every part's
    /// buffers reached by their addresses, so the frame is an in-core
    /// frame's passes. Else
    /// part by part on the device (the collection lists each part's misses
    /// for the next); an adaptive frame over parts walked so, and a recast
    /// in f64 that overflows, go the host's way ([`DeviceFrame::host_lists`]).
    pub fn cast_on_device(
        &mut self,
        name: &str,
        mode: impl Into<PrecisionMode>,
        camera: &Camera,
    ) -> Result<DeviceFrame, VkError> {
        self.cast_on_device_then(name, mode.into(), camera, &mut || {})
    }

    /// [`Gpu::cast_on_device`] running `between` on the host once, while
    /// the device casts the first pass (before it, where the frame goes the
    /// host's way).
    pub(crate) fn cast_on_device_then(
        &mut self,
        name: &str,
        mode: PrecisionMode,
        camera: &Camera,
        between: &mut dyn FnMut(),
    ) -> Result<DeviceFrame, VkError> {
        let t0 = Instant::now();
        let (f64, adaptive) = split(mode);
        let info = self.frame_info(name, mode, camera)?;
        if name == "vk-selftest" {
            between();
            return self.device_frame_by_host(name, mode, camera);
        }
        // Parts walked in one pass are a frame as in core.
        let plan = self.plan(&info, f64, adaptive, false);
        let (f64, adaptive, whole) = (plan.f64, plan.adaptive, plan.whole);
        let (joined, several) = (plan.joined, plan.several);
        if several && adaptive {
            // The recast in f64 starts each ray where its f32 walk over
            // the parts became uncertain, which the host's lists keep.
            between();
            return self.device_frame_by_host(name, mode, camera);
        }
        let n = camera.width * camera.height;
        if n >= ENTRY_CARRY {
            return Err(VkError::Setting(format!(
                "{}x{}: more pixels than a list entry can name",
                camera.width, camera.height
            )));
        }
        self.frame_buffers(u64::from(n), 2 * u64::from(n))?;
        // Lists of 256-byte multiples (binding offsets).
        let cap = n.next_multiple_of(COLLECT_HEADER as u32);
        self.ensure(
            |s| &mut s.collect,
            "collection",
            // The frame's three lists, or the walk's three with their heads.
            (COLLECT_HEADER + 3 * u64::from(LIST_HEAD + cap)) * 4,
            vk::BufferUsageFlags::STORAGE_BUFFER
                | vk::BufferUsageFlags::TRANSFER_DST
                | vk::BufferUsageFlags::TRANSFER_SRC
                | vk::BufferUsageFlags::INDIRECT_BUFFER,
            MemoryLocation::GpuOnly,
        )?;
        let ballot = self.settings.ballot && self.info().subgroup_ballot;
        let key = PipelineKey {
            variant: Variant::of(if ballot {
                Program::CollectBallot
            } else {
                Program::Collect
            }),
            f64: false,
            workgroup: self.settings.workgroup,
        };
        let collector = self.pipeline(key)?;
        if several {
            let mut fr =
                self.walk_parts_on_device(&info, f64, camera, collector, cap, t0, between)?;
            fr.recast = if whole { n as usize } else { 0 };
            return Ok(fr);
        }
        let (info, inline) = (plan.caster, plan.inline);
        let part = if joined { JOINED } else { 0 };
        let tail = Tail::Collect {
            pipeline: collector,
            pixels: n,
            cap,
        };
        let mut fr = DeviceFrame {
            recast: if whole { n as usize } else { 0 },
            joined,
            ..DeviceFrame::default()
        };
        let pass = |g: &mut Self, variant, f64, listing, list_at, between: &mut dyn FnMut()| {
            g.device_pass(
                &info,
                variant,
                f64,
                part,
                camera,
                (listing, list_at),
                tail,
                t0,
                between,
            )
        };
        let (ms, lists_ms, [mut over, mut unc, mut resolved]) =
            pass(self, info.variant, f64, Listing::default(), None, between)?;
        fr.cast_ms += ms;
        fr.recast_ms += lists_ms;
        if over > 0 {
            if let Some(big) = info.big {
                fr.overflow_recast += over as usize;
                let l = Listing {
                    count: over,
                    restart_offset: None,
                    counted: None,
                };
                let (ms, lists_ms, counts) =
                    pass(self, big, f64, l, Some(COLLECT_HEADER * 4), &mut || {})?;
                fr.recast_ms += ms + lists_ms;
                [over, unc, resolved] = counts;
            }
        }
        fr.unresolved = over as usize;
        fr.uncertain = unc as usize;
        if inline {
            // Answered in the pass: the rays with an f64 cell.
            fr.uncertain = (resolved + unc) as usize;
            fr.recast = resolved as usize;
            fr.in_pass = resolved as usize;
        }
        // Rays with more uncertain cells than the adaptive build answers
        // in the pass are listed as without it.
        if adaptive && unc > 0 {
            if over > 0 {
                // The f64 pass's overflow could not be told from f32's.
                return self.device_frame_by_host(name, PrecisionMode::Adaptive, camera);
            }
            fr.recast += unc as usize;
            let l = Listing {
                count: unc,
                restart_offset: Some(cap),
                counted: None,
            };
            let at = (COLLECT_HEADER + u64::from(cap)) * 4;
            let (ms, lists_ms, [over64, ..]) =
                pass(self, info.list_variant(), true, l, Some(at), &mut || {})?;
            fr.recast_ms += ms + lists_ms;
            if over64 > 0 {
                // Its overflow recast starts at the f32 pass's parameters,
                // which the host's lists keep.
                return self.device_frame_by_host(name, PrecisionMode::Adaptive, camera);
            }
        }
        self.state.last_frame = Some(LastFrame {
            size: [camera.width, camera.height],
            scene: info.needs_scene.then_some(f64),
        });
        fr.frame_ms = t0.elapsed().as_secs_f64() * 1e3;
        Ok(fr)
    }

    /// [`Gpu::cast_on_device`] through the host's lists.
    fn device_frame_by_host(
        &mut self,
        name: &str,
        mode: PrecisionMode,
        camera: &Camera,
    ) -> Result<DeviceFrame, VkError> {
        Ok(self.cast_subset(name, mode, camera, None)?.summary())
    }

    /// One pass of [`Gpu::cast_on_device`] (over `part`: the only one, or
    /// every part joined) followed by the collection: its GPU time, the
    /// collection's, and the counters.
    #[allow(clippy::too_many_arguments)]
    fn device_pass(
        &mut self,
        info: &CasterInfo,
        variant: Variant,
        f64: bool,
        part: usize,
        camera: &Camera,
        (listing, list_at): (Listing, Option<u64>),
        tail: Tail,
        t0: Instant,
        between: &mut dyn FnMut(),
    ) -> Result<(f64, f64, [u32; 3]), VkError> {
        let (pipeline, groups) = self.prepare_listed(info, variant, f64, part, camera, listing)?;
        self.dispatch_then(pipeline, f64, part, groups, tail, list_at, 1, between)?;
        let (ms, lists_ms, c) = self.collected(t0, 1);
        Ok((ms, lists_ms, [c[0], c[1], c[4]]))
    }

    /// Casts the frame through the scene's out-of-core parts front to back
    /// and leaves it on the device ([`Gpu::cast_on_device`] of a scene in
    /// parts), in one submission: the first part's pass casts the whole
    /// frame; after each part's pass the collection (`COLLECT_MODE_PART`)
    /// lists its misses for the next part and its overflowing pixels for
    /// the part's overflow recast, whose collection lists its misses too;
    /// a one-invocation step writes the sizes of the next passes over a
    /// list, which run as indirect dispatches and read the list's count
    /// where the device wrote it ([`PARAM_COUNTED`]). The two pending lists
    /// alternate; an entry's high bit (`ENTRY_CARRY`) says an earlier part
    /// left the pixel uncertain, so the answers and the counts are those of
    /// [`Self::run_parts`] (tested). A last collection over the frame counts
    /// the uncertain and unresolved pixels, the only words read back.
    #[allow(clippy::too_many_arguments)]
    fn walk_parts_on_device(
        &mut self,
        info: &CasterInfo,
        f64: bool,
        camera: &Camera,
        collector: vk::Pipeline,
        cap: u32,
        t0: Instant,
        between: &mut dyn FnMut(),
    ) -> Result<DeviceFrame, VkError> {
        let n = camera.width * camera.height;
        let order = {
            let s = self.state.scenes[slot(f64)]
                .as_ref()
                .expect("a scene in parts");
            eye_order(&s.tree, s.origin, s.inv_cell, camera.order_point())
        };
        let wg = self.settings.workgroup;
        let header = COLLECT_HEADER as u32;
        let over_at = header;
        let pending_at = [header + LIST_HEAD + cap, header + 2 * (LIST_HEAD + cap)];
        let pipeline = |g: &mut Self, variant| {
            let variant = g.with_test(info, variant, f64);
            g.pipeline(PipelineKey {
                variant,
                f64,
                workgroup: wg,
            })
        };
        let first_pass = pipeline(self, info.variant)?;
        let list_pass = pipeline(self, info.list_variant())?;
        let big_pass = match info.big {
            Some(b) => Some(pipeline(self, b)?),
            None => None,
        };
        // Each part's parameters (its box; the list it reads) and lists.
        struct Step {
            main: Vec<u8>,
            big: Vec<u8>,
            src: u32,
            dst: u32,
        }
        let mut steps = Vec::with_capacity(order.len());
        for (k, &part) in order.iter().enumerate() {
            let (src, dst) = if k == 0 {
                (0, pending_at[0])
            } else {
                (pending_at[(k + 1) % 2], pending_at[k % 2])
            };
            let listing = |at| Listing {
                counted: (at > 0).then_some(at),
                ..Listing::default()
            };
            self.write_params_of(f64, camera, listing(src), part);
            let main = std::mem::take(&mut self.state.params_bytes);
            // The overflow recast's, where the caster has one.
            let big = if big_pass.is_some() {
                self.write_params_of(f64, camera, listing(over_at), part);
                std::mem::take(&mut self.state.params_bytes)
            } else {
                Vec::new()
            };
            steps.push(Step {
                main,
                big,
                src,
                dst,
            });
        }
        let collect = self.state.collect.as_ref().expect("collection").raw;
        let sets = self.walk_sets(order.len())?.to_vec();
        for (&set, &part) in sets.iter().zip(&order) {
            let raw = self.bindings(f64, part, (collect, 0), Some(collect));
            // SAFETY: the walk's sets are not in use (every submission is
            // waited for).
            unsafe { crate::gpu::write_storage_set(self.device(), set, &raw) };
        }
        let params = self.state.params.as_ref().expect("params").raw;
        let readback = self.state.readback.as_ref().expect("read-back").raw;
        let (layout, queries) = (self.pipeline_layout, self.queries);
        let frame_groups = [camera.width.div_ceil(wg[0]), camera.height.div_ceil(wg[1])];
        let wg_invocations = wg[0] * wg[1];
        self.submit_then(
            |d, cmd| {
                // SAFETY (whole block): recording into the begun command
                // buffer with live objects of this device; every step is
                // ordered after the last by a full barrier (compute,
                // transfers and indirect reads).
                unsafe {
                    let barrier = || {
                        memory_barrier(
                            d,
                            cmd,
                            (
                                vk::PipelineStageFlags::COMPUTE_SHADER
                                    | vk::PipelineStageFlags::TRANSFER,
                                vk::AccessFlags::SHADER_WRITE | vk::AccessFlags::TRANSFER_WRITE,
                            ),
                            (
                                vk::PipelineStageFlags::COMPUTE_SHADER
                                    | vk::PipelineStageFlags::TRANSFER
                                    | vk::PipelineStageFlags::DRAW_INDIRECT,
                                vk::AccessFlags::SHADER_READ
                                    | vk::AccessFlags::SHADER_WRITE
                                    | vk::AccessFlags::TRANSFER_READ
                                    | vk::AccessFlags::TRANSFER_WRITE
                                    | vk::AccessFlags::INDIRECT_COMMAND_READ,
                            ),
                        )
                    };
                    // The collection's step: mode, source, pending and
                    // overflow lists (words 5-10).
                    let step = |mode: u32, src: u32, dst: u32| {
                        let w = [mode, src, 0, dst, over_at, wg_invocations];
                        d.cmd_update_buffer(cmd, collect, 5 * 4, bytemuck::bytes_of(&w));
                        barrier();
                    };
                    let bind = |p: vk::Pipeline, set: vk::DescriptorSet| {
                        d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, p);
                        d.cmd_bind_descriptor_sets(
                            cmd,
                            vk::PipelineBindPoint::COMPUTE,
                            layout,
                            0,
                            &[set],
                            &[],
                        );
                    };
                    let finish = |src: u32, set| {
                        step(COLLECT_MODE_FINISH, src, 0);
                        bind(collector, set);
                        d.cmd_dispatch(cmd, 1, 1, 1);
                        barrier();
                    };
                    if let Some(q) = queries {
                        d.cmd_reset_query_pool(cmd, q, 0, 3);
                    }
                    // The header and the lists' counts start at zero.
                    d.cmd_fill_buffer(cmd, collect, 0, COLLECT_HEADER * 4, 0);
                    for at in [over_at, pending_at[0], pending_at[1]] {
                        d.cmd_fill_buffer(cmd, collect, u64::from(at) * 4, 4, 0);
                    }
                    barrier();
                    d.cmd_update_buffer(cmd, collect, 2 * 4, bytemuck::bytes_of(&[n, cap]));
                    if let Some(q) = queries {
                        d.cmd_write_timestamp(cmd, vk::PipelineStageFlags::TOP_OF_PIPE, q, 0);
                    }
                    for (k, (st, &set)) in steps.iter().zip(&sets).enumerate() {
                        if k > 0 {
                            // The lists this part writes: empty.
                            d.cmd_fill_buffer(cmd, collect, u64::from(st.dst) * 4, 4, 0);
                            d.cmd_fill_buffer(cmd, collect, u64::from(over_at) * 4, 4, 0);
                        }
                        d.cmd_update_buffer(cmd, params, 0, &st.main);
                        barrier();
                        if k == 0 {
                            bind(first_pass, set);
                            d.cmd_dispatch(cmd, frame_groups[0].max(1), frame_groups[1].max(1), 1);
                            if let Some(q) = queries {
                                d.cmd_write_timestamp(
                                    cmd,
                                    vk::PipelineStageFlags::BOTTOM_OF_PIPE,
                                    q,
                                    1,
                                );
                            }
                        } else {
                            bind(list_pass, set);
                            d.cmd_dispatch_indirect(cmd, collect, (u64::from(st.src) + 1) * 4);
                        }
                        barrier();
                        step(COLLECT_MODE_PART, st.src, st.dst);
                        bind(collector, set);
                        if k == 0 {
                            let [gx, gy] = collect_groups(n);
                            d.cmd_dispatch(cmd, gx, gy, 1);
                        } else {
                            d.cmd_dispatch_indirect(cmd, collect, (u64::from(st.src) + 4) * 4);
                        }
                        barrier();
                        if let Some(big) = big_pass {
                            finish(over_at, set);
                            d.cmd_update_buffer(cmd, params, 0, &st.big);
                            barrier();
                            bind(big, set);
                            d.cmd_dispatch_indirect(cmd, collect, (u64::from(over_at) + 1) * 4);
                            barrier();
                            step(COLLECT_MODE_PART_BIG, over_at, st.dst);
                            bind(collector, set);
                            d.cmd_dispatch_indirect(cmd, collect, (u64::from(over_at) + 4) * 4);
                            barrier();
                        }
                        finish(st.dst, set);
                    }
                    // The frame's counts: uncertain and still overflowing.
                    d.cmd_fill_buffer(cmd, collect, 0, 2 * 4, 0);
                    step(COLLECT_MODE_FRAME, 0, 0);
                    bind(collector, sets[0]);
                    let [gx, gy] = collect_groups(n);
                    d.cmd_dispatch(cmd, gx, gy, 1);
                    if let Some(q) = queries {
                        d.cmd_write_timestamp(cmd, vk::PipelineStageFlags::BOTTOM_OF_PIPE, q, 2);
                    }
                    copy_written_for_host(d, cmd, collect, readback, COLLECT_READ);
                }
            },
            between,
        )?;
        let (cast_ms, rest_ms, c) = self.collected(t0, 1);
        let fr = DeviceFrame {
            cast_ms,
            recast_ms: rest_ms,
            unresolved: c[0] as usize,
            uncertain: c[1] as usize,
            overflow_recast: if info.big.is_some() {
                c[11] as usize
            } else {
                0
            },
            frame_ms: t0.elapsed().as_secs_f64() * 1e3,
            ..DeviceFrame::default()
        };
        self.state.last_frame = Some(LastFrame {
            size: [camera.width, camera.height],
            scene: info.needs_scene.then_some(f64),
        });
        Ok(fr)
    }

    /// After a submission of `repeat` (0 or 1) passes and the collection:
    /// the pass's GPU time and the collection's (host time since `t0`
    /// without timestamps), and the header words the collection wrote
    /// (counters: overflow, uncertain, answered in f64 in the pass, pending).
    fn collected(&self, t0: Instant, repeat: u32) -> (f64, f64, [u32; COLLECT_WORDS]) {
        let m = self
            .state
            .readback
            .as_ref()
            .and_then(|b| b.mapped())
            .expect("mapped read-back");
        let mut c = [0u32; COLLECT_WORDS];
        c.copy_from_slice(&collect::<u32>(&m[..COLLECT_READ as usize]));
        let (ms, lists_ms) = match (self.timestamps_each(repeat + 1), repeat) {
            (Some(t), 1) => (t[0], t[1]),
            (Some(t), _) => (0.0, t[0]),
            (None, _) => (t0.elapsed().as_secs_f64() * 1e3, 0.0),
        };
        (ms, lists_ms, c)
    }

    /// The hit buffer of the answers the device holds for `camera`'s frame
    /// (the last cast of that size: [`Gpu::cast_on_device`]).
    pub fn read_hits(&mut self, camera: &Camera) -> Result<HitBuffer, VkError> {
        self.check()?;
        let n = camera.width as usize * camera.height as usize;
        let bytes = (n * std::mem::size_of::<PixelOut>()) as u64;
        let Some(last) = self
            .state
            .last_frame
            .filter(|l| l.size == [camera.width, camera.height])
        else {
            return Err(VkError::Setting(format!(
                "no frame of {}x{} on the device",
                camera.width, camera.height
            )));
        };
        let (out, readback) = (
            self.state.out.as_ref().expect("checked").raw,
            self.state.readback.as_ref().expect("with the pixels").raw,
        );
        self.submit(|d, cmd| {
            // SAFETY: recording into the begun command buffer with live
            // buffers of this device.
            unsafe {
                copy_written_for_host(d, cmd, out, readback, bytes);
            }
        })?;
        let px = self.read_pixels(n);
        let structures: &[u32] = match last.scene {
            Some(f64) => {
                &self.state.scenes[slot(f64)]
                    .as_ref()
                    .expect("cast")
                    .structures
            }
            None => &[],
        };
        Ok(to_hit_buffer(camera, &px, structures))
    }

    /// [`Gpu::cast`] of the pixels `subset` only
    /// (all when `None`); the other pixels answer misses. The sort-first
    /// multi-device caster gives each driver its rows this way.
    pub(crate) fn cast_subset(
        &mut self,
        name: &str,
        mode: PrecisionMode,
        camera: &Camera,
        subset: Option<&[u32]>,
    ) -> Result<Frame, VkError> {
        let t0 = Instant::now();
        let (f64, adaptive) = split(mode);
        let info = self.frame_info(name, mode, camera)?;
        if name == "vk-selftest" {
            if f64 {
                self.selftest::<f64>()?;
            } else {
                self.selftest::<f32>()?;
            }
            return Ok(Frame {
                hits: HitBuffer::new(camera.width, camera.height),
                cast_ms: 0.0,
                recast_ms: 0.0,
                frame_ms: t0.elapsed().as_secs_f64() * 1e3,
                uncertain: 0,
                recast: 0,
                in_pass: 0,
                overflow_recast: 0,
                unresolved: Vec::new(),
                hit_part: Vec::new(),
                joined: false,
            });
        }
        let n = camera.width as usize * camera.height as usize;
        self.frame_buffers(n as u64, 2 * n as u64)?;
        let plan = self.plan(&info, f64, adaptive, subset.is_some());
        let (f64, adaptive, whole) = (plan.f64, plan.adaptive, plan.whole);
        let (joined, info, inline) = (plan.joined, plan.caster, plan.inline);
        let mut acc = Acc::default();
        let mut px = self.run_parts(
            &info,
            f64,
            camera,
            subset.map(|s| s.to_vec()),
            None,
            true,
            &mut acc,
        )?;
        if let Some(sub) = subset {
            // Pixels of other drivers: misses here (the buffer holds stale
            // answers there).
            let mut mine = vec![false; n];
            for &i in sub {
                mine[i as usize] = true;
            }
            for (i, p) in px.iter_mut().enumerate() {
                if !mine[i] {
                    *p = PixelOut {
                        tri: u32::MAX,
                        ..PixelOut::default()
                    };
                }
            }
        }
        let mut uncertain = px.iter().filter(|p| p.flags & PIXEL_UNCERTAIN != 0).count();
        let mut recast = if whole { n } else { 0 };
        let mut in_pass = 0;
        if inline {
            // Answered in the pass: the rays with an f64 cell (those with
            // more uncertain cells than the build answers are listed below).
            in_pass = px.iter().filter(|p| p.flags & PIXEL_RESOLVED != 0).count();
            uncertain += in_pass;
            recast = in_pass;
        }
        if adaptive {
            let list: Vec<u32> = (0..n as u32)
                .filter(|&i| px[i as usize].flags & PIXEL_UNCERTAIN != 0)
                .collect();
            if !list.is_empty() {
                recast += list.len();
                acc.unresolved.clear();
                // From each ray's first uncertain cell: the f32 pass found
                // no visible surface before it.
                let starts: Vec<f32> = px.iter().map(|p| p.restart).collect();
                px = self.run_parts(
                    &info,
                    true,
                    camera,
                    Some(list),
                    Some(&starts),
                    false,
                    &mut acc,
                )?;
            }
        }
        let hit_part = if joined {
            Vec::new()
        } else {
            std::mem::take(&mut acc.hit_part)
        };
        let (cast_ms, recast_ms, overflow_recast, unresolved) = (
            acc.cast_ms,
            acc.recast_ms,
            acc.overflow_recast,
            acc.unresolved,
        );
        let structures: &[u32] = if info.needs_scene {
            &self.state.scenes[slot(f64)]
                .as_ref()
                .expect("checked")
                .structures
        } else {
            &[]
        };
        let hits = to_hit_buffer(camera, &px, structures);
        self.state.last_frame = Some(LastFrame {
            size: [camera.width, camera.height],
            scene: info.needs_scene.then_some(f64),
        });
        Ok(Frame {
            hits,
            cast_ms,
            recast_ms,
            frame_ms: t0.elapsed().as_secs_f64() * 1e3,
            uncertain,
            recast,
            in_pass,
            overflow_recast,
            unresolved,
            hit_part,
            joined,
        })
    }

    /// Puts a hit buffer cast elsewhere (a CPU caster) into the device's
    /// pixel answers, as if this driver had cast it: the presenter shows
    /// it ([`crate::Presenter::present`]).
    pub fn upload_pixels(&mut self, hits: &HitBuffer) -> Result<(), VkError> {
        self.check()?;
        let n = hits.width as usize * hits.height as usize;
        self.frame_buffers(n as u64, 2 * n as u64)?;
        let px: Vec<PixelOut> = (0..n)
            .map(|i| PixelOut {
                t: hits.t[i],
                u: hits.u[i],
                v: hits.v[i],
                tri: hits.triangle[i],
                flags: 0,
                restart: 0.0,
            })
            .collect();
        let out = self.state.out.as_ref().expect("frame buffers").raw;
        let bytes = bytes_of(&px);
        self.copy_into(bytes, &[(out, 0, 0, bytes.len().max(4) as u64)])
    }

    /// `vk-selftest`: writes known, distinct values into every member of
    /// every shared record, lets the shader read them through its struct
    /// definitions and write them back word by word, and compares.
    pub fn selftest<S: Real + Pod>(&mut self) -> Result<(), VkError>
    where
        GridMeta<S>: Pod,
        TriRecord<S>: Pod,
        Params<S>: Pod,
    {
        let f64 = std::mem::size_of::<S>() == 8;
        self.need_f64(f64)?;
        // Distinct values: member k of the test holds k + 1 (+ 0.5 for a
        // real, so that the fraction is checked too).
        let k = std::cell::Cell::new(0u32);
        let next = || {
            k.set(k.get() + 1);
            k.get()
        };
        let r = || S::from_f64(next() as f64 + 0.5);
        let v3 = || [r(), r(), r()];
        let meta = GridMeta::<S> {
            origin: v3(),
            max: v3(),
            cell_size: v3(),
            inv_cell_size: v3(),
            dims: [next(), next(), next()],
            n_cells: next(),
            n_refs: next(),
            n_triangles: next(),
            n_structures: next(),
            occ_shift: 2,
        };
        let cells = [
            CellRecord {
                first: next(),
                count: next(),
            },
            CellRecord {
                first: next(),
                count: next(),
            },
        ];
        let ref_tris = [next(), next()];
        let rv = || [r(), r(), r()];
        let ref_points = [rv(), rv()];
        let tri = || TriRecord::<S> {
            v0: [r(), r(), r()],
            v1: [r(), r(), r()],
            v2: [r(), r(), r()],
            normal: [r(), r(), r()],
            structure: next(),
            id: next(),
            flags: next(),
            opposite: r(),
            _pad: Default::default(),
        };
        let tris = [tri(), tri()];
        let params = Params::<S> {
            eye: [r(), r(), r()],
            f: [r(), r(), r()],
            r: [r(), r(), r()],
            v: [r(), r(), r()],
            th: r(),
            aspect: r(),
            near: r(),
            far: r(),
            width: next(),
            height: next(),
            flags: next(),
            list_count: next(),
            workgroup: [next(), next()],
            loop_budget: next(),
            restart_offset: next(),
            part_lo: [next(), next(), next()],
            part_hi: [next(), next(), next()],
            list_spread: next(),
            list_base: next(),
        };
        let list = [next(), next()];
        // Expected words, named.
        let mut want: Vec<(String, u32)> = Vec::new();
        let mut put = |name: &str, w: Vec<u32>| {
            for x in w {
                want.push((name.to_string(), x));
            }
        };
        let v3w = |v: [S; 3]| v.iter().flat_map(|&x| words_of(x)).collect::<Vec<u32>>();
        put("Meta.origin", v3w(meta.origin));
        put("Meta.max", v3w(meta.max));
        put("Meta.cell_size", v3w(meta.cell_size));
        put("Meta.inv_cell_size", v3w(meta.inv_cell_size));
        put("Meta.dims", meta.dims.to_vec());
        put("Meta.n_cells", vec![meta.n_cells]);
        put("Meta.n_refs", vec![meta.n_refs]);
        put("Meta.n_triangles", vec![meta.n_triangles]);
        put("Meta.n_structures", vec![meta.n_structures]);
        put("Meta.occ_shift", vec![meta.occ_shift]);
        for i in 0..2 {
            put(&format!("cells[{i}].first"), vec![cells[i].first]);
            put(&format!("cells[{i}].count"), vec![cells[i].count]);
            put(&format!("ref_tris[{i}]"), vec![ref_tris[i]]);
            put(&format!("ref_points[{i}]"), v3w(ref_points[i]));
            let t = &tris[i];
            put(&format!("tris[{i}].v0"), v3w(t.v0));
            put(&format!("tris[{i}].v1"), v3w(t.v1));
            put(&format!("tris[{i}].v2"), v3w(t.v2));
            put(&format!("tris[{i}].normal"), v3w(t.normal));
            put(&format!("tris[{i}].structure"), vec![t.structure]);
            put(&format!("tris[{i}].id"), vec![t.id]);
            put(&format!("tris[{i}].flags"), vec![t.flags]);
            put(&format!("tris[{i}].opposite"), words_of(t.opposite));
        }
        put("Params.eye", v3w(params.eye));
        put("Params.f", v3w(params.f));
        put("Params.r", v3w(params.r));
        put("Params.v", v3w(params.v));
        put("Params.th", words_of(params.th));
        put("Params.aspect", words_of(params.aspect));
        put("Params.near", words_of(params.near));
        put("Params.far", words_of(params.far));
        put("Params.width", vec![params.width]);
        put("Params.height", vec![params.height]);
        put("Params.flags", vec![params.flags]);
        put("Params.list_count", vec![params.list_count]);
        put("Params.workgroup", params.workgroup.to_vec());
        put("Params.loop_budget", vec![params.loop_budget]);
        put("Params.restart_offset", vec![params.restart_offset]);
        put("Params.part_lo", params.part_lo.to_vec());
        put("Params.part_hi", params.part_hi.to_vec());
        put("Params.list_spread", vec![params.list_spread]);
        put("Params.list_base", vec![params.list_base]);
        put("list[0]", vec![list[0]]);
        put("list[1]", vec![list[1]]);
        // The occupancy binding: one word of raw bits (a u64 as its low
        // then high half).
        let occ = [next(), next()];
        put("occ_bits[0]", vec![occ[0]]);
        put("occ_bits[1]", vec![occ[1]]);

        // Upload as a scene of its own, then restore nothing: the test
        // scene replaces the scene of this precision, so run it first.
        let flat = FlatGrid::<S> {
            meta,
            cells: cells.to_vec(),
            ref_tris: ref_tris.to_vec(),
            ref_points: ref_points.to_vec(),
            triangles: tris.to_vec(),
            occupancy: grid::flat::Occupancy {
                shift: meta.occ_shift,
                dims: [1; 3],
                bits: vec![occ[0] as u64 | (occ[1] as u64) << 32],
            },
        };
        let saved = self.state.scenes[slot(f64)].take();
        let res = (|| {
            self.install(
                &flat,
                &[&flat],
                vec![([0; 3], meta.dims)],
                SplitTree::Leaf(0),
            )?;
            self.frame_buffers(want.len().div_ceil(5) as u64 + 1, 2)?;
            let pipeline = self.pipeline(PipelineKey {
                variant: Variant::of(Program::Selftest),
                f64,
                workgroup: self.settings.workgroup,
            })?;
            // The parameters are written raw (not from a camera).
            self.set_params(bytemuck::bytes_of(&params));
            self.write_list(bytes_of(&list))?;
            self.dispatch(
                pipeline,
                f64,
                0,
                [1, 1],
                Tail::ReadBack(want.len() as u64 * 4),
                None,
                1,
            )?;
            let m = self
                .state
                .readback
                .as_ref()
                .and_then(|b| b.mapped())
                .expect("mapped");
            let got: Vec<u32> = collect(&m[..want.len() * 4]);
            Ok::<_, VkError>(got)
        })();
        if let Some(s) = self.state.scenes[slot(f64)].take() {
            for b in s.parts.into_iter().flatten() {
                self.free(b);
            }
        }
        self.state.scenes[slot(f64)] = saved;
        let got = res?;
        let mut bad = Vec::new();
        for (i, ((name, w), g)) in want.iter().zip(&got).enumerate() {
            let w = *w;
            if w != *g {
                bad.push(format!(
                    "{name} (word {i}): host {w:#x}, shader read {g:#x}"
                ));
            }
        }
        if bad.is_empty() {
            Ok(())
        } else {
            Err(VkError::LayoutMismatch(format!(
                "{} ({}): {}",
                if f64 { "f64" } else { "f32" },
                self.info().name,
                bad.join("; ")
            )))
        }
    }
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
                    for f64 in [false, true] {
                        let v = v.mt(mt);
                        assert!(crate::shaders::compiled(&v, f64).is_some(), "{}", v.name());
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
