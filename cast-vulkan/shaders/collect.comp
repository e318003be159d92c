#version 460
// The list collection of a frame kept on the device (Gpu::cast_on_device):
// after a pass, lists the pixels whose answer overflowed a per-ray buffer
// and those whose answer was uncertain (with the parameter their recast
// starts at), so that the list passes read their pixels where this pass
// wrote them and the host reads back two counters instead of the frame.
// A scene in out-of-core parts is walked the same way: after each part's
// passes the misses are listed for the next part (COLLECT_MODE_PART*).
// The order within a list is the order of the atomic additions; every
// listed ray is cast on its own, so the answers do not depend on it.
#extension GL_EXT_scalar_block_layout : require
#ifdef BALLOT
#extension GL_KHR_shader_subgroup_ballot : require
#endif
#include "pixel.glsl"

layout(local_size_x = 64, local_size_y = 1, local_size_z = 1) in;

// PIXEL_* of common.glsl.
#define PIXEL_UNCERTAIN 1u
#define PIXEL_OVERFLOW 2u
#define PIXEL_RESOLVED 4u
#define PIXEL_OUTSIDE 8u

layout(std430, scalar, set = 0, binding = 6) readonly buffer OutBuf { PixelOut pixels[]; };
// cast_vulkan::abi::layout::COLLECT_*: a header of COLLECT_HEADER words: 0 and 1
// the overflow and uncertain counters of the frame mode, 2 the pixel count,
// 3 the capacity of a list, 4 the counter of pixels answered in part in
// f64 by the adaptive build; then what the host writes before each step of
// the out-of-core walk (cast::on_device's walk_parts_on_device): 5 the
// mode, 6 the source list's head (word offset; 0: the whole frame), 8 the
// pending list's head, 9 the overflow list's head, 10 the invocations of a
// cast pass's work group;
// 11 counts the overflowing pixels of the walk's parts. In the frame mode
// three lists of `cap` words follow (overflow, uncertain, the uncertain
// pixels' restart parameters as float bits); the walk's lists each have a
// head of LIST_HEAD words (the count, then the indirect dispatch sizes of
// a cast pass and of a collection over the list) before their entries.
layout(std430, set = 0, binding = 8) buffer CollectBuf { uint words[]; };

#define COLLECT_HEADER 64u
#define LIST_HEAD 64u
// COLLECT_MODE_*: the frame's recast lists (overflow, uncertain) and the
// counter of the adaptive build; after a part's pass over its pixels (the
// source: the frame or a list), its overflowing pixels to the overflow list
// and its misses to the pending list for the next part; after the part's
// overflow recast (the source: the overflow list), its misses to the
// pending list (what overflows still stays, unresolved); one invocation
// writing the dispatch sizes of the source list's passes.
#define COLLECT_MODE_FRAME 0u
#define COLLECT_MODE_PART 1u
#define COLLECT_MODE_PART_BIG 2u
#define COLLECT_MODE_FINISH 3u
// A list entry: the pixel index, and this bit when an earlier part's pass
// left the pixel uncertain (the cast ORs PIXEL_UNCERTAIN into its answer,
// as the host's walk over parts accumulates it).
#define ENTRY_CARRY 0x80000000u

// Appends `entry` to the list whose head is at word `head` (BALLOT: the
// active invocations of the subgroup together, one atomic, their entries
// consecutive in lane order: neighbouring pixels stay neighbours).
void append(uint head, uint entry) {
#ifdef BALLOT
    uvec4 b = subgroupBallot(true);
    uint base = 0u;
    if (subgroupElect()) {
        base = atomicAdd(words[head], subgroupBallotBitCount(b));
    }
    uint k = subgroupBroadcastFirst(base) + subgroupBallotExclusiveBitCount(b);
#else
    uint k = atomicAdd(words[head], 1u);
#endif
    words[head + LIST_HEAD + k] = entry;
}

// Work groups of `invocations` as rows of at most 65 535 (no group for
// none: an indirect dispatch of nothing).
uvec2 rows_of(uint groups) {
    if (groups == 0u) {
        return uvec2(0u, 1u);
    }
    uint gx = min(groups, 65535u);
    return uvec2(gx, (groups + gx - 1u) / gx);
}

void main() {
    uint i = gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * 64u;
    uint n = words[2];
    uint cap = words[3];
    uint mode = words[5];
    if (mode == COLLECT_MODE_FRAME) {
        uint idx = i;
        if (idx >= n) {
            return;
        }
        uint flags = pixels[idx].flags;
        if ((flags & PIXEL_OVERFLOW) != 0u) {
            uint k = atomicAdd(words[0], 1u);
            words[COLLECT_HEADER + k] = idx;
        }
        if ((flags & PIXEL_RESOLVED) != 0u) {
            atomicAdd(words[4], 1u);
        }
        if ((flags & PIXEL_UNCERTAIN) != 0u) {
            uint k = atomicAdd(words[1], 1u);
            words[COLLECT_HEADER + cap + k] = idx;
            words[COLLECT_HEADER + 2u * cap + k] = floatBitsToUint(pixels[idx].restart);
        }
        return;
    }
    uint src = words[6];
    if (mode == COLLECT_MODE_FINISH) {
        if (i == 0u) {
            uint count = words[src];
            uvec2 pass = rows_of((count + words[10] - 1u) / words[10]);
            uvec2 coll = rows_of((count + 63u) / 64u);
            words[src + 1u] = pass.x;
            words[src + 2u] = pass.y;
            words[src + 3u] = 1u;
            words[src + 4u] = coll.x;
            words[src + 5u] = coll.y;
            words[src + 6u] = 1u;
        }
        return;
    }
    uint entry;
    if (src == 0u) {
        if (i >= n) {
            return;
        }
        entry = i;
    } else {
        if (i >= words[src]) {
            return;
        }
        entry = words[src + LIST_HEAD + i];
    }
    uint idx = entry & ~ENTRY_CARRY;
    uint flags = pixels[idx].flags;
    if ((flags & PIXEL_OVERFLOW) != 0u) {
        if (mode == COLLECT_MODE_PART) {
            append(words[9], entry);
            atomicAdd(words[11], 1u);
        }
        return;
    }
    if (pixels[idx].tri == 0xFFFFFFFFu && (flags & PIXEL_OUTSIDE) == 0u) {
        uint carry = (entry & ENTRY_CARRY) | ((flags & PIXEL_UNCERTAIN) != 0u ? ENTRY_CARRY : 0u);
        append(words[8], idx | carry);
    }
}
