//! FNV-1a, 64 bits: the one hash of what must hash the same across processes, builds and
//! machines (std's hasher does not promise to): checkpoints' fingerprints of a run, an
//! experiment's identity, a teacher's seed from its name.

/// An FNV-1a 64 hash being fed: `Fnv::new().bytes(b).finish()` is [`fnv1a`]`(b)`.
#[derive(Debug, Clone, Copy)]
pub struct Fnv(u64);

impl Default for Fnv {
    fn default() -> Self {
        Fnv::new()
    }
}

impl Fnv {
    pub const fn new() -> Fnv {
        Fnv(0xcbf2_9ce4_8422_2325)
    }

    pub fn bytes(mut self, b: &[u8]) -> Fnv {
        for &x in b {
            self.0 ^= u64::from(x);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
        self
    }

    /// `v`'s 8 bytes, little endian.
    pub fn u64(self, v: u64) -> Fnv {
        self.bytes(&v.to_le_bytes())
    }

    /// `v`'s length, then each value's bits.
    pub fn f64s(self, v: &[f64]) -> Fnv {
        v.iter()
            .fold(self.u64(v.len() as u64), |h, x| h.u64(x.to_bits()))
    }

    pub fn finish(self) -> u64 {
        self.0
    }
}

/// The FNV-1a 64 hash of `bytes`.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    Fnv::new().bytes(bytes).finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The published FNV-1a 64 test vectors: a fingerprint written by one version is the next's.
    #[test]
    fn the_published_values() {
        assert_eq!(fnv1a(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a(b"foobar"), 0x8594_4171_f739_67e8);
        assert_eq!(Fnv::new().u64(1).finish(), fnv1a(&[1, 0, 0, 0, 0, 0, 0, 0]));
    }
}
