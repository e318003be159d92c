#version 450
/* not an include:
#include "missing.glsl"
*/
// #include "missing2.glsl"
#include "real.glsl" // a trailing comment
void main() {}
