#version 450
#extension GL_GOOGLE_cpp_style_line_directive : enable
#extension GL_EXT_scalar_block_layout : require
#extension GL_ARB_gpu_shader_int64 : enable
#line 2 "main.glsl"

#line 1 "ext.glsl"

#ifdef USE_F64
#extension GL_ARB_gpu_shader_fp64 : enable
#endif
int64_t big;
#line 4 "main.glsl"
void main() {}
