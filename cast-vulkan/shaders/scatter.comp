#version 460
// The scatter of a live update (Gpu::copy_deferred): the update's bytes
// lie packed in the staging buffer; each region, one work group, copies
// its words to where they belong in a scene buffer. One dispatch for the
// whole update where vkCmdCopyBuffer took a region per changed range (a
// menger:5 replay step at 201³: ~900 regions, a few hundred scattered
// cells' references and points). Every address comes by push constant
// or in the region table (buffer device addresses): no descriptors.
// Regions do not overlap (live.rs coalesces each buffer's ranges), so
// their order does not matter.
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_buffer_reference_uvec2 : require

layout(local_size_x = 64, local_size_y = 1, local_size_z = 1) in;

layout(buffer_reference, std430, buffer_reference_align = 4) buffer Words { uint w[]; };
// gpu::ScatterRegion: the destination's address (lo, hi words), the first
// source word, the word count.
layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer Regions { uvec4 r[]; };

// gpu::ScatterPush.
layout(push_constant) uniform Push {
    uvec2 src;
    uvec2 regions;
    uint first;
} pc;

void main() {
    uvec4 r = Regions(pc.regions).r[pc.first + gl_WorkGroupID.x];
    Words dst = Words(r.xy);
    Words src = Words(pc.src);
    for (uint i = gl_LocalInvocationID.x; i < r.w; i += gl_WorkGroupSize.x) {
        dst.w[i] = src.w[r.z + i];
    }
}
