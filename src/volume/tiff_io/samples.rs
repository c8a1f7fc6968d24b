//! Stored samples into the volume's: packed bit depths unpacked, the file's byte order made
//! native, the predictors undone, float16 widened to `f32`.
//!
//! The order is tifffile's (and libtiff's): unpack each row into its container (the smallest
//! of 1, 2, 4, 8 bytes that holds a sample), undo the horizontal predictor in that container's
//! wrapping arithmetic (on a float's bit pattern), then widen float16. The floating-point
//! predictor works on the stored bytes of a whole row (its samples' bytes are stored as byte
//! planes, most significant first) and comes first.

use super::bytes::Header;
use super::coding::SampleFormat;
use super::page::PageInfo;

/// How the stored samples of one page's chunks turn into the volume's.
#[derive(Clone, Copy, Debug)]
pub struct RowFormat {
    /// Bits of one stored sample.
    bits: u16,
    /// Bytes of the container a sample is unpacked into: 1, 2, 4 or 8.
    container: usize,
    /// Float16 samples, widened to `f32` after the predictor.
    float16: bool,
    /// Samples per pixel in one chunk.
    spp: usize,
    /// The file's byte order differs from ours.
    swap: bool,
    predictor: u16,
}

impl RowFormat {
    /// The format of `page` of a file with `header`'s byte order.
    pub fn of(page: &PageInfo, header: Header) -> Self {
        let container = match page.bits {
            0..=8 => 1,
            9..=16 => 2,
            17..=32 => 4,
            _ => 8,
        };
        Self {
            bits: page.bits,
            container,
            float16: page.format == SampleFormat::Float && page.bits == 16,
            spp: page.chunk_samples(),
            swap: header.big_endian != cfg!(target_endian = "big"),
            predictor: page.predictor,
        }
    }

    /// Bytes of one sample in the volume.
    pub fn out_bytes(&self) -> usize {
        if self.float16 { 4 } else { self.container }
    }

    /// Stored rows are the volume's rows once fixed in place ([`Self::fix_in_place`]): whole
    /// bytes per sample, no widening.
    pub fn in_place(&self) -> bool {
        usize::from(self.bits) == 8 * self.container && !self.float16
    }

    /// Fix a stored row of whole-byte samples in place (see [`Self::in_place`]): byte order
    /// and predictor. `tmp` is scratch.
    pub fn fix_in_place(&self, row: &mut [u8], tmp: &mut Vec<u8>) {
        debug_assert!(self.in_place());
        if self.predictor == 3 {
            tmp.clear();
            tmp.extend_from_slice(row);
            self.float_predictor(tmp, row);
            return;
        }
        if self.swap && self.container > 1 {
            for s in row.chunks_exact_mut(self.container) {
                s.reverse();
            }
        }
        if self.predictor == 2 {
            self.horizontal(row);
        }
    }

    /// Convert the stored row `stored` (of the chunk's full width) into `dst`: its first
    /// `dst.len() / (out_bytes · spp)` pixels as the volume stores them. `stored` may be
    /// changed (the floating-point predictor works in it); `tmp` is scratch.
    pub fn convert(&self, stored: &mut [u8], dst: &mut [u8], tmp: &mut Vec<u8>) {
        let n = dst.len() / self.out_bytes();
        if self.predictor == 3 {
            // The whole row is needed to undo the byte planes; keep the first `n` samples.
            tmp.clear();
            tmp.resize(stored.len() / self.container * self.container, 0);
            self.float_predictor(stored, tmp);
            self.widen(&tmp[..n * self.container], dst);
            return;
        }
        if self.float16 {
            tmp.clear();
            tmp.resize(n * 2, 0);
            self.unpack(stored, tmp);
            if self.predictor == 2 {
                self.horizontal(tmp);
            }
            self.widen(tmp, dst);
            return;
        }
        self.unpack(stored, dst);
        if self.predictor == 2 {
            self.horizontal(dst);
        }
    }

    /// Unpack the first `dst.len() / container` samples of `stored` into native containers.
    fn unpack(&self, stored: &[u8], dst: &mut [u8]) {
        let w = self.container;
        if usize::from(self.bits) == 8 * w {
            let src = &stored[..dst.len()];
            if self.swap && w > 1 {
                for (d, s) in dst.chunks_exact_mut(w).zip(src.chunks_exact(w)) {
                    for (k, b) in d.iter_mut().enumerate() {
                        *b = s[w - 1 - k];
                    }
                }
            } else {
                dst.copy_from_slice(src);
            }
            return;
        }
        // A bit stream, most significant bit first, whatever the byte order.
        let bits = u32::from(self.bits);
        let mask = (1u64 << bits) - 1;
        let (mut acc, mut have, mut at) = (0u64, 0u32, 0usize);
        for d in dst.chunks_exact_mut(w) {
            while have < bits {
                acc = (acc << 8) | u64::from(stored.get(at).copied().unwrap_or(0));
                at += 1;
                have += 8;
            }
            have -= bits;
            let v = (acc >> have) & mask;
            acc &= (1u64 << have) - 1;
            match w {
                1 => d[0] = v as u8,
                2 => d.copy_from_slice(&(v as u16).to_ne_bytes()),
                _ => d.copy_from_slice(&(v as u32).to_ne_bytes()),
            }
        }
    }

    /// Undo the horizontal predictor: each sample adds the one `spp` before it, wrapping in
    /// the container's width.
    fn horizontal(&self, row: &mut [u8]) {
        macro_rules! accumulate {
            ($t:ty) => {{
                const W: usize = std::mem::size_of::<$t>();
                let step = self.spp * W;
                for i in (step..row.len() / W * W).step_by(W) {
                    let prev = <$t>::from_ne_bytes(
                        row[i - step..i - step + W].try_into().unwrap_or([0; W]),
                    );
                    let cur = <$t>::from_ne_bytes(row[i..i + W].try_into().unwrap_or([0; W]));
                    row[i..i + W].copy_from_slice(&cur.wrapping_add(prev).to_ne_bytes());
                }
            }};
        }
        match self.container {
            1 => accumulate!(u8),
            2 => accumulate!(u16),
            4 => accumulate!(u32),
            _ => accumulate!(u64),
        }
    }

    /// Undo the floating-point predictor of one row: byte differences over the row (stride
    /// `spp`), then each sample's bytes gathered from the byte planes (most significant first)
    /// into native order in `dst`.
    fn float_predictor(&self, stored: &mut [u8], dst: &mut [u8]) {
        let w = self.container;
        let n = stored.len() / w;
        let stored = &mut stored[..n * w];
        for i in self.spp..stored.len() {
            stored[i] = stored[i].wrapping_add(stored[i - self.spp]);
        }
        for (i, d) in dst.chunks_exact_mut(w).take(n).enumerate() {
            for (k, b) in d.iter_mut().enumerate() {
                // Byte k of the native sample: big-endian byte k, or w−1−k on little-endian.
                let be_k = if cfg!(target_endian = "big") {
                    k
                } else {
                    w - 1 - k
                };
                *b = stored[be_k * n + i];
            }
        }
    }

    /// Native containers into the volume's samples: float16 bits to `f32`, others copied.
    fn widen(&self, src: &[u8], dst: &mut [u8]) {
        if !self.float16 {
            dst.copy_from_slice(&src[..dst.len()]);
            return;
        }
        for (d, s) in dst.chunks_exact_mut(4).zip(src.chunks_exact(2)) {
            let h = half::f16::from_bits(u16::from_ne_bytes([s[0], s[1]]));
            d.copy_from_slice(&h.to_f32().to_ne_bytes());
        }
    }
}
