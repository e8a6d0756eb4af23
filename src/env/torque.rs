//! `testbed/torque`: a continuous-action testbed with several equally good
//! torque styles, for continuous BDs (`mean(action)`) without MuJoCo.
//!
//! Three motors drive one body. The drive is the *sum* of the torques, the
//! speed follows it with a first-order lag, and the reward only asks for
//! speed 1: `v' = v + 0.1 (Σa − v)`, `x' = x + 0.1 v'`,
//! `r = 1 − min(|v' − 1|, 2)`. Every torque mix with `Σa = 1` — one motor
//! at full torque, all three at 1/3, two pushing and one braking — gives the
//! same speeds and so exactly the same return, with clearly different
//! per-motor mean torques. There is deliberately no control cost: it would
//! prefer the even split and break the tie. Episodes last 100 steps.
//!
//! Actions are clipped to [-1, 1] (as MuJoCo clamps `ctrl` to its
//! `ctrlrange`); a wrong length or a non-finite entry is an error.
//! Observation: `[v, t/100, previous action (3)]`, all in [-3, 3].

use super::{
    Action, Env, EnvError, EnvOptions, EnvRng, Space, StateReader, StateWriter, Step, StreamValue,
};
use crate::schema::{self, Schema};

pub const MOTORS: usize = crate::schema::builtins::TORQUE_MOTORS;
pub const EPISODE_STEPS: usize = 100;
pub const OBS_LEN: usize = crate::schema::builtins::TORQUE_OBS;
pub const TARGET_SPEED: f64 = 1.0;
const LAG: f64 = 0.1;
const DT: f64 = 0.1;
/// The layout of [`Env::save_state`]'s fields.
const STATE_VERSION: u32 = 1;

pub struct Torque {
    v: f64,
    x: f64,
    t: usize,
    prev: [f64; MOTORS],
    rng: EnvRng,
    noise: f64,
    max_steps: usize,
    live: bool,
}

impl Torque {
    pub const ID: &'static str = "testbed/torque";

    pub fn new(opts: &EnvOptions) -> Result<Self, EnvError> {
        opts.only(Self::ID, &["max_episode_steps", "reset_noise"])?;
        let noise = opts.reset_noise.unwrap_or(0.1);
        if !(noise.is_finite() && (0.0..=1.0).contains(&noise)) {
            return Err(EnvError::InvalidOption {
                id: Self::ID.into(),
                option: "reset_noise",
                message: format!("{noise} is not in [0, 1]"),
            });
        }
        Ok(Torque {
            v: 0.0,
            x: 0.0,
            t: 0,
            prev: [0.0; MOTORS],
            rng: EnvRng::new(0),
            noise,
            max_steps: opts.max_episode_steps.unwrap_or(EPISODE_STEPS),
            live: false,
        })
    }

    fn obs(&self) -> Vec<f64> {
        let mut o = vec![self.v, self.t as f64 / self.max_steps.max(1) as f64];
        o.extend(self.prev);
        o
    }
}

impl Env for Torque {
    fn id(&self) -> &str {
        Self::ID
    }
    fn schema(&self) -> Schema {
        schema::builtins::torque()
    }
    fn action_space(&self) -> Space {
        Space::Box {
            low: vec![-1.0; MOTORS],
            high: vec![1.0; MOTORS],
        }
    }
    fn observation_space(&self) -> Space {
        Space::Box {
            low: vec![-3.0; OBS_LEN],
            high: vec![3.0; OBS_LEN],
        }
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>, EnvError> {
        if let Some(s) = seed {
            self.rng = EnvRng::new(s);
        }
        self.v = self.rng.uniform(-self.noise, self.noise);
        self.x = 0.0;
        self.t = 0;
        self.prev = [0.0; MOTORS];
        self.live = true;
        Ok(self.obs())
    }

    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        super::ensure_live(self.live, Self::ID)?;
        let a = super::continuous_action(Self::ID, action, MOTORS)?;
        let mut drive = 0.0;
        for (p, &v) in self.prev.iter_mut().zip(a) {
            *p = v.clamp(-1.0, 1.0);
            drive += *p;
        }
        self.v += LAG * (drive - self.v);
        self.x += DT * self.v;
        self.t += 1;
        let reward = 1.0 - (self.v - TARGET_SPEED).abs().min(2.0);
        let truncated = self.t >= self.max_steps;
        self.live = !truncated;
        Ok(Step {
            obs: self.obs(),
            reward,
            terminated: false,
            truncated,
            info: vec![
                ("speed", StreamValue::Number(self.v)),
                ("x_position", StreamValue::Number(self.x)),
            ],
        })
    }

    fn frame(&mut self) -> Option<Result<crate::render::Frame, EnvError>> {
        // One lap of the track is what speed 1 covers in an episode.
        let lap = TARGET_SPEED * DT * EPISODE_STEPS as f64;
        let frame = crate::render::testbeds::torque(self.x, self.v, &self.prev, lap);
        Some(Ok(frame))
    }

    fn save_state(&self) -> Option<Vec<u8>> {
        let mut w = StateWriter::new(Self::ID, STATE_VERSION);
        w.settings(self.max_steps, self.noise);
        w.f64(self.v).f64(self.x).usize(self.t).f64s(&self.prev);
        w.rng(&self.rng).bool(self.live);
        Some(w.finish())
    }

    fn load_state(&mut self, state: &[u8]) -> Result<(), EnvError> {
        let mut r = StateReader::open(state, Self::ID, STATE_VERSION)?;
        r.settings(self.max_steps, self.noise)?;
        let (v, x, t) = (r.f64()?, r.f64()?, r.usize()?);
        let prev = r.f64_array::<MOTORS>("motors")?;
        if t > self.max_steps {
            return Err(r.invalid(format!("step {t}")));
        }
        let (rng, live) = (r.rng()?, r.bool()?);
        r.finish()?;
        (self.v, self.x, self.t, self.prev) = (v, x, t, prev);
        (self.rng, self.live) = (rng, live);
        Ok(())
    }
}
