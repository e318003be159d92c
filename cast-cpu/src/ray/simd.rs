//! Which SIMD kernels this CPU runs: read by the frame loop (a tile row's
//! directions in lanes) and the packet caster (its 8-ray tests).

/// Whether the AVX2 kernel runs: the CPU has AVX2 and the environment
/// does not set `CAST_CPU_NO_SIMD` (which forces the portable kernel, for
/// tests and comparisons).
pub fn simd_avx2() -> bool {
    if std::env::var_os("CAST_CPU_NO_SIMD").is_some() {
        return false;
    }
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
