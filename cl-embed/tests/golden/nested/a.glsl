float a() { return 1.0; }
#include "sub/b.glsl"
float a2() { return a(); }
