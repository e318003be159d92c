// The caster's per-pixel answer, shared by the casters (common.glsl) and
// the presentation pass (present.comp): one definition.
#pragma once

// cast_vulkan::layout::PixelOut: one pixel's answer. A miss has tri = ~0u.
struct PixelOut {
    float t;
    float u;
    float v;
    uint tri;
    // PIXEL_* bits.
    uint flags;
    // Where the ray met its first uncertain cell (t at the cell entry; 0:
    // none): an adaptive recast in f64 starts there.
    float restart;
};
