#version 450
#extension GL_GOOGLE_cpp_style_line_directive : enable
#line 2 "main.glsl"
#ifndef CL_EMBED_ONCE_933721A5B7E5C17A
#define CL_EMBED_ONCE_933721A5B7E5C17A
#line 1 "once.glsl"

const float ONCE = 1.0;
#endif
#line 3 "main.glsl"
#line 1 "guard.glsl"
// a classic guard
#ifndef GUARD_GLSL
#define GUARD_GLSL
const float GUARDED = 2.0;
#endif // GUARD_GLSL
#line 4 "main.glsl"
#line 1 "plain.glsl"
// included twice on purpose (X-macro style)
ITEM(__LINE__)
#line 5 "main.glsl"
#line 6 "main.glsl"
#line 7 "main.glsl"
#line 1 "plain.glsl"
// included twice on purpose (X-macro style)
ITEM(__LINE__)
#line 8 "main.glsl"
void main() {}
