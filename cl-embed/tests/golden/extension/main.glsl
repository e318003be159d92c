#version 450
#extension GL_EXT_scalar_block_layout : require
#include "ext.glsl"
void main() {}
