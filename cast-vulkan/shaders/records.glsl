// The records whose members follow the precision `T`, `V3`: included
// once per precision (no include guard; see cell.glsl).

// pbrt's gamma(n) = n u / (1 - n u) (grid::Real::gamma_bound).
T gamma_bound(uint n) {
    precise T ne = T(n) * T(UNIT_ROUNDOFF);
    return ne / (T(1) - ne);
}

// grid::flat::GridMeta
struct Meta {
    V3 origin;
    V3 max_corner;
    V3 cell_size;
    V3 inv_cell_size;
    uvec3 dims;
    uint n_cells;
    uint n_refs;
    uint n_triangles;
    uint n_structures;
    uint occ_shift;
};

// grid::flat::TriRecord
// What the same-side test and the grouping by structure read comes first
// (v0, normal, structure, flags: the first 32 bytes in f32, one memory
// sector); the other vertices and the id follow.
struct Tri {
    V3 v0;
    V3 normal;
    uint structure;
    uint flags;
    V3 v1;
    V3 v2;
    // With TRI_FLAG_BOX: the structure's box coordinate on the far side of
    // this triangle's face (grid::flat::TriRecord::box_of).
    T opposite;
    uint id;
#if defined(USE_F64) || defined(SECOND_PRECISION)
    uint pad;
#endif
};

// cast_vulkan::layout::Params: the camera and the frame.
struct Params {
    V3 eye;
    V3 f;
    V3 r;
    V3 v;
    T th;
    T aspect;
    T near_clip;
    T far_clip;
    uint width;
    uint height;
    // PARAM_* bits.
    uint flags;
    // Pixels listed in `list` (PARAM_LIST), else 0.
    uint list_count;
    // The work-group size the pipeline was specialized with.
    uvec2 workgroup;
    // vk-packet: a packet whose footprint spans more cells than this is
    // cast ray by ray (0: no limit). Set on llvmpipe, which ends every loop
    // of an invocation after 65 535 iterations in all.
    uint loop_budget;
    // With PARAM_RESTART: the listed ray k starts at the parameter in
    // list[restart_offset + k].
    uint restart_offset;
    // The cells [part_lo, part_hi) the single-ray walk covers: an
    // out-of-core part's box, or the whole grid.
    uvec3 part_lo;
    uvec3 part_hi;
    // With PARAM_LIST: invocations per listed ray (the first of each
    // list_spread consecutive ones casts it; 0 counts as 1).
    uint list_spread;
    // With PARAM_COUNTED: where the list's head begins in the list
    // binding (words; collect.comp's list head: the count, then the
    // entries from LIST_HEAD on).
    uint list_base;
};

