// a classic guard
#ifndef GUARD_GLSL
#define GUARD_GLSL
const float GUARDED = 2.0;
#endif // GUARD_GLSL
