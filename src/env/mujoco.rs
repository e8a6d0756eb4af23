//! Gymnasium v5 MuJoCo locomotion (Hopper, Walker2d, Humanoid) on
//! mujoco-rs 7.0.0 / libmujoco 3.17.0, matching gymnasium 1.4.0's
//! `hopper_v5.py`, `walker2d_v5.py`, `humanoid_v5.py` and `mujoco_env.py`:
//! `ctrl = action` (not clipped: MuJoCo clamps ctrl to the actuators'
//! ctrlrange, and the control cost sees the raw action, as in Gymnasium),
//! `mj_step` × frame_skip then `mj_rnePostConstraint`; the same reward
//! terms and health checks on the post-step state; reset = `mj_resetData`,
//! qpos noise then qvel noise, `mj_forward`; 1000-step truncation.
//! Assets (Gymnasium's MJCF files) come from scripts/setup.sh.

use super::{
    Action, Env, EnvError, EnvOptions, EnvRng, Space, StateReader, StateWriter, Step, StreamValue,
};
use crate::schema::{self, Schema};
use mujoco_rs::prelude::{MjData, MjModel};
use mujoco_rs::wrappers::mj_data::MjtState;
use std::path::PathBuf;
use std::sync::Arc;

mod picture;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Robot {
    Hopper,
    Walker2d,
    Humanoid,
}

impl Robot {
    fn id(self) -> &'static str {
        match self {
            Robot::Hopper => "mujoco/hopper",
            Robot::Walker2d => "mujoco/walker2d",
            Robot::Humanoid => "mujoco/humanoid",
        }
    }
    fn xml(self) -> &'static str {
        match self {
            Robot::Hopper => "hopper.xml",
            Robot::Walker2d => "walker2d_v5.xml",
            Robot::Humanoid => "humanoid.xml",
        }
    }
    fn frame_skip(self) -> usize {
        if self == Robot::Humanoid {
            5
        } else {
            4
        }
    }
    fn reset_noise(self) -> f64 {
        if self == Robot::Humanoid {
            1e-2
        } else {
            5e-3
        }
    }
}

/// The layout of [`Env::save_state`]'s fields.
const STATE_VERSION: u32 = 1;
/// What `mj_getState` saves: everything `mj_step` reads (qpos, qvel, act,
/// time, ctrl, warm start, applied forces, mocap, plugin and history state).
const SIM_STATE: u32 = MjtState::mjSTATE_INTEGRATION as u32;

/// Where the MJCF files are: `$QSD_MUJOCO_ASSETS`, else the folder
/// scripts/setup.sh fills.
fn assets_dir() -> PathBuf {
    match std::env::var_os("QSD_MUJOCO_ASSETS") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.deps/mujoco/assets")),
    }
}

pub struct Mujoco {
    robot: Robot,
    data: MjData<Arc<MjModel>>,
    init_qpos: Vec<f64>,
    init_qvel: Vec<f64>,
    body_mass: Vec<f64>,
    dt: f64,
    rng: EnvRng,
    noise: f64,
    steps: usize,
    max_steps: usize,
    live: bool,
}

pub fn hopper(o: &EnvOptions) -> Result<Box<dyn Env>, EnvError> {
    Ok(Box::new(Mujoco::new(Robot::Hopper, o)?))
}
pub fn walker2d(o: &EnvOptions) -> Result<Box<dyn Env>, EnvError> {
    Ok(Box::new(Mujoco::new(Robot::Walker2d, o)?))
}
pub fn humanoid(o: &EnvOptions) -> Result<Box<dyn Env>, EnvError> {
    Ok(Box::new(Mujoco::new(Robot::Humanoid, o)?))
}

impl Mujoco {
    fn new(robot: Robot, opts: &EnvOptions) -> Result<Self, EnvError> {
        let id = robot.id();
        opts.only(id, &["max_episode_steps", "reset_noise"])?;
        let noise = opts.reset_noise.unwrap_or(robot.reset_noise());
        if !(noise.is_finite() && noise >= 0.0) {
            return Err(EnvError::InvalidOption {
                id: id.into(),
                option: "reset_noise",
                message: format!("{noise} is not a finite non-negative scale"),
            });
        }
        let path = assets_dir().join(robot.xml());
        if !path.is_file() {
            return Err(EnvError::MissingAsset {
                id: id.into(),
                path: path.display().to_string(),
            });
        }
        let model = MjModel::from_xml(&path).map_err(|e| EnvError::Backend {
            id: id.into(),
            message: format!("{}: {e}", path.display()),
        })?;
        let model = Arc::new(model);
        let dt = model.ffi().opt.timestep * robot.frame_skip() as f64;
        let body_mass = model.body_mass().to_vec();
        let data = MjData::new(model);
        let (init_qpos, init_qvel) = (data.qpos().to_vec(), data.qvel().to_vec());
        Ok(Mujoco {
            robot,
            data,
            init_qpos,
            init_qvel,
            body_mass,
            dt,
            rng: EnvRng::new(0),
            noise,
            steps: 0,
            max_steps: opts.max_episode_steps.unwrap_or(1000),
            live: false,
        })
    }

