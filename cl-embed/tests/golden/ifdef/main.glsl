#version 450
#ifdef USE_F64
#include "once.glsl"
#define T double
#else
#include "once.glsl"
#define T float
#endif
#include "once.glsl"
void main() {}
