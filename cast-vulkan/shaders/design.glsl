// The deviation query's tree node (design.comp; the layout probe reads it
// too): cast_cpu::design::Node, its box, and its children's pair (inner:
// count 0) or its first slot and slot count (a leaf). 32 bytes.
#pragma once

struct Node {
    vec3 lo;
    uint count;
    vec3 hi;
    uint first;
};