    /// The concrete env for `id` (`mujoco/hopper`, …), for parity tests that
    /// need [`Mujoco::reset_to`] (`env::make` returns it boxed).
    pub fn from_id(id: &str) -> Result<Self, EnvError> {
        let robot = match id {
            "mujoco/hopper" => Robot::Hopper,
            "mujoco/walker2d" => Robot::Walker2d,
            "mujoco/humanoid" => Robot::Humanoid,
            _ => {
                return Err(EnvError::UnknownEnv {
                    id: id.into(),
                    suggestion: None,
                })
            }
        };
        Mujoco::new(robot, &EnvOptions::default())
    }

    /// Starts an episode from a given state (`mj_resetData`, set, `mj_forward`),
    /// for parity tests against Gymnasium.
    pub fn reset_to(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Vec<f64>, EnvError> {
        let (nq, nv) = (self.init_qpos.len(), self.init_qvel.len());
        if qpos.len() != nq || qvel.len() != nv {
            return Err(EnvError::InvalidOption {
                id: self.robot.id().into(),
                option: "state",
                message: format!(
                    "expected qpos({nq}) and qvel({nv}), got {} and {}",
                    qpos.len(),
                    qvel.len()
                ),
            });
        }
        self.data.reset();
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.qvel_mut().copy_from_slice(qvel);
        self.data.forward();
        self.steps = 0;
        self.live = true;
        Ok(self.obs())
    }

    fn nu(&self) -> usize {
        self.data.ctrl().len()
    }

    fn mass_center_x(&self) -> f64 {
        let xipos = self.data.xipos();
        let num: f64 = self
            .body_mass
            .iter()
            .zip(xipos)
            .map(|(m, p)| m * p[0])
            .sum();
        num / self.body_mass.iter().sum::<f64>()
    }

    fn healthy(&self) -> bool {
        let q = self.data.qpos();
        match self.robot {
            Robot::Hopper => {
                let state_ok = q[2..]
                    .iter()
                    .chain(self.data.qvel())
                    .all(|&v| -100.0 < v && v < 100.0);
                state_ok && 0.7 < q[1] && q[1] < f64::INFINITY && -0.2 < q[2] && q[2] < 0.2
            }
            Robot::Walker2d => 0.8 < q[1] && q[1] < 2.0 && -1.0 < q[2] && q[2] < 1.0,
            Robot::Humanoid => 1.0 < q[2] && q[2] < 2.0,
        }
    }

    fn obs(&self) -> Vec<f64> {
        let d = &self.data;
        match self.robot {
            Robot::Hopper | Robot::Walker2d => {
                let mut o = d.qpos()[1..].to_vec();
                o.extend(d.qvel().iter().map(|v| v.clamp(-10.0, 10.0)));
                o
            }
            Robot::Humanoid => {
                let mut o = d.qpos()[2..].to_vec();
                o.extend_from_slice(d.qvel());
                o.extend(d.cinert()[1..].iter().flatten());
                o.extend(d.cvel()[1..].iter().flatten());
                o.extend_from_slice(&d.qfrc_actuator()[6..]);
                o.extend(d.cfrc_ext()[1..].iter().flatten());
                o
            }
        }
    }
}

impl Env for Mujoco {
    fn id(&self) -> &str {
        self.robot.id()
    }
    fn schema(&self) -> Schema {
        schema::builtin(self.robot.id()).unwrap_or_else(|| Schema {
            name: self.robot.id().into(),
            streams: vec![],
        })
    }
    fn action_space(&self) -> Space {
        let range = self.data.model().actuator_ctrlrange();
        Space::Box {
            low: range.iter().map(|r| r[0]).collect(),
            high: range.iter().map(|r| r[1]).collect(),
        }
    }
    fn observation_space(&self) -> Space {
        let n = self.obs().len();
        Space::Box {
            low: vec![f64::NEG_INFINITY; n],
            high: vec![f64::INFINITY; n],
        }
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>, EnvError> {
        if let Some(s) = seed {
            self.rng = EnvRng::new(s);
        }
        // Gymnasium's order: all qpos noise, then all qvel noise.
        let n = self.noise;
        let qpos: Vec<f64> = self
            .init_qpos
            .clone()
            .iter()
            .map(|q| q + self.rng.uniform(-n, n))
            .collect();
        let qvel: Vec<f64> = self
            .init_qvel
            .clone()
            .iter()
            .map(|q| q + self.rng.uniform(-n, n))
            .collect();
        self.reset_to(&qpos, &qvel)
    }

    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        let id = self.robot.id();
        super::ensure_live(self.live, id)?;
        let a = super::continuous_action(id, action, self.nu())?;
        let x_before = if self.robot == Robot::Humanoid {
            self.mass_center_x()
        } else {
            self.data.qpos()[0]
        };
        self.data.ctrl_mut().copy_from_slice(a);
        for _ in 0..self.robot.frame_skip() {
            self.data.step();
        }
        self.data.rne_post_constraint();
        let x_after = if self.robot == Robot::Humanoid {
            self.mass_center_x()
        } else {
            self.data.qpos()[0]
        };
        let x_velocity = (x_after - x_before) / self.dt;
        let healthy = self.healthy();
        let ctrl_sq: f64 = a.iter().map(|v| v * v).sum();
        let reward = match self.robot {
            Robot::Hopper | Robot::Walker2d => {
                x_velocity + f64::from(u8::from(healthy)) - 1e-3 * ctrl_sq
            }
            Robot::Humanoid => {
                let contact: f64 = self.data.cfrc_ext().iter().flatten().map(|v| v * v).sum();
                let contact_cost = (5e-7 * contact).min(10.0);
                1.25 * x_velocity + 5.0 * f64::from(u8::from(healthy))
                    - (0.1 * ctrl_sq + contact_cost)
            }
        };
        self.steps += 1;
        let terminated = !healthy;
        let truncated = self.steps >= self.max_steps;
        self.live = !(terminated || truncated);
        Ok(Step {
            obs: self.obs(),
            reward,
            terminated,
            truncated,
            info: vec![
                ("x_position", StreamValue::Number(self.data.qpos()[0])),
                ("x_velocity", StreamValue::Number(x_velocity)),
            ],
        })
    }

