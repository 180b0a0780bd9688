//! The random generator of every reproducible run, and its whole state, so that a checkpointed
//! run draws after its resume exactly what it would have drawn uninterrupted.

use rand::SeedableRng;
use serde::{Deserialize, Serialize};

/// The random generator used everywhere a run must be reproducible bit for bit from its seed.
pub type Rng = rand_chacha::ChaCha8Rng;

/// A generator seeded from a `u64`, the one way runs and tests make their generators.
pub fn seeded_rng(seed: u64) -> Rng {
    Rng::seed_from_u64(seed)
}

/// A ChaCha generator's whole state: seed, stream and position in the key stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RngState {
    seed: [u8; 32],
    stream: u64,
    word_pos: (u64, u64),
}

impl RngState {
    pub fn of(rng: &Rng) -> RngState {
        let pos = rng.get_word_pos();
        RngState {
            seed: rng.get_seed(),
            stream: rng.get_stream(),
            word_pos: ((pos >> 64) as u64, pos as u64),
        }
    }

    /// The generator again, at the same position: it draws what the saved one would have.
    pub fn to_rng(&self) -> Rng {
        let mut r = Rng::from_seed(self.seed);
        r.set_stream(self.stream);
        r.set_word_pos(((self.word_pos.0 as u128) << 64) | self.word_pos.1 as u128);
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng as _;

    #[test]
    fn a_restored_generator_draws_what_the_saved_one_would() {
        let mut a = seeded_rng(3);
        for _ in 0..77 {
            let _: f64 = a.random();
        }
        let _: u32 = a.random(); // an odd position within a block
        let mut b = RngState::of(&a).to_rng();
        for _ in 0..1000 {
            assert_eq!(a.random::<u64>(), b.random::<u64>());
        }
    }
}
