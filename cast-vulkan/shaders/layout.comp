// The layout probe: declares every shared record and binding of
// common.glsl and touches each, with nothing else, so that tests can read
// the struct offsets and array strides from plain SPIR-V (naga does not
// read every instruction the casters use). Never dispatched.
#version 460
#include "common.glsl"
#include "design.glsl"

// design.comp's nodes (its own set; a binding no caster uses here).
layout(scalar, set = 0, binding = 31) readonly buffer DesignNodes { Node design_nodes[]; };

void main() {
    uint x = meta.n_cells + cells[0].first + ref_tris[0] + tris[0].id + params.width + list[0]
        + design_nodes[0].first;
    pixels[0].tri = x;
    pixels[0].t = float(ref_points[0].x);
}
