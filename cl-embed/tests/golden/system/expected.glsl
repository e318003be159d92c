#version 450
#extension GL_GOOGLE_cpp_style_line_directive : enable
#line 2 "main.glsl"
#line 1 "include/lib.glsl"
float lib() { return 4.0; }
#line 3 "main.glsl"
#line 1 "include/lib2.glsl"
float lib2() { return 5.0; }
#line 4 "main.glsl"
void main() {}
