//! Software prefetch: a hint that a value will soon be read, so its cache line is fetched
//! while the CPU works on what it has.
//!
//! A view ray reads a few new cache lines per sample, scattered through the volume (planes
//! lie a row or a slice apart). Rays that are not neighbours share none of them — the
//! refiner's batches are such rays — so each sample waited for memory: in a profile of the
//! bilinear walk two thirds of the time sat on the first load of a sample. Asking for the
//! lines a few planes ahead lets those loads overlap.

/// Hint that `slice[index]` will be read soon (nothing when `index` is out of range).
#[inline(always)]
pub fn prefetch<T>(slice: &[T], index: usize) {
    #[cfg(target_arch = "x86_64")]
    if let Some(x) = slice.get(index) {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        // SAFETY: `x` is a valid reference; a prefetch only hints the cache, it reads and
        // writes nothing the program sees and cannot fault.
        #[expect(unsafe_code, reason = "_mm_prefetch is a target-feature intrinsic")]
        unsafe {
            _mm_prefetch::<_MM_HINT_T0>(std::ptr::from_ref(x).cast());
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (slice, index);
}
