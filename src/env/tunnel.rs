//! `testbed/tunnel`: a diversity testbed in the spirit of MsPacMan's
//! wrap-around tunnel, small enough for PPO to learn in minutes on 2 cores.
//!
//! A 16×5 grid with a pellet on every cell. The middle row is a tunnel: moving
//! off its left end enters at the right end and back. The other rows have
//! walls at both ends, and the grid has walls above and below; bumping a wall
//! is a step in place. Entering a cell with a pellet eats it (+1); an eaten
//! pellet grows back 16 steps later (the tunnel's length). Episodes last 128
//! steps. So any walk that never stalls and never comes back to a cell within
//! 16 steps scores exactly 1 per step: always-LEFT and always-RIGHT through
//! the tunnel, snake tours through the rows, with or without FIRE (which only
//! shows: the FIRE actions move like their plain direction). Equal return,
//! clearly different behaviour — what QSD should find.
//!
//! Observation (11 values in [0, 1]): x/15, y/4, for each of left, right, up,
//! down whether the neighbour holds a pellet on arrival, whether it is a wall,
//! and t/128. The start column is uniform over the tunnel row (seeded).

use super::{
    discrete_action, Action, Env, EnvError, EnvOptions, EnvRng, Space, StateReader, StateWriter,
    Step, StreamValue,
};
use crate::schema::{self, Schema};

pub use crate::schema::builtins::{
    TUNNEL_ACTIONS as ACTIONS, TUNNEL_HEIGHT as HEIGHT, TUNNEL_WIDTH as WIDTH,
};
pub const TUNNEL_ROW: usize = 2;
/// Steps until an eaten pellet is back: one lap of the tunnel.
pub const REGROW: usize = WIDTH;
pub const EPISODE_STEPS: usize = 128;
pub const OBS_LEN: usize = crate::schema::builtins::TUNNEL_OBS;
/// The layout of [`Env::save_state`]'s fields.
const STATE_VERSION: u32 = 1;
/// `eaten_at`'s "never" in a saved state.
const NEVER: u64 = u64::MAX;

/// (dx, dy) of each action in `ACTIONS` order; y grows downward.
const MOVES: [(i64, i64); 10] = [
    (0, 0),
    (0, 0),
    (0, -1),
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 0),
    (-1, 0),
    (0, 1),
];

pub struct Tunnel {
    x: usize,
    y: usize,
    t: usize,
    /// When each cell's pellet was last eaten (`None`: never).
    eaten_at: Vec<Option<usize>>,
    rng: EnvRng,
    max_steps: usize,
    live: bool,
}

impl Tunnel {
    pub const ID: &'static str = "testbed/tunnel";

    pub fn new(opts: &EnvOptions) -> Result<Self, EnvError> {
        opts.only(Self::ID, &["max_episode_steps"])?;
        Ok(Tunnel {
            x: 0,
            y: TUNNEL_ROW,
            t: 0,
            eaten_at: vec![None; WIDTH * HEIGHT],
            rng: EnvRng::new(0),
            max_steps: opts.max_episode_steps.unwrap_or(EPISODE_STEPS),
            live: false,
        })
    }

    /// Where `action` leads from `(x, y)`, and whether it went through the tunnel.
    fn target(x: usize, y: usize, (dx, dy): (i64, i64)) -> (usize, usize, bool) {
        let ny = y as i64 + dy;
        if !(0..HEIGHT as i64).contains(&ny) {
            return (x, y, false);
        }
        let nx = x as i64 + dx;
        if (0..WIDTH as i64).contains(&nx) {
            (nx as usize, ny as usize, false)
        } else if y == TUNNEL_ROW {
            (nx.rem_euclid(WIDTH as i64) as usize, y, true)
        } else {
            (x, y, false)
        }
    }

    fn pellet_at(&self, x: usize, y: usize, time: usize) -> bool {
        match self.eaten_at[y * WIDTH + x] {
            None => true,
            Some(e) => time - e >= REGROW,
        }
    }

    fn obs(&self) -> Vec<f64> {
        let mut o = Vec::with_capacity(OBS_LEN);
        o.push(self.x as f64 / (WIDTH - 1) as f64);
        o.push(self.y as f64 / (HEIGHT - 1) as f64);
        // LEFT, RIGHT, UP, DOWN as in MOVES.
        let dirs = [MOVES[4], MOVES[3], MOVES[2], MOVES[5]];
        let mut walls = [0.0; 4];
        for (i, d) in dirs.into_iter().enumerate() {
            let (nx, ny, _) = Self::target(self.x, self.y, d);
            let blocked = (nx, ny) == (self.x, self.y);
            walls[i] = f64::from(u8::from(blocked));
            o.push(f64::from(u8::from(
                !blocked && self.pellet_at(nx, ny, self.t + 1),
            )));
        }
        o.extend(walls);
        o.push(self.t as f64 / self.max_steps.max(1) as f64);
        o
    }
}

