// Shared definitions of every caster shader: the precision switch, the
// buffer records (the same layout as `grid::flat`, scalar block layout), the
// bindings and the frame parameters. One source for f32 and f64: `T`, `V3`
// follow `USE_F64`.
#pragma once
#extension GL_EXT_scalar_block_layout : require

#ifdef USE_F64
#define T double
#define V3 dvec3
// Unit roundoff of f64.
#define UNIT_ROUNDOFF (1.0lf / 9007199254740992.0lf)
#define BIG 1.0e300lf
#else
#define T float
#define V3 vec3
// Unit roundoff of f32.
#define UNIT_ROUNDOFF (1.0 / 16777216.0)
#define BIG 1.0e30
#endif

// Components by a run-time axis, as selects: the shaders never index a
// vector with a dynamic index (`v[k]`), which compilers may lower to
// local memory.
T at(V3 v, int k) {
    return k == 0 ? v.x : (k == 1 ? v.y : v.z);
}
int ati(ivec3 v, int k) {
    return k == 0 ? v.x : (k == 1 ? v.y : v.z);
}
uint atu(uvec3 v, int k) {
    return k == 0 ? v.x : (k == 1 ? v.y : v.z);
}

#include "records.glsl"

// grid::flat::CellRecord
struct Cell {
    uint first;
    uint count;
};

#define TRI_FLAG_STOCK 1u
// grid::flat::TRI_FLAG_BOX: the structure is an axis-aligned box that the
// triangle's face and `opposite` give.
#define TRI_FLAG_BOX 2u

// Cast only the pixels in `list` (the adaptive recast, overflow recasts).
#define PARAM_LIST 1u
// With PARAM_LIST: start each listed ray at the parameter the list holds for
// it (list[restart_offset + k], float bits: where the previous passes found
// its first uncertain cell) instead of at the eye.
#define PARAM_RESTART 2u
// With PARAM_LIST: the count and the entries are where the device wrote
// them (the out-of-core walk, collect.comp): the count at
// list[params.list_base], the entries from list[params.list_base +
// LIST_HEAD] on; params.list_count is ignored.
#define PARAM_COUNTED 4u
// The scene is in several out-of-core parts: a ray that misses the whole
// grid's box answers a miss with PIXEL_OUTSIDE (no part can hit it; every
// part's box test is nested in the grid's, operation by operation).
#define PARAM_PARTS 8u
// An orthographic camera (grid::Camera::ortho): parallel rays along f from
// per-pixel origins (ray.glsl's ray_origin), th half the view's height.
#define PARAM_ORTHO 16u
#define LIST_HEAD 64u

#include "pixel.glsl"

// The answer rests on crossings this precision cannot order with
// confidence (near ties): recast in f64 for the adaptive precision.
#define PIXEL_UNCERTAIN 1u
// A per-ray buffer overflowed: the host recasts the pixel on the CPU.
#define PIXEL_OVERFLOW 2u
// The adaptive build answered one or more of the ray's cells in f64 in the
// same pass (f64.glsl): counted, nothing left to recast.
#define PIXEL_RESOLVED 4u
// The ray misses the whole grid's box (PARAM_PARTS): the walk over parts
// drops it.
#define PIXEL_OUTSIDE 8u

