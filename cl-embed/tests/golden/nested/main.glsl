#version 450
// nested includes
#include "a.glsl"
void main() { b(); }