impl Env for Tunnel {
    fn id(&self) -> &str {
        Self::ID
    }
    fn schema(&self) -> Schema {
        schema::builtins::tunnel()
    }
    fn action_space(&self) -> Space {
        Space::Discrete {
            names: ACTIONS.iter().map(|s| s.to_string()).collect(),
        }
    }
    fn observation_space(&self) -> Space {
        Space::Box {
            low: vec![0.0; OBS_LEN],
            high: vec![1.0; OBS_LEN],
        }
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>, EnvError> {
        if let Some(s) = seed {
            self.rng = EnvRng::new(s);
        }
        self.x = self.rng.below(WIDTH as u64) as usize;
        self.y = TUNNEL_ROW;
        self.t = 0;
        self.eaten_at.iter_mut().for_each(|e| *e = None);
        // The start cell's pellet counts as eaten at t = 0, so every lap of
        // the tunnel finds it regrown exactly on time.
        self.eaten_at[self.y * WIDTH + self.x] = Some(0);
        self.live = true;
        Ok(self.obs())
    }

    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        super::ensure_live(self.live, Self::ID)?;
        let a = discrete_action(Self::ID, action, ACTIONS.len())?;
        let (nx, ny, wrapped) = Self::target(self.x, self.y, MOVES[a]);
        self.t += 1;
        let moved = (nx, ny) != (self.x, self.y);
        let reward = if moved && self.pellet_at(nx, ny, self.t) {
            self.eaten_at[ny * WIDTH + nx] = Some(self.t);
            1.0
        } else {
            0.0
        };
        self.x = nx;
        self.y = ny;
        let truncated = self.t >= self.max_steps;
        self.live = !truncated;
        Ok(Step {
            obs: self.obs(),
            reward,
            terminated: false,
            truncated,
            info: vec![
                ("x", StreamValue::Number(self.x as f64)),
                ("y", StreamValue::Number(self.y as f64)),
                ("wrapped", StreamValue::Bool(wrapped)),
            ],
        })
    }

    fn frame(&mut self) -> Option<Result<crate::render::Frame, EnvError>> {
        let pellets: Vec<bool> = (0..WIDTH * HEIGHT)
            .map(|i| self.pellet_at(i % WIDTH, i / WIDTH, self.t))
            .collect();
        let at = (self.x, self.y);
        let frame = crate::render::testbeds::tunnel(WIDTH, HEIGHT, TUNNEL_ROW, &pellets, at);
        Some(Ok(frame))
    }

    fn save_state(&self) -> Option<Vec<u8>> {
        let mut w = StateWriter::new(Self::ID, STATE_VERSION);
        w.usize(self.max_steps)
            .usize(self.x)
            .usize(self.y)
            .usize(self.t);
        w.usize(self.eaten_at.len());
        for e in &self.eaten_at {
            w.u64(e.map_or(NEVER, |t| t as u64));
        }
        w.rng(&self.rng).bool(self.live);
        Some(w.finish())
    }

    fn load_state(&mut self, state: &[u8]) -> Result<(), EnvError> {
        let mut r = StateReader::open(state, Self::ID, STATE_VERSION)?;
        r.expect_usize("max_episode_steps", self.max_steps)?;
        let (x, y, t) = (r.usize()?, r.usize()?, r.usize()?);
        if x >= WIDTH || y >= HEIGHT || t > self.max_steps {
            return Err(r.invalid(format!("the position ({x}, {y}) at step {t}")));
        }
        r.expect_usize("cells", WIDTH * HEIGHT)?;
        let mut eaten_at = Vec::with_capacity(WIDTH * HEIGHT);
        for _ in 0..WIDTH * HEIGHT {
            eaten_at.push(match r.u64()? {
                NEVER => None,
                e if e <= t as u64 => Some(e as usize),
                e => return Err(r.invalid(format!("a pellet eaten at step {e} > {t}"))),
            });
        }
        let (rng, live) = (r.rng()?, r.bool()?);
        r.finish()?;
        (self.x, self.y, self.t, self.eaten_at) = (x, y, t, eaten_at);
        (self.rng, self.live) = (rng, live);
        Ok(())
    }
}