layout(std430, scalar, set = 0, binding = 0) readonly buffer MetaBuf { Meta meta; };
#ifndef PARTS_JOINED
layout(std430, scalar, set = 0, binding = 1) readonly buffer CellBuf { Cell cells[]; };
layout(std430, scalar, set = 0, binding = 2) readonly buffer RefTriBuf { uint ref_tris[]; };
layout(std430, scalar, set = 0, binding = 3) readonly buffer RefPointBuf { V3 ref_points[]; };
layout(std430, scalar, set = 0, binding = 4) readonly buffer TriBuf { Tri tris[]; };
#else
// The joined walk over out-of-core parts (vk-single's `-joined` variants,
// Gpu::cast_on_device and Gpu::cast of a scene in parts): every part's
// buffers reached by their device addresses, those of the part the ray is
// in (g_*); each ray walks the whole grid in one invocation, entering
// the part of each cell it steps into (cast.comp's joined_next), so a
// frame is one pass as in core. Every
// part shares the whole grid's metadata (binding 0). The table (binding
// 14, host cast::joined_table): the part count, where the boxes and the
// addresses start, from word 3 the split tree's nodes (axis, the upper
// side's first cell, the lower child, the upper child; a child with
// TABLE_LEAF set is a part, else a node), each part's cell box lo.xyz,
// hi.xyz, then each part's addresses of cells, references, reference
// points, triangles and occupancy (uvec2 each).
#define JOINED_MAX 64
#define TABLE_LEAF 2147483648
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_buffer_reference_uvec2 : require
// The alignments the records' strides keep from a 16-byte aligned buffer
// start (Gpu::buffer aligns every storage buffer of a joined device so):
// told to the compiler, a record is read in wide loads as through a
// binding. Cell: 8 bytes; Tri: 64 bytes in f32, 120 in f64; V3: 12 or 24.
#ifdef USE_F64
#define TRI_ALIGN 8
#define V3_ALIGN 8
#else
#define TRI_ALIGN 16
#define V3_ALIGN 4
#endif
layout(buffer_reference, std430, scalar, buffer_reference_align = 8) readonly buffer CellRef { Cell c[]; };
layout(buffer_reference, std430, scalar, buffer_reference_align = 4) readonly buffer RefTriRef { uint r[]; };
layout(buffer_reference, std430, scalar, buffer_reference_align = V3_ALIGN) readonly buffer RefPointRef { V3 p[]; };
layout(buffer_reference, std430, scalar, buffer_reference_align = TRI_ALIGN) readonly buffer TriRef { Tri t[]; };
layout(buffer_reference, std430, scalar, buffer_reference_align = 4) readonly buffer OccRef { uint b[]; };
// gpu::TABLE_BINDING.
#define PART_TABLE_BINDING 14
layout(std430, scalar, set = 0, binding = PART_TABLE_BINDING) readonly buffer PartTable { uint part_table[]; };
// The part the ray walks: its cell box and buffers.
uvec3 g_part_lo = uvec3(0u);
uvec3 g_part_hi = uvec3(0u);
CellRef g_cells;
RefTriRef g_ref_tris;
RefPointRef g_ref_points;
TriRef g_tris;
OccRef g_occ;
#define cells g_cells.c
#define ref_tris g_ref_tris.r
#define ref_points g_ref_points.p
#define tris g_tris.t
#define occ_bits g_occ.b

// Enters the buffers of part p of the table.
void enter_part(uint p) {
    uint a = part_table[2] + 10u * p;
    g_cells = CellRef(uvec2(part_table[a], part_table[a + 1u]));
    g_ref_tris = RefTriRef(uvec2(part_table[a + 2u], part_table[a + 3u]));
    g_ref_points = RefPointRef(uvec2(part_table[a + 4u], part_table[a + 5u]));
    g_tris = TriRef(uvec2(part_table[a + 6u], part_table[a + 7u]));
    g_occ = OccRef(uvec2(part_table[a + 8u], part_table[a + 9u]));
}
#endif
layout(std430, scalar, set = 0, binding = 5) readonly buffer ParamBuf { Params params; };
#ifndef SELFTEST
layout(std430, scalar, set = 0, binding = 6) writeonly buffer OutBuf { PixelOut pixels[]; };
#endif
layout(std430, scalar, set = 0, binding = 7) readonly buffer ListBuf { uint list[]; };
// grid::flat::Occupancy: bit b of the array is brick b (bricks of
// 2^meta.occ_shift cells per axis, linear order).
#ifndef PARTS_JOINED
layout(std430, scalar, set = 0, binding = 9) readonly buffer OccBuf { uint occ_bits[]; };
// The cell box of the walk: the part's (params), the grid in core.
#define PART_LO params.part_lo
#define PART_HI params.part_hi
#else
#define PART_LO g_part_lo
#define PART_HI g_part_hi
#endif

// The work-group size is set by specialization (Settings::workgroup); the
// code reads it from params.workgroup, the value the host's dispatch
// arithmetic used, so there is one source for both.
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z = 1) in;
#define WG_X params.workgroup.x
#define WG_Y params.workgroup.y

// The list position of this invocation's pixel (PARAM_LIST).
uint g_list_k = 0u;
// A list entry's high bit (collect.comp's ENTRY_CARRY): an earlier
// out-of-core part left the pixel uncertain. PIXEL_UNCERTAIN then, ORed
// into the answer (write_hit, write_miss); else 0.
uint g_carry = 0u;

