//! Transparent huge pages for the large buffers a volume lives in.
//!
//! A fresh allocation of tens of megabytes is mapped lazily by the kernel: the first write to
//! each 4 KiB page faults, and the kernel zeroes the page before the write goes on. Filling a
//! 64 MiB stack that way costs 16 384 faults, about as long as copying the data itself.
//! Asking for transparent huge pages on the buffer (`madvise(MADV_HUGEPAGE)`, which is what
//! numpy does for its large arrays, and hence tifffile) turns them into 32 faults of 2 MiB:
//! measured here, a parallel read of such a stack from the page cache went from ~3.0 to
//! ~5 GB/s. Only the volume's buffers get the advice: tried on the renderer's density, σ and
//! light grids, huge pages made a render of a 512×512×64×2 stack slower (each 2 MiB clear
//! evicts the cache the values then land in), and a plain copy of a light field into a fresh
//! huge-page buffer sometimes took 180 ms instead of 35. Where the kernel has THP off, or on other systems, this does nothing.

/// Size of a transparent huge page on x86-64 and aarch64 (4 KiB base pages).
#[cfg(target_os = "linux")]
const HUGE_PAGE_BYTES: usize = 2 << 20;

/// Advise the kernel to back the whole 2 MiB-aligned interior of `buf` with huge pages.
///
/// Call it on a fresh, untouched allocation (`vec![0; n]`, which glibc maps lazily for large
/// sizes): pages already faulted in stay as they are until the kernel collapses them.
pub fn advise<T>(buf: &mut [T]) {
    #[cfg(target_os = "linux")]
    {
        let start = buf.as_mut_ptr() as usize;
        let end = start + std::mem::size_of_val(buf);
        let (from, to) = (
            start.next_multiple_of(HUGE_PAGE_BYTES),
            end / HUGE_PAGE_BYTES * HUGE_PAGE_BYTES,
        );
        if to > from {
            // SAFETY: [from, to) is page-aligned and lies inside `buf`, which we borrow
            // mutably; MADV_HUGEPAGE only changes how the kernel backs these pages, never
            // their contents, so no reference into the buffer sees a difference. Failure
            // (THP unavailable) is harmless and ignored.
            #[expect(unsafe_code, reason = "madvise has no safe wrapper in std")]
            unsafe {
                libc::madvise(from as *mut libc::c_void, to - from, libc::MADV_HUGEPAGE);
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = buf;
}

#[cfg(test)]
mod tests {
    #[test]
    fn advised_buffer_keeps_its_contents() {
        let mut v: Vec<u16> = (0..(3 << 20)).map(|i| i as u16).collect();
        super::advise(&mut v);
        assert!(v.iter().enumerate().all(|(i, &x)| x == i as u16));
        let mut small = [1u8; 10];
        super::advise(&mut small);
        assert_eq!(small, [1; 10]);
    }
}
