#version 450
#include "once.glsl"
#include "guard.glsl"
#include "plain.glsl"
#include "once.glsl"
#include "guard.glsl"
#include "plain.glsl"
void main() {}
