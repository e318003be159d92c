#version 450
#include <lib.glsl>
#include "lib2.glsl"
void main() {}