// The pixel of this invocation, or false when it has none.
bool pixel_of_invocation(out uint px, out uint py, out uint idx) {
    if ((params.flags & PARAM_LIST) != 0u) {
        uint spread = params.list_spread;
        uint k;
        if (spread <= 1u) {
            // Entry k to global invocation (x, y), rows of the dispatch's
            // width (work groups in one or more rows of groups).
            k = gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * WG_X;
        } else {
            // Spread: consecutive entries to the first of every `spread`
            // consecutive invocations of a work group, so a subgroup
            // takes neighbouring entries (neighbouring pixels), one per
            // `spread` lanes.
            uint group = gl_WorkGroupID.x + gl_WorkGroupID.y * gl_NumWorkGroups.x;
            uint slot = group * (WG_X * WG_Y) + gl_LocalInvocationIndex;
            if (slot % spread != 0u) {
                return false;
            }
            k = slot / spread;
        }
        uint count = params.list_count;
        uint base = 0u;
        if ((params.flags & PARAM_COUNTED) != 0u) {
            count = list[params.list_base];
            base = params.list_base + LIST_HEAD;
        }
        if (k >= count) {
            return false;
        }
        g_list_k = k;
        uint entry = list[base + k];
        idx = entry & 0x7FFFFFFFu;
        g_carry = (entry & 0x80000000u) != 0u ? PIXEL_UNCERTAIN : 0u;
        px = idx % params.width;
        py = idx / params.width;
        return true;
    }
    px = gl_GlobalInvocationID.x;
    py = gl_GlobalInvocationID.y;
    if (px >= params.width || py >= params.height) {
        return false;
    }
    idx = py * params.width + px;
    return true;
}

#include "ray.glsl"

#ifndef SELFTEST
// Set by a caster at its first uncertain cell; written with the answer.
float g_restart = 0.0;

#ifdef STATS
// The instrumented build (variant single-stats, Gpu::cast_stats): work
// counters of this invocation's ray, added to the frame's totals when its
// pixel is written. The order of cast_cpu::count::walk::RayStats.
layout(std430, set = 0, binding = 8) buffer StatsBuf { uint stats_total[]; };
#define ST_RAYS 0
#define ST_CELLS 1
#define ST_SURFACE 2
#define ST_REFS 3
#define ST_TESTS 4
#define ST_EVENTS 5
#define ST_GROUPS 6
#define ST_SREFS 7
// STATS_CLOCK (the clocked build, devices with the subgroup clock of
// VK_KHR_shader_clock): the ray's clock ticks in 16s, from its walk's start
// to its answer, in the walk's steps to the next occupied cell, and in the
// changes of part (the joined walk's tree descents and entries); the rest is
// the cells' work. Zero without the clock.
#define ST_CLK_RAY 8
#define ST_CLK_WALK 9
#define ST_CLK_PART 10
#define ST_N 11
uint st[ST_N] = uint[ST_N](0u, 0u, 0u, 0u, 0u, 0u, 0u, 0u, 0u, 0u, 0u);
#define STAT(k, n) st[k] += (n)
#ifdef STATS_CLOCK
#extension GL_ARB_shader_clock : require
// The subgroup's clock (low word: the intervals timed are far shorter
// than its wrap).
#define CLK() clock2x32ARB().x
#define CLK_ADD(k, t0) st[k] += (CLK() - (t0)) >> 4u
uint g_clk_ray = 0u;
#define CLK_RAY_START() g_clk_ray = CLK()
#else
#define CLK() 0u
#define CLK_ADD(k, t0)
#define CLK_RAY_START()
#endif
void stats_flush() {
#ifdef STATS_CLOCK
    if (g_clk_ray != 0u) {
        CLK_ADD(ST_CLK_RAY, g_clk_ray);
    }
#endif
    for (int k = 0; k < ST_N; k++) {
        if (st[k] != 0u) {
            atomicAdd(stats_total[k], st[k]);
        }
    }
}
#else
#define STAT(k, n)
#define CLK() 0u
#define CLK_ADD(k, t0)
#define CLK_RAY_START()
void stats_flush() {}
#endif

void write_miss(uint idx, uint flags) {
    stats_flush();
    pixels[idx].t = uintBitsToFloat(0x7F800000u);
    pixels[idx].u = 0.0;
    pixels[idx].v = 0.0;
    pixels[idx].tri = 0xFFFFFFFFu;
    pixels[idx].flags = flags | g_carry;
    pixels[idx].restart = g_restart;
}

void write_hit(uint idx, T t, T u, T v, uint tri, uint flags) {
    stats_flush();
    pixels[idx].t = float(t);
    pixels[idx].u = float(u);
    pixels[idx].v = float(v);
    pixels[idx].tri = tri;
    pixels[idx].flags = flags | g_carry;
    pixels[idx].restart = g_restart;
}
#endif
