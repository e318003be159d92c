#version 450
#include "dos.glsl"
void main() {}
