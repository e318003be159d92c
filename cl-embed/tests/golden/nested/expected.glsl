#version 450
#extension GL_GOOGLE_cpp_style_line_directive : enable
#line 2 "main.glsl"
// nested includes
#line 1 "a.glsl"
float a() { return 1.0; }
#line 1 "sub/b.glsl"
// b
float b() { return 2.0; }
#line 3 "a.glsl"
float a2() { return a(); }
#line 4 "main.glsl"
void main() { b(); }
