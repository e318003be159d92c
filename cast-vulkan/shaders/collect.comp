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
#include "pixel.glsl"

layout(local_size_x = 64, local_size_y = 1, local_size_z = 1) in;

// PIXEL_* of common.glsl.
#define PIXEL_UNCERTAIN 1u
#define PIXEL_OVERFLOW 2u
#define PIXEL_RESOLVED 4u

layout(std430, scalar, set = 0, binding = 6) readonly buffer OutBuf { PixelOut pixels[]; };
// cast_vulkan::caster::COLLECT_*: a header of COLLECT_HEADER words, set by
// the host before the pass (CollectPlan): 0 and 1 the overflow and
// uncertain counters, 2 the pixel count, 3 the capacity of a list, 4 the
// counter of pixels answered in part in f64 by the adaptive build, 5 the
// mode, 6 and 7 the source list (word offset, 0: the whole frame; entries),
// 8 the word offset of the pending list, 9 its counter. Then three lists of
// `cap` words each: overflow, uncertain and the uncertain pixels' restart
// parameters (float bits) in the frame mode; overflow and the two pending
// lists of the out-of-core walk.
layout(std430, set = 0, binding = 8) buffer CollectBuf { uint words[]; };

#define COLLECT_HEADER 64u
// COLLECT_MODE_*: the frame's recast lists (overflow, uncertain) and the
// counter of the adaptive build; after a part's pass over its pixels (the
// source: the frame or a list), its overflowing pixels to the overflow list
// and its misses to the pending list for the next part; after the part's
// overflow recast (the source: the overflow list), the overflow still
// counted in word 0 (unresolved) and the misses to the pending list.
#define COLLECT_MODE_FRAME 0u
#define COLLECT_MODE_PART 1u
#define COLLECT_MODE_PART_BIG 2u
// A list entry: the pixel index, and this bit when an earlier part's pass
// left the pixel uncertain (the cast ORs PIXEL_UNCERTAIN into its answer,
// as the host's walk over parts accumulates it).
#define ENTRY_CARRY 0x80000000u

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
    uint entry;
    if (src == 0u) {
        if (i >= n) {
            return;
        }
        entry = i;
    } else {
        if (i >= words[7]) {
            return;
        }
        entry = words[src + i];
    }
    uint idx = entry & ~ENTRY_CARRY;
    uint flags = pixels[idx].flags;
    if ((flags & PIXEL_OVERFLOW) != 0u) {
        uint k = atomicAdd(words[0], 1u);
        if (mode == COLLECT_MODE_PART) {
            words[COLLECT_HEADER + k] = entry;
        }
        return;
    }
    if (pixels[idx].tri == 0xFFFFFFFFu) {
        uint carry = (entry & ENTRY_CARRY) | ((flags & PIXEL_UNCERTAIN) != 0u ? ENTRY_CARRY : 0u);
        uint k = atomicAdd(words[9], 1u);
        words[words[8] + k] = idx | carry;
    }
}
