// vk-selftest: reads the host's records through the shader's struct
// definitions and writes every member back as raw 32-bit words, in member
// order (a double as its low then high word). The host writes known,
// distinct values into each member and compares: a member at another
// offset, or an array of another stride, reads a wrong value and the test
// fails naming the member.
#version 460
#define SELFTEST
#include "common.glsl"

layout(std430, scalar, set = 0, binding = 6) writeonly buffer WordBuf { uint words[]; };

uint n_words = 0u;

void put_u(uint x) {
    words[n_words++] = x;
}
void put_t(T x) {
#ifdef USE_F64
    uvec2 w = unpackDouble2x32(x);
    put_u(w.x);
    put_u(w.y);
#else
    put_u(floatBitsToUint(x));
#endif
}
void put_v3(V3 x) {
    put_t(x.x);
    put_t(x.y);
    put_t(x.z);
}

void main() {
    if (gl_GlobalInvocationID.x != 0u || gl_GlobalInvocationID.y != 0u) {
        return;
    }
    put_v3(meta.origin);
    put_v3(meta.max_corner);
    put_v3(meta.cell_size);
    put_v3(meta.inv_cell_size);
    put_u(meta.dims.x);
    put_u(meta.dims.y);
    put_u(meta.dims.z);
    put_u(meta.n_cells);
    put_u(meta.n_refs);
    put_u(meta.n_triangles);
    put_u(meta.n_structures);
    put_u(meta.occ_shift);
    for (uint i = 0u; i < 2u; i++) {
        put_u(cells[i].first);
        put_u(cells[i].count);
        put_u(ref_tris[i]);
        put_v3(ref_points[i]);
        put_v3(tris[i].v0);
        put_v3(tris[i].v1);
        put_v3(tris[i].v2);
        put_v3(tris[i].normal);
        put_u(tris[i].structure);
        put_u(tris[i].id);
        put_u(tris[i].flags);
        put_t(tris[i].opposite);
    }
    put_v3(params.eye);
    put_v3(params.f);
    put_v3(params.r);
    put_v3(params.v);
    put_t(params.th);
    put_t(params.aspect);
    put_t(params.near_clip);
    put_t(params.far_clip);
    put_u(params.width);
    put_u(params.height);
    put_u(params.flags);
    put_u(params.list_count);
    put_u(params.workgroup.x);
    put_u(params.workgroup.y);
    put_u(params.loop_budget);
    put_u(params.restart_offset);
    put_u(params.part_lo.x);
    put_u(params.part_lo.y);
    put_u(params.part_lo.z);
    put_u(params.part_hi.x);
    put_u(params.part_hi.y);
    put_u(params.part_hi.z);
    put_u(params.list_spread);
    put_u(params.list_base);
    put_u(list[0]);
    put_u(list[1]);
    put_u(occ_bits[0]);
    put_u(occ_bits[1]);
}
