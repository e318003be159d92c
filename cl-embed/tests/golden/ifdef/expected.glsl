#version 450
#extension GL_GOOGLE_cpp_style_line_directive : enable
#line 2 "main.glsl"
#ifdef USE_F64
#ifndef CL_EMBED_ONCE_933721A5B7E5C17A
#define CL_EMBED_ONCE_933721A5B7E5C17A
#line 1 "once.glsl"

const int ONCE = 1;
#endif
#line 4 "main.glsl"
#define T double
#else
#ifndef CL_EMBED_ONCE_933721A5B7E5C17A
#define CL_EMBED_ONCE_933721A5B7E5C17A
#line 1 "once.glsl"

const int ONCE = 1;
#endif
#line 7 "main.glsl"
#define T float
#endif
#ifndef CL_EMBED_ONCE_933721A5B7E5C17A
#define CL_EMBED_ONCE_933721A5B7E5C17A
#line 1 "once.glsl"

const int ONCE = 1;
#endif
#line 10 "main.glsl"
void main() {}
