#version 450
#extension GL_GOOGLE_cpp_style_line_directive : enable
#line 2 "main.glsl"
/* not an include:
#include "missing.glsl"
*/
// #include "missing2.glsl"
#line 1 "real.glsl"
float real() { return 6.0; }
#line 7 "main.glsl"
void main() {}
