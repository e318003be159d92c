// The layout probe: declares every shared record and binding of
// common.glsl and touches each, with nothing else, so that tests can read
// the struct offsets and array strides from plain SPIR-V (naga does not
// read every instruction the casters use). Never dispatched.
#version 460
#include "common.glsl"

void main() {
    uint x = meta.n_cells + cells[0].first + ref_tris[0] + tris[0].id + params.width + list[0];
    pixels[0].tri = x;
    pixels[0].t = float(ref_points[0].x);
}
