//! Run-time choice of the widest vector ISA for the element-wise loops of the hot path.
//!
//! The crate is built for baseline x86-64 (SSE2) so that one binary runs everywhere;
//! [`multiversion!`] compiles a loop three times (AVX-512F, AVX2, baseline) and picks the
//! widest the CPU has at run time, as faer does for its GEMM kernels. The loops must not
//! depend on the vector width for their rounding: Rust never contracts `a * b + c` into an
//! FMA and `sqrt` and `/` are correctly rounded at every width, so all three versions give
//! bit-identical results and a run is reproducible across CPUs.

/// `multiversion! { pub(crate) fn name(args) { body } }`: `body` compiled for AVX-512F,
/// AVX2 and the baseline, dispatched on the CPU at each call (a cached feature test).
macro_rules! multiversion {
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $body:block) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) {
            #[inline(always)]
            fn kernel($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                fn avx512($($arg: $ty),*) {
                    kernel($($arg),*)
                }
                #[target_feature(enable = "avx2")]
                fn avx2($($arg: $ty),*) {
                    kernel($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU supports AVX-512F (checked just above).
                    return unsafe { avx512($($arg),*) };
                }
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU supports AVX2 (checked just above).
                    return unsafe { avx2($($arg),*) };
                }
            }
            kernel($($arg),*)
        }
    };
}

pub(crate) use multiversion;
