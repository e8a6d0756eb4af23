//! Seeded randomness shared by the envs and the trainer: labelled ChaCha8
//! streams derived from a run's seed, and the uniform and normal draws made
//! from them. One definition of each, so that every stage draws the same
//! numbers from the same stream (results depend on it bit for bit).

use rand::rngs::ChaCha8Rng;
use rand::{Rng, SeedableRng};

/// Uniform in `[0, 1)` with 53 random bits (an f64's mantissa).
pub fn unit_f64<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Uniform in `[0, 1)` with 24 random bits (an f32's mantissa).
pub fn unit_f32<R: Rng + ?Sized>(rng: &mut R) -> f32 {
    (rng.next_u32() >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

/// A standard normal draw (Box–Muller; the first uniform is in `(0, 1]`
/// so its logarithm is finite).
pub fn normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    let u1 = ((rng.next_u64() >> 11) as f64 + 1.0) * (1.0 / ((1u64 << 53) as f64 + 1.0));
    let u2 = unit_f64(rng);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The registry of stream labels: the first label that [`rng_for`] mixes
/// into a run's seed, one named constant per purpose. Determinism across
/// MPI ranks rests on every rank drawing the same stream for the same
/// purpose, so a label is never reused and never written as a bare number
/// at its use (the test below checks they are distinct).
pub mod stream {
    /// An agent's initial networks (`rng_for(seed, &[AGENT_INIT, j])`).
    pub const AGENT_INIT: u64 = 1;
    /// Agent `j`'s actions and updates in round `i` (`[AGENT_ROUND, j, i]`).
    pub const AGENT_ROUND: u64 = 2;
    /// Agent `j`'s archive evaluation at step `s` (`[EVALUATION, j, s]`).
    pub const EVALUATION: u64 = 3;
    /// PBT's exploit draws at round `i` (`[PBT_EXPLOIT, i]`).
    pub const PBT_EXPLOIT: u64 = 4;
    /// The shell a rank builds to hold guidance's frozen copy of the best
    /// agent (`[GUIDE_SHELL, rank]`); its initial values are overwritten.
    pub const GUIDE_SHELL: u64 = 6;
    /// DvD's probe picks of agent `j` in round `i` (`[DVD_PICKS, j, i]`).
    pub const DVD_PICKS: u64 = 12;
    /// A CVT archive's centroids (`[QD_CVT]`).
    pub const QD_CVT: u64 = 0x9d_0001;
    /// EDO-CS's perturbation of agent `j` in generation `g` (`[EDO_CS_NOISE, g, j]`).
    pub const EDO_CS_NOISE: u64 = 0xed0_0001;
    /// EDO-CS's k-means start in generation `g` (`[EDO_CS_SELECT, g]`).
    pub const EDO_CS_SELECT: u64 = 0xed0_0002;
    /// QD-PG's shared critics and greedy actors (`[QD_PG_INIT]`).
    pub const QD_PG_INIT: u64 = 0x9d_9001;
    /// QD-PG's critic step `t`: the mini-batch and smoothing noise
    /// (`[QD_PG_CRITIC, t]`).
    pub const QD_PG_CRITIC: u64 = 0x9d_9002;
    /// QD-PG's parents of generation `g` (`[QD_PG_SELECT, g]`).
    pub const QD_PG_SELECT: u64 = 0x9d_9003;
    /// QD-PG's policy-gradient batches for offspring `j` of generation `g`
    /// (`[QD_PG_VARY, g, j]`).
    pub const QD_PG_VARY: u64 = 0x9d_9004;
    /// TD3's networks of the agent whose own seed it is (`[TD3_INIT, index]`).
    pub const TD3_INIT: u64 = 0x7d3_0000;
    /// TD3's exploration noise at its step `t` (`[TD3_ACT, index, t]`).
    pub const TD3_ACT: u64 = 0x7d3_0001;
    /// TD3's mini-batch and target noise at update `u` (`[TD3_UPDATE, index, u]`).
    pub const TD3_UPDATE: u64 = 0x7d3_0002;
    /// `qsd rollout --policy` and `qsd cross-eval`: the policy's samples.
    pub const PLAY: u64 = 0x9011C7;
    /// `qsd rollout --random`: XORed into `--seed` for the env-side action
    /// sampler (`env::EnvRng`, one seed, not a stream).
    pub const RANDOM_ACTIONS: u64 = 0x5EED_AC71_0000_0000;

    /// Every label, for the distinctness test and for readers.
    pub const ALL: [(&str, u64); 18] = [
        ("AGENT_INIT", AGENT_INIT),
        ("AGENT_ROUND", AGENT_ROUND),
        ("EVALUATION", EVALUATION),
        ("PBT_EXPLOIT", PBT_EXPLOIT),
        ("GUIDE_SHELL", GUIDE_SHELL),
        ("DVD_PICKS", DVD_PICKS),
        ("QD_CVT", QD_CVT),
        ("EDO_CS_NOISE", EDO_CS_NOISE),
        ("EDO_CS_SELECT", EDO_CS_SELECT),
        ("QD_PG_INIT", QD_PG_INIT),
        ("QD_PG_CRITIC", QD_PG_CRITIC),
        ("QD_PG_SELECT", QD_PG_SELECT),
        ("QD_PG_VARY", QD_PG_VARY),
        ("TD3_INIT", TD3_INIT),
        ("TD3_ACT", TD3_ACT),
        ("TD3_UPDATE", TD3_UPDATE),
        ("PLAY", PLAY),
        ("RANDOM_ACTIONS", RANDOM_ACTIONS),
    ];
}

/// Env seeds, derived with [`splitmix`] rather than a stream (an env takes
/// one `u64`): agent `j`'s training env `k` after the (re)start at round
/// `epoch`, and agent `j`'s archive evaluation at `step`.
pub mod env_seed {
    use super::splitmix;

    pub fn training(seed: u64, agent: usize, env: usize, epoch: u64) -> u64 {
        splitmix(seed ^ ((agent as u64) << 40 ^ (env as u64) << 20 ^ epoch))
    }

    /// Salt that keeps evaluation seeds apart from training seeds.
    const EVALUATION_SALT: u64 = 0xE7A1;

    pub fn evaluation(seed: u64, agent: usize, step: u64) -> u64 {
        splitmix(seed ^ EVALUATION_SALT ^ (agent as u64) << 32 ^ step)
    }
}

/// A deterministic RNG for a purpose: the run seed mixed with stream labels.
pub fn rng_for(seed: u64, labels: &[u64]) -> ChaCha8Rng {
    let mut x = seed ^ 0x9E37_79B9_7F4A_7C15;
    for &l in labels {
        x = splitmix(x ^ splitmix(l.wrapping_add(0x632B_E59B_D9B4_E019)));
    }
    ChaCha8Rng::seed_from_u64(x)
}

/// SplitMix64's finalizer.
pub fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stream_labels_are_distinct() {
        let mut seen = std::collections::HashMap::new();
        for (name, label) in stream::ALL {
            if let Some(other) = seen.insert(label, name) {
                panic!("streams {other} and {name} share the label {label:#x}");
            }
        }
    }

    #[test]
    fn uniforms_stay_in_the_unit_interval_and_follow_the_stream() {
        let mut a = rng_for(3, &[1, 2]);
        let mut b = rng_for(3, &[1, 2]);
        for _ in 0..1000 {
            let (x, y) = (unit_f64(&mut a), unit_f64(&mut b));
            assert_eq!(x, y);
            assert!((0.0..1.0).contains(&x));
            let f = unit_f32(&mut a);
            assert_eq!(f, unit_f32(&mut b));
            assert!((0.0..1.0).contains(&f));
        }
        assert_ne!(
            unit_f64(&mut rng_for(3, &[1])),
            unit_f64(&mut rng_for(3, &[2]))
        );
    }

    #[test]
    fn normal_draws_have_unit_moments() {
        let mut rng = rng_for(9, &[]);
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|_| normal(&mut rng)).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        // 5 standard errors.
        assert!(mean.abs() < 5.0 / (n as f64).sqrt(), "{mean}");
        assert!((var - 1.0).abs() < 5.0 * (2.0 / n as f64).sqrt(), "{var}");
        assert!(xs.iter().all(|x| x.is_finite()));
    }
}
