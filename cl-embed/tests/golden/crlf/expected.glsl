#version 450
#extension GL_GOOGLE_cpp_style_line_directive : enable
#line 2 "main.glsl"
#line 1 "dos.glsl"
// dos line ends
float dos() { return 3.0; }
#line 3 "main.glsl"
void main() {}
