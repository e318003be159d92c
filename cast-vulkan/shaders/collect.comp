#version 460
// The list collection of a frame kept on the device (Gpu::cast_on_device):
// after a pass, lists the pixels whose answer overflowed a per-ray buffer
// and those whose answer was uncertain (with the parameter their recast
// starts at), so that the list passes read their pixels where this pass
// wrote them and the host reads back two counters instead of the frame.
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
// cast_vulkan::caster::COLLECT_*: a header of COLLECT_HEADER words (the
// counters of words 0 and 1, zeroed by the host before the pass, then the
// pixel count and the capacity of a list, then the counter of pixels
// answered in part in f64 by the adaptive build, zeroed too), then the overflow list, the uncertain list and
// the uncertain pixels' restart parameters (float bits), `cap` words each.
layout(std430, set = 0, binding = 8) buffer CollectBuf { uint words[]; };

#define COLLECT_HEADER 64u

void main() {
    uint idx = gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * 64u;
    uint n = words[2];
    uint cap = words[3];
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
}
