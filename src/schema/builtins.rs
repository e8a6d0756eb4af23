//! The built-in schemas, one constructor per source. Environments export
//! their schema by calling these, so this file is the single source of truth.

use super::{Bounds, DiscreteSet, Schema, Stream, StreamType};

/// ALE's full action set in ALE id order (ids 0–17).
pub const ALE_ACTIONS: [&str; 18] = [
    "NOOP",
    "FIRE",
    "UP",
    "RIGHT",
    "LEFT",
    "DOWN",
    "UPRIGHT",
    "UPLEFT",
    "DOWNRIGHT",
    "DOWNLEFT",
    "UPFIRE",
    "RIGHTFIRE",
    "LEFTFIRE",
    "DOWNFIRE",
    "UPRIGHTFIRE",
    "UPLEFTFIRE",
    "DOWNRIGHTFIRE",
    "DOWNLEFTFIRE",
];

/// Helper for building schemas tersely.
pub fn stream(name: &str, ty: StreamType, doc: &str) -> Stream {
    Stream {
        name: name.into(),
        ty,
        doc: doc.into(),
    }
}

/// A number in `[lo, hi]`.
pub fn number_in(lo: f64, hi: f64) -> StreamType {
    StreamType::Number(Some(Bounds::new(lo, hi)))
}

/// A vector of `len` entries, each in `[lo, hi]`.
pub fn vector_in(len: usize, lo: f64, hi: f64) -> StreamType {
    StreamType::Vector {
        len,
        bounds: Some(Bounds::new(lo, hi)),
    }
}

/// A discrete stream type from a list of names.
pub fn discrete(names: &[&str]) -> StreamType {
    StreamType::Discrete(DiscreteSet::new(
        names.iter().map(|s| s.to_string()).collect(),
    ))
}

fn atari() -> Schema {
    Schema {
        name: "atari".into(),
        streams: vec![
            stream(
                "action",
                discrete(&ALE_ACTIONS),
                "the action taken, as an ALE id (0-17)",
            ),
            stream(
                "reward",
                StreamType::Number(None),
                "the game-score change of the step",
            ),
            stream("lives", number_in(0.0, 255.0), "lives left after the step"),
            stream(
                "ram",
                vector_in(128, 0.0, 255.0),
                "the console RAM after the step",
            ),
        ],
    }
}

/// Gymnasium v5 MuJoCo locomotion schema: action and observation widths and
/// the action bound.
fn mujoco(name: &str, action: usize, obs: usize, bound: f64) -> Schema {
    Schema {
        name: format!("mujoco/{name}"),
        streams: vec![
            stream(
                "action",
                vector_in(action, -bound, bound),
                "joint torques (the action)",
            ),
            stream(
                "obs",
                StreamType::Vector {
                    len: obs,
                    bounds: None,
                },
                "the observation the action was chosen in",
            ),
            stream("reward", StreamType::Number(None), "the step's reward"),
            stream(
                "x_position",
                StreamType::Number(None),
                "torso x position after the step",
            ),
            stream(
                "x_velocity",
                StreamType::Number(None),
                "torso x velocity over the step",
            ),
        ],
    }
}

/// `testbed/tunnel`'s actions, ALE-style names so `action has LEFT` works.
pub const TUNNEL_ACTIONS: [&str; 10] = [
    "NOOP",
    "FIRE",
    "UP",
    "RIGHT",
    "LEFT",
    "DOWN",
    "UPFIRE",
    "RIGHTFIRE",
    "LEFTFIRE",
    "DOWNFIRE",
];
/// `testbed/tunnel`'s grid and observation width.
pub const TUNNEL_WIDTH: usize = 16;
pub const TUNNEL_HEIGHT: usize = 5;
pub const TUNNEL_OBS: usize = 11;
/// `testbed/torque`'s motor count and observation width.
pub const TORQUE_MOTORS: usize = 3;
pub const TORQUE_OBS: usize = 2 + TORQUE_MOTORS;

/// Gymnasium CartPole-v1: action 0 pushes left, 1 pushes right.
pub fn cartpole() -> Schema {
    Schema {
        name: "cartpole".into(),
        streams: vec![
            stream("action", discrete(&["LEFT", "RIGHT"]), "push the cart left (0) or right (1)"),
            stream("reward", number_in(0.0, 1.0), "1 per step"),
            stream(
                "obs",
                StreamType::Vector { len: 4, bounds: None },
                "cart x, cart velocity, pole angle, pole angular velocity (the state the action was chosen in)",
            ),
            stream("x", number_in(-4.8, 4.8), "cart position after the step"),
            stream("theta", number_in(-0.42, 0.42), "pole angle (rad) after the step"),
        ],
    }
}

/// The tunnel diversity testbed (`src/env/tunnel.rs`).
pub fn tunnel() -> Schema {
    let w = (TUNNEL_WIDTH - 1) as f64;
    let h = (TUNNEL_HEIGHT - 1) as f64;
    Schema {
        name: "testbed/tunnel".into(),
        streams: vec![
            stream("action", discrete(&TUNNEL_ACTIONS), "the move; FIRE variants move like their direction"),
            stream("reward", number_in(0.0, 1.0), "1 when a pellet is eaten"),
            stream(
                "obs",
                StreamType::Vector { len: TUNNEL_OBS, bounds: Some(Bounds::new(0.0, 1.0)) },
                "position, neighbour pellets and walls, time (the observation the action was chosen in)",
            ),
            stream("x", number_in(0.0, w), "column after the step"),
            stream("y", number_in(0.0, h), "row after the step (the tunnel is row 2)"),
            stream("wrapped", StreamType::Bool, "the step went through the tunnel"),
        ],
    }
}

/// The continuous torque testbed (`src/env/torque.rs`).
pub fn torque() -> Schema {
    Schema {
        name: "testbed/torque".into(),
        streams: vec![
            stream(
                "action",
                vector_in(TORQUE_MOTORS, -1.0, 1.0),
                "motor torques (clipped to [-1, 1])",
            ),
            stream("reward", number_in(-1.0, 1.0), "1 - min(|speed - 1|, 2)"),
            stream(
                "obs",
                vector_in(TORQUE_OBS, -3.0, 3.0),
                "speed, time, previous torques (the observation the action was chosen in)",
            ),
            stream("speed", number_in(-3.0, 3.0), "speed after the step"),
            stream(
                "x_position",
                StreamType::Number(None),
                "position after the step",
            ),
        ],
    }
}

type Ctor = fn() -> Schema;

/// Every built-in schema, by the name `env NAME` uses.
const BUILTINS: &[(&str, Ctor)] = &[
    ("atari", atari),
    ("mujoco/hopper", || mujoco("hopper", 3, 11, 1.0)),
    ("mujoco/walker2d", || mujoco("walker2d", 6, 17, 1.0)),
    ("mujoco/humanoid", || mujoco("humanoid", 17, 348, 0.4)),
    ("cartpole", cartpole),
    ("testbed/tunnel", tunnel),
    ("testbed/torque", torque),
];

/// The built-in schema called `name`.
pub fn builtin(name: &str) -> Option<Schema> {
    BUILTINS.iter().find(|(n, _)| *n == name).map(|(_, f)| f())
}

/// The names of every built-in schema.
pub fn builtin_names() -> Vec<&'static str> {
    BUILTINS.iter().map(|(n, _)| *n).collect()
}
