//! Gymnasium's CartPole-v1 (gymnasium 1.4.0 `classic_control/cartpole.py`):
//! the same constants, the same explicit-Euler update in the same operation
//! order (so results match to rounding), the same termination thresholds,
//! reward 1 per step including the terminating one, and the `TimeLimit`
//! truncation at 500 steps. Observations are the f64 state rounded to f32,
//! as Gymnasium returns `np.array(state, dtype=float32)`.

use super::{
    discrete_action, Action, Env, EnvError, EnvOptions, EnvRng, Space, StateReader, StateWriter,
    Step, StreamValue,
};
use crate::schema::{self, Schema};

const GRAVITY: f64 = 9.8;
const MASSCART: f64 = 1.0;
const MASSPOLE: f64 = 0.1;
const TOTAL_MASS: f64 = MASSPOLE + MASSCART;
const LENGTH: f64 = 0.5; // half the pole's length
const POLEMASS_LENGTH: f64 = MASSPOLE * LENGTH;
const FORCE_MAG: f64 = 10.0;
const TAU: f64 = 0.02;
const X_THRESHOLD: f64 = 2.4;
/// The layout of [`Env::save_state`]'s fields.
const STATE_VERSION: u32 = 1;

/// 12 degrees, computed as Gymnasium does (`12 * 2 * math.pi / 360`).
fn theta_threshold() -> f64 {
    12.0 * 2.0 * std::f64::consts::PI / 360.0
}

pub struct CartPole {
    state: [f64; 4],
    rng: EnvRng,
    steps: usize,
    max_steps: usize,
    noise: f64,
    /// True between reset and the end of an episode.
    live: bool,
}

impl CartPole {
    pub const ID: &'static str = "cartpole";

    pub fn new(opts: &EnvOptions) -> Result<Self, EnvError> {
        opts.only(Self::ID, &["max_episode_steps", "reset_noise"])?;
        let noise = opts.reset_noise.unwrap_or(0.05);
        if !(noise.is_finite() && noise >= 0.0) {
            return Err(EnvError::InvalidOption {
                id: Self::ID.into(),
                option: "reset_noise",
                message: format!("{noise} is not a finite non-negative scale"),
            });
        }
        Ok(CartPole {
            state: [0.0; 4],
            rng: EnvRng::new(0),
            steps: 0,
            max_steps: opts.max_episode_steps.unwrap_or(500),
            noise,
            live: false,
        })
    }

    /// The full-precision state `(x, x_dot, theta, theta_dot)`.
    pub fn state(&self) -> [f64; 4] {
        self.state
    }

    /// Starts an episode from a given state (for parity tests against
    /// Gymnasium, whose reset draws from PCG64).
    pub fn reset_to(&mut self, state: [f64; 4]) -> Vec<f64> {
        self.state = state;
        self.steps = 0;
        self.live = true;
        self.obs()
    }

    fn obs(&self) -> Vec<f64> {
        self.state.iter().map(|&v| v as f32 as f64).collect()
    }
}

impl Env for CartPole {
    fn id(&self) -> &str {
        Self::ID
    }
    fn schema(&self) -> Schema {
        schema::builtins::cartpole()
    }
    fn action_space(&self) -> Space {
        Space::Discrete {
            names: vec!["LEFT".into(), "RIGHT".into()],
        }
    }
    fn observation_space(&self) -> Space {
        let t2 = (theta_threshold() * 2.0) as f32 as f64;
        Space::Box {
            low: vec![
                -X_THRESHOLD * 2.0,
                f64::NEG_INFINITY,
                -t2,
                f64::NEG_INFINITY,
            ],
            high: vec![X_THRESHOLD * 2.0, f64::INFINITY, t2, f64::INFINITY],
        }
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>, EnvError> {
        if let Some(s) = seed {
            self.rng = EnvRng::new(s);
        }
        let mut s = [0.0; 4];
        for v in &mut s {
            *v = self.rng.uniform(-self.noise, self.noise);
        }
        Ok(self.reset_to(s))
    }

    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        super::ensure_live(self.live, Self::ID)?;
        let a = discrete_action(Self::ID, action, 2)?;
        let [x, x_dot, theta, theta_dot] = self.state;
        let force = if a == 1 { FORCE_MAG } else { -FORCE_MAG };
        let costheta = theta.cos();
        let sintheta = theta.sin();
        // Same association as the Python source, for identical rounding.
        let temp = (force + POLEMASS_LENGTH * (theta_dot * theta_dot) * sintheta) / TOTAL_MASS;
        let thetaacc = (GRAVITY * sintheta - costheta * temp)
            / (LENGTH * (4.0 / 3.0 - MASSPOLE * (costheta * costheta) / TOTAL_MASS));
        let xacc = temp - POLEMASS_LENGTH * thetaacc * costheta / TOTAL_MASS;
        self.state = [
            x + TAU * x_dot,
            x_dot + TAU * xacc,
            theta + TAU * theta_dot,
            theta_dot + TAU * thetaacc,
        ];
        let [x, _, theta, _] = self.state;
        let th = theta_threshold();
        // Written as Gymnasium's comparisons (not `!range.contains`), which
        // differ only for NaN: keep Python's semantics.
        #[allow(clippy::manual_range_contains)]
        let terminated = x < -X_THRESHOLD || x > X_THRESHOLD || theta < -th || theta > th;
        self.steps += 1;
        // TimeLimit sets truncated on the last step whether or not it also terminated.
        let truncated = self.steps >= self.max_steps;
        self.live = !(terminated || truncated);
        Ok(Step {
            obs: self.obs(),
            reward: 1.0,
            terminated,
            truncated,
            info: vec![
                ("x", StreamValue::Number(x)),
                ("theta", StreamValue::Number(theta)),
            ],
        })
    }

    fn frame(&mut self) -> Option<Result<crate::render::Frame, EnvError>> {
        let [x, _, theta, _] = self.state;
        Some(Ok(crate::render::testbeds::cartpole(x, theta, X_THRESHOLD)))
    }

    fn save_state(&self) -> Option<Vec<u8>> {
        let mut w = StateWriter::new(Self::ID, STATE_VERSION);
        w.settings(self.max_steps, self.noise);
        w.f64s(&self.state).usize(self.steps);
        w.rng(&self.rng).bool(self.live);
        Some(w.finish())
    }

    fn load_state(&mut self, state: &[u8]) -> Result<(), EnvError> {
        let mut r = StateReader::open(state, Self::ID, STATE_VERSION)?;
        r.settings(self.max_steps, self.noise)?;
        let (s, steps) = (r.f64_array::<4>("state entries")?, r.usize()?);
        let (rng, live) = (r.rng()?, r.bool()?);
        r.finish()?;
        (self.state, self.steps, self.rng, self.live) = (s, steps, rng, live);
        Ok(())
    }
}
