// The ray-triangle tests of cast_cpu::tri, line for line: the watertight
// test (Woop, Benthin, Wald 2013) with its tie rule, and Moller-Trumbore.
// Every value of the watertight test is `precise`: the tie rule needs the
// two triangles of a shared edge to compute exactly negated edge functions,
// which a fused multiply-add would break.
#pragma once
#include "common.glsl"

#include "tri_core.glsl"