    /// MuJoCo's integration state (`mj_getState`), and the bodies' centres
    /// of mass as the last step left them: the humanoid's next step reads
    /// them (its `x_before`) before it steps, and `mj_forward` at the
    /// restored state would compute them at the state after the last
    /// substep, not before it, as the step did.
    fn frame(&mut self) -> Option<Result<crate::render::Frame, EnvError>> {
        Some(picture::frame(self.robot.id(), &mut self.data))
    }

    fn save_state(&self) -> Option<Vec<u8>> {
        let mut w = StateWriter::new(self.robot.id(), STATE_VERSION);
        w.settings(self.max_steps, self.noise).usize(self.steps);
        w.rng(&self.rng).bool(self.live);
        w.f64s(&self.data.state(SIM_STATE));
        let xipos: Vec<f64> = self.data.xipos().iter().flatten().copied().collect();
        w.f64s(&xipos);
        Some(w.finish())
    }

    fn load_state(&mut self, state: &[u8]) -> Result<(), EnvError> {
        let mut r = StateReader::open(state, self.robot.id(), STATE_VERSION)?;
        r.settings(self.max_steps, self.noise)?;
        let steps = r.usize()?;
        let (rng, live) = (r.rng()?, r.bool()?);
        let sim = r.f64s()?;
        let size = self.data.model().state_size(SIM_STATE);
        r.expect("a MuJoCo state size", sim.len(), size)?;
        let xipos = r.f64s()?;
        r.expect("a body count", xipos.len(), 3 * self.data.xipos().len())?;
        r.finish()?;
        self.data
            .set_state(&sim, SIM_STATE)
            .map_err(|e| super::saved::state_error(self.robot.id(), e.to_string()))?;
        for (d, s) in self.data.xipos_mut().iter_mut().zip(xipos.chunks_exact(3)) {
            d.copy_from_slice(s);
        }
        (self.steps, self.rng, self.live) = (steps, rng, live);
        Ok(())
    }
}
