#extension GL_ARB_gpu_shader_int64 : enable
#ifdef USE_F64
#extension GL_ARB_gpu_shader_fp64 : enable
#endif
int64_t big;
