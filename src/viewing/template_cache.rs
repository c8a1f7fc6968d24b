//! The view's template of `template` viewing, cached per thread (see [`super::template`]).

/// The view's template (the paper's template-based viewing): the integer in-plane offsets
/// `round(m·Δq_{a,b})` of plane `m` from a ray's first plane, shared by every ray of one
/// direction. Cached per thread in [`Scratch`](super::integrator::Scratch) (two entries: the direct and the mirrored view).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TemplateCache {
    entries: Vec<(TemplateKey, Vec<[isize; 2]>)>,
}

/// What a template depends on: the per-plane in-plane growth (bit patterns), exactly.
type TemplateKey = [u64; 2];

impl TemplateCache {
    /// The template of per-plane growth `duv`, at least `len` planes long.
    #[inline]
    pub(super) fn get(&mut self, duv: [f64; 2], len: usize) -> &[[isize; 2]] {
        let key = duv.map(f64::to_bits);
        let pos = match self.entries.iter().position(|(k, _)| *k == key) {
            Some(i) => i,
            None => {
                if self.entries.len() >= 2 {
                    self.entries.remove(0);
                }
                self.entries.push((key, Vec::new()));
                self.entries.len() - 1
            }
        };
        let offsets = &mut self.entries[pos].1;
        while offsets.len() < len {
            let m = offsets.len() as f64;
            offsets.push([(m * duv[0]).round() as isize, (m * duv[1]).round() as isize]);
        }
        offsets
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn template_offsets_are_the_rounded_growth() {
        let mut cache = TemplateCache::default();
        let t = cache.get([0.3, -0.6], 5).to_vec();
        assert_eq!(t, vec![[0, 0], [0, -1], [1, -1], [1, -2], [1, -2]]);
        // A second direction keeps the first cached.
        let _ = cache.get([0.1, 0.1], 3);
        assert_eq!(cache.get([0.3, -0.6], 5), t.as_slice());
        assert_eq!(cache.entries.len(), 2);
    }
}
