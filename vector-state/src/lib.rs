//! Clearing the upper halves of the x86 vector registers after a model has run.
//!
//! tract's matrix kernels on x86-64 use AVX2 and AVX-512 and return with the upper halves of the
//! vector registers in use ("dirty"). tend itself is built for baseline x86-64, so its own
//! arithmetic is SSE; on Intel cores every SSE instruction that runs while the upper state is
//! dirty pays for it. Measured on this project's 2-vCPU Intel Xeon (Sapphire Rapids): scoring
//! the 3125 anchors after a SiamRPN search took 1.7 ms with the state dirty and 0.08 ms after
//! `vzeroupper`. [`clear_upper_vector_state`] is that instruction, called after every tract run
//! in `siamese-tracker` and `hmi-reader`; it is its own crate because those two share nothing
//! else.
#![warn(missing_docs)]

/// Issues `vzeroupper` on x86-64 CPUs that have AVX (checked at run time, once); elsewhere it
/// does nothing. Call it after tract has run and before the caller's own arithmetic.
#[inline]
pub fn clear_upper_vector_state() {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: `zero_upper` needs AVX, which was detected just above.
        #[allow(unsafe_code)]
        unsafe {
            zero_upper();
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn zero_upper() {
    // The intrinsic, not an `asm!` block, so that the compiler knows which registers it
    // changes (the upper halves only; the 128-bit values that SSE code holds stay).
    std::arch::x86_64::_mm256_zeroupper();
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values held in vector registers across the call survive it: a sum computed with the
    /// call between its halves equals the sum computed without it.
    #[test]
    fn values_live_across_the_call_are_kept() {
        let v: Vec<f32> = (0..4096).map(|i| (i as f32 * 0.37).sin()).collect();
        let whole: f32 = v.iter().sum();
        let (a, b) = v.split_at(1500);
        let first: f32 = std::hint::black_box(a).iter().sum();
        clear_upper_vector_state();
        let second: f32 = std::hint::black_box(b).iter().sum();
        let mut sums = [0f32; 4];
        for (i, x) in v.iter().enumerate() {
            sums[i % 4] += x;
            if i == 2000 {
                clear_upper_vector_state();
            }
        }
        assert!(
            (first + second - whole).abs() < 1e-3,
            "{first} + {second} against {whole}"
        );
        let lanes: f32 = sums.iter().sum();
        assert!((lanes - whole).abs() < 1e-3, "{lanes} against {whole}");
    }
}
