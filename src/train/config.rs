//! The training config (YAML, `docs/training.md`): typed with serde and
//! `deny_unknown_fields`, so every unknown key and bad value is an error with
//! a line, a column and a did-you-mean. Reading, limits and messages are the
//! shared YAML module's (`crate::yaml`).

mod archive;
mod backbone;
mod dvd;
mod population;
mod qd;
mod qd_pg;
mod required;

pub use super::backbone::ppo::config::{NetworkConfig, NetworkKind, PpoConfig, RewardShaping};
use super::backbone::ppo::nets::NatureCnn;
pub use super::nn::Activation;
use crate::diversity::{self, DiversityConfig, LoadedConfig};
use crate::yaml::{self, ConfigError, Location, Problem};
pub use archive::ArchiveConfig;
use backbone::check_moved_keys;
pub use backbone::{Backbone, BdCredit, BdEstimatorConfig};
pub use dvd::{Dvd, DvdConfig};
pub use population::{DiversityTarget, GuidanceConfig, LambdaConfig, MonitorConfig, PbtConfig};
pub use qd::{has_archive, EdoCsConfig, QdConfig, DEFAULT_GRID_CELLS};
pub use qd_pg::QdPgConfig;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The whole training config, as written.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(
    deny_unknown_fields,
    expecting = "a mapping with at least `env`, `bd` and `diversity`"
)]
pub struct TrainConfig {
    pub env: EnvConfig,
    /// The `.bd` spec, relative to the config file's directory.
    pub bd: PathBuf,
    pub diversity: DiversityConfig,
    #[serde(default)]
    pub method: Method,
    /// N, the population size.
    #[serde(default = "d_population")]
    pub population: Count,
    /// Env steps per agent for the whole run.
    pub total_steps: Count,
    #[serde(default)]
    pub seed: u64,
    /// Worker threads for the agents (0: one per core).
    #[serde(default)]
    pub threads: usize,
    /// The RL algorithm every agent runs.
    #[serde(default)]
    pub backbone: Backbone,
    #[serde(default)]
    pub ppo: PpoConfig,
    /// `backbone: td3`'s section (Table 9 defaults when absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub td3: Option<crate::train::backbone::td3::Td3Config>,
    /// The BD estimator, whatever the backbone.
    #[serde(default)]
    pub bd_estimator: BdEstimatorConfig,
    #[serde(default)]
    pub network: NetworkConfig,
    #[serde(default)]
    pub lambda: LambdaConfig,
    #[serde(default)]
    pub pbt: PbtConfig,
    #[serde(default)]
    pub guidance: GuidanceConfig,
    /// `method: dvd`'s section (the paper's defaults per backbone when absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dvd: Option<DvdConfig>,
    /// The QD archive of an archive method (`edo-cs`, `qd-pg`; docs/training.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub qd: Option<QdConfig>,
    /// `method: edo-cs`'s section (its papers' defaults when absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edo_cs: Option<EdoCsConfig>,
    /// `method: qd-pg`'s section (QDax's QD-PG defaults when absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub qd_pg: Option<QdPgConfig>,
    #[serde(default)]
    pub monitor: MonitorConfig,
    #[serde(default)]
    pub archive: ArchiveConfig,
    /// Where run directories go, relative to the current directory.
    #[serde(default = "d_out")]
    pub out_dir: PathBuf,
    /// The run directory's name under `out_dir` (default: the config file's stem).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, expecting = "a mapping like `{ id: cartpole }`")]
pub struct EnvConfig {
    /// The registry id (`qsd envs` lists them).
    pub id: String,
    /// Parallel envs per agent.
    #[serde(default = "d_num_envs")]
    pub num_envs: Count,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_episode_steps: Option<Count>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reset_noise: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sticky: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub full_action_space: Option<bool>,
}

impl EnvConfig {
    /// The env options this config sets.
    pub fn options(&self) -> crate::env::EnvOptions {
        crate::env::EnvOptions {
            max_episode_steps: self.max_episode_steps.map(|c| c.0),
            reset_noise: self.reset_noise,
            sticky: self.sticky,
            full_action_space: self.full_action_space,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Diversity gradient with per-agent adaptive λ (the paper's algorithm).
    #[default]
    QsdPbt,
    /// N independent agents of the backbone (λ = 0).
    Independent,
    /// Quality-only PBT: truncation selection and perturbation (C.4).
    Pbt,
    /// DvD (Parker-Holder et al. 2020): every agent's policy loss adds
    /// −factor · log det of a kernel over the agents' actions on shared
    /// probe states (`dvd:`; λ = 0 for the BD term).
    Dvd,
    /// EDO-CS (Wang et al. 2021): evolution strategies on the policy
    /// parameters, clustering in BD space, the best of each cluster kept
    /// (`edo_cs:`, `qd:`).
    EdoCs,
    /// QD-PG (Pierrot et al. 2022): a MAP-Elites archive whose offspring
    /// are moved by TD3 policy gradients, half along a quality critic and
    /// half along a diversity critic, both shared by the archive with one
    /// replay buffer (`qd_pg:`, `qd:`).
    QdPg,
}

impl TrainConfig {
    /// `method: dvd`'s settings with the backbone's defaults; `None` for
    /// another method.
    pub fn dvd_settings(&self) -> Option<Dvd> {
        (self.method == Method::Dvd).then(|| self.dvd_resolved())
    }

    /// The `dvd:` section (or its defaults) with the backbone's defaults
    /// filled in, whatever the method.
    pub fn dvd_resolved(&self) -> Dvd {
        self.dvd.clone().unwrap_or_default().resolved(self.backbone)
    }
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::QsdPbt => "qsd-pbt",
            Method::Independent => "independent",
            Method::Pbt => "pbt",
            Method::Dvd => "dvd",
            Method::EdoCs => "edo-cs",
            Method::QdPg => "qd-pg",
        }
    }
}

fn d_population() -> Count {
    Count(8)
}
fn d_num_envs() -> Count {
    Count(4)
}
fn d_out() -> PathBuf {
    PathBuf::from("runs")
}

/// Numbers with a constraint. serde_yaml locates errors raised inside a
/// scalar's `Deserialize` at the enclosing mapping, not the value, so they
/// parse as plain numbers and [`validate`] checks them by key path.
macro_rules! checked_number {
    ($name:ident, $ty:ty, $what:literal, |$v:ident| $ok:expr) => {
        #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
        #[serde(transparent)]
        pub struct $name(pub $ty);
        impl $name {
            fn check(self) -> Result<(), String> {
                let $v = self.0;
                if $ok {
                    Ok(())
                } else {
                    Err(format!(concat!("expected ", $what, ", got {}"), $v))
                }
            }
        }
    };
}

checked_number!(Count, usize, "an integer >= 1", |v| v >= 1);
checked_number!(PosF, f64, "a finite number > 0", |v| v.is_finite()
    && v > 0.0);
checked_number!(NonNeg, f64, "a finite number >= 0", |v| v.is_finite()
    && v >= 0.0);
checked_number!(Unit, f64, "a number in [0, 1]", |v| (0.0..=1.0)
    .contains(&v));

/// A config with its source, for errors found after parsing.
#[derive(Debug, Clone)]
pub struct Loaded {
    pub config: TrainConfig,
    pub file: String,
    pub src: String,
    /// The config file's directory (the `bd` path is relative to it).
    pub dir: PathBuf,
    diversity: LoadedConfig,
}

impl Loaded {
    /// The diversity measure for the spec's BD entries, errors located in the file.
    pub fn measure(&self, bd_names: &[String]) -> Result<diversity::Measure, ConfigError> {
        self.diversity.build(bd_names)
    }

    /// The spec path, resolved against the config's directory.
    pub fn bd_path(&self) -> PathBuf {
        if self.config.bd.is_absolute() {
            self.config.bd.clone()
        } else {
            self.dir.join(&self.config.bd)
        }
    }

    /// Checks the config against the env's observation width: under PPO, one
    /// rollout's observations fit [`super::limits::ROLLOUT_VALUES`] (TD3
    /// keeps no rollout: its replay buffer is sized by `td3.buffer_size`),
    /// and the CNN's `frame` holds exactly one observation.
    pub fn check_obs_width(&self, width: usize) -> Result<(), ConfigError> {
        let samples = self.config.env.num_envs.0 * self.config.ppo.rollout_steps.0;
        let ppo = self.config.backbone == Backbone::Ppo;
        if ppo && samples.saturating_mul(width) > super::limits::ROLLOUT_VALUES {
            return Err(self.error_at(
                &["ppo", "rollout_steps"],
                format!(
                    "env.num_envs × ppo.rollout_steps × the observation width ({samples} × \
                     {width}) is past the limit of {} values per rollout",
                    super::limits::ROLLOUT_VALUES
                ),
            ));
        }
        let n = &self.config.network;
        if n.kind != NetworkKind::NatureCnn {
            return Ok(());
        }
        let f = n.frame.map(|c| c.0);
        let size: usize = f.iter().product();
        if size == width {
            return Ok(());
        }
        let key: &[&str] = if yaml::locate_key(&self.src, &["network", "frame"]).is_some() {
            &["network", "frame"]
        } else {
            &["network", "kind"]
        };
        Err(self.error_at(
            key,
            format!(
                "`nature_cnn` frame {f:?} holds {size} values, but env `{}` observes {width}",
                self.config.env.id
            ),
        ))
    }

    /// `file:line:column` of the key path `key` (just `file` when not found),
    /// for errors about what the key names, e.g. an unreadable `bd:` path.
    pub fn place(&self, key: &[&str]) -> String {
        match yaml::locate_key(&self.src, key) {
            Some(l) => format!("{}:{}:{}", self.file, l.line, l.column),
            None => self.file.clone(),
        }
    }

    /// An error about the value under the key path `key`, located in the file.
    pub fn error_at(&self, key: &[&str], message: String) -> ConfigError {
        ConfigError::Invalid {
            file: self.file.clone(),
            at: yaml::locate_key(&self.src, key),
            problem: Box::new(Problem::Other { message }),
        }
    }
}

/// Reads and parses a training config file.
pub fn load(path: &Path) -> Result<Loaded, ConfigError> {
    let file = path.display().to_string();
    let src = yaml::read(path)?;
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
    parse(&src, &file, dir)
}

/// [`load`] on a string; `file` labels errors, `dir` resolves the `bd` path.
pub fn parse(src: &str, file: &str, dir: PathBuf) -> Result<Loaded, ConfigError> {
    yaml::check_text(src, file)?;
    check_moved_keys(src, file)?;
    required::check(src, file)?;
    let config: TrainConfig = yaml::from_str(src, file)?;
    let diversity = diversity::parse_str(src, file)?;
    let loaded = Loaded {
        config,
        file: file.to_string(),
        src: src.to_string(),
        dir,
        diversity,
    };
    validate(&loaded)?;
    Ok(loaded)
}

/// Value and cross-field checks, located by key path.
/// One thing wrong with a config: the key it is at, and what is wrong.
/// Every check of the config produces these (this module's and its
/// sections': `backbone::problems`, `dvd::problems`, `limits::problems`,
/// `Td3Config::problems`), and `validate` alone turns the first into a
/// located error.
pub type KeyProblem = (Vec<&'static str>, String);

/// One of the config's checks.
type Check<'a> = &'a dyn Fn(&Loaded) -> Vec<KeyProblem>;

/// The config's checks, in the order their errors take precedence: each
/// value on its own, its limits, then the checks across sections.
fn validate(l: &Loaded) -> Result<(), ConfigError> {
    let checks: [Check; 8] = [
        &|l| value_problems(&l.config),
        &archive::problems,
        &super::limits::problems,
        &method_problems,
        &backbone::problems,
        &dvd::problems,
        &qd::problems,
        &|l| shape_problems(&l.config),
    ];
    for check in checks {
        if let Some((key, message)) = check(l).into_iter().next() {
            return Err(l.error_at(&key, message));
        }
    }
    Ok(())
}

/// Each number in its domain (the checked newtypes' `check`).
fn value_problems(c: &TrainConfig) -> Vec<KeyProblem> {
    let p = &c.ppo;
    let mut checks: Vec<(Vec<&'static str>, Result<(), String>)> = vec![
        (vec!["population"], c.population.check()),
        (vec!["total_steps"], c.total_steps.check()),
        (vec!["env", "num_envs"], c.env.num_envs.check()),
        (vec!["ppo", "rollout_steps"], p.rollout_steps.check()),
        (vec!["ppo", "learning_rate"], p.learning_rate.check()),
        (vec!["ppo", "gamma"], p.gamma.check()),
        (vec!["ppo", "gae_lambda"], p.gae_lambda.check()),
        (vec!["ppo", "clip"], p.clip.check()),
        (vec!["ppo", "value_coef"], p.value_coef.check()),
        (vec!["ppo", "entropy_coef"], p.entropy_coef.check()),
        (vec!["ppo", "update_epochs"], p.update_epochs.check()),
        (vec!["ppo", "minibatch_size"], p.minibatch_size.check()),
        (vec!["ppo", "max_grad_norm"], p.max_grad_norm.check()),
        (vec!["ppo", "adam_eps"], p.adam_eps.check()),
        (vec!["bd_estimator", "coef"], c.bd_estimator.coef.check()),
        (
            vec!["bd_estimator", "gae_lambda"],
            c.bd_estimator.gae_lambda.check(),
        ),
        (vec!["lambda", "lambda0"], c.lambda.lambda0.check()),
        (vec!["lambda", "t0"], c.lambda.t0.check()),
        (
            vec!["lambda", "quality_window"],
            c.lambda.quality_window.check(),
        ),
        (vec!["pbt", "interval"], c.pbt.interval.check()),
        (vec!["pbt", "truncation"], c.pbt.truncation.check()),
        (vec!["guidance", "weight"], c.guidance.weight.check()),
        (vec!["guidance", "below"], c.guidance.below.check()),
        (vec!["monitor", "window"], c.monitor.window.check()),
        (vec!["archive", "every"], c.archive.every.check()),
        (
            vec!["archive", "points"],
            c.archive.points.map_or(Ok(()), |p| p.check()),
        ),
        (
            vec!["archive", "eval_episodes"],
            c.archive.eval_episodes.check(),
        ),
    ];
    if let Some(m) = c.env.max_episode_steps {
        checks.push((vec!["env", "max_episode_steps"], m.check()));
    }
    if let Some(f) = c.pbt.interval_budget {
        checks.push((vec!["pbt", "interval_budget"], f.check()));
    }
    if let Some(g) = c.lambda.quality_gate {
        checks.push((vec!["lambda", "quality_gate"], g.check()));
    }
    if let Some(f) = c.lambda.t0_budget {
        checks.push((vec!["lambda", "t0_budget"], f.check()));
    }
    if c.network.shared_trunk.is_some() && c.network.kind != NetworkKind::NatureCnn {
        checks.push((
            vec!["network", "shared_trunk"],
            Err("`shared_trunk` is for `kind: nature_cnn`; the MLPs share nothing".into()),
        ));
    }
    for h in &c.network.hidden {
        checks.push((vec!["network", "hidden"], h.check()));
    }
    for h in c.bd_estimator.hidden.iter().flatten() {
        checks.push((vec!["bd_estimator", "hidden"], h.check()));
    }
    for f in &c.network.frame {
        checks.push((vec!["network", "frame"], f.check()));
    }
    for f in &c.pbt.perturb {
        checks.push((vec!["pbt", "perturb"], f.check()));
    }
    if !p.init_log_std.is_finite() {
        checks.push((
            vec!["ppo", "init_log_std"],
            Err("expected a finite number".into()),
        ));
    }
    checks
        .into_iter()
        .filter_map(|(key, r)| r.err().map(|m| (key, m)))
        .collect()
}

/// A population method with cross-agent steps needs two agents.
fn method_problems(l: &Loaded) -> Vec<KeyProblem> {
    let c = &l.config;
    match c.population.0 < 2 && c.method != Method::Independent {
        true => vec![(
            vec!["population"],
            format!(
                "method `{}` needs a population of at least 2",
                c.method.name()
            ),
        )],
        false => Vec::new(),
    }
}

/// The networks' and lists' shapes, and the run's name.
fn shape_problems(c: &TrainConfig) -> Vec<KeyProblem> {
    let mut out: Vec<KeyProblem> = Vec::new();
    if c.bd_estimator.hidden.as_ref().is_some_and(Vec::is_empty) {
        out.push((
            vec!["bd_estimator", "hidden"],
            "give at least one hidden layer width (or leave `hidden` out for `network.hidden`)"
                .into(),
        ));
    }
    if c.network.hidden.is_empty() {
        out.push((
            vec!["network", "hidden"],
            "give at least one hidden layer width".into(),
        ));
    }
    if c.network.kind == NetworkKind::NatureCnn
        && NatureCnn::flat_size(c.network.frame.map(|f| f.0)).is_none()
    {
        out.push((
            vec!["network", "frame"],
            "`nature_cnn` needs frames of at least 36×36 (its kernels)".into(),
        ));
    }
    if c.pbt.perturb.is_empty() {
        out.push((
            vec!["pbt", "perturb"],
            "give at least one perturbation factor".into(),
        ));
    }
    if let Some(name) = &c.name {
        if name.is_empty() || name.contains(['/', '\\']) || name == "." || name == ".." {
            out.push((
                vec!["name"],
                format!("`{name}` is not a plain directory name"),
            ));
        }
    }
    out
}

/// The location of a key path in YAML text, if found (for errors after parsing).
pub fn key_location(src: &str, key: &[&str]) -> Option<Location> {
    yaml::locate_key(src, key)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::backbone::ppo::nets::NetKind;

    /// The smallest valid config; tests append sections to it.
    pub(super) const OK: &str = "env: { id: testbed/tunnel }\nbd: t.bd\ndiversity: { measure: mean_pairwise }\ntotal_steps: 1000\n";

    /// The rendered error of a config that must not parse.
    pub(super) fn err(src: &str) -> String {
        parse(src, "c.yaml", PathBuf::from("."))
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn defaults_follow_table_10() {
        let c = parse(OK, "c.yaml", PathBuf::from(".")).unwrap().config;
        assert_eq!(c.method, Method::QsdPbt);
        assert_eq!(c.ppo.learning_rate.0, 1e-4);
        assert_eq!(c.ppo.gamma.0, 0.99);
        assert_eq!(c.ppo.gae_lambda.0, 0.95);
        assert_eq!(c.ppo.clip.0, 0.2);
        assert_eq!(c.ppo.value_coef.0, 0.5);
        assert_eq!(c.lambda.lambda0.0, 0.1);
        assert_eq!(c.pbt.truncation.0, 0.2);
        assert_eq!(c.pbt.interval.0, 20_000);
        assert_eq!(c.bd_estimator, BdEstimatorConfig::default());
        assert_eq!(c.bd_estimator.coef.0, 0.5);
        assert_eq!(c.bd_estimator.gae_lambda.0, 0.95);
    }

    #[test]
    fn unknown_key_has_location_and_suggestion() {
        let e = err(&format!("{OK}ppo:\n  learning_rat: 0.1\n"));
        assert!(
            e.starts_with("c.yaml:6:3: unknown field `learning_rat`"),
            "{e}"
        );
        assert!(e.contains("did you mean `learning_rate`?"), "{e}");
    }

    #[test]
    fn bad_values_are_located() {
        let e = err(&OK.replace("1000", "0"));
        assert!(
            e.contains("c.yaml:4:") && e.contains("an integer >= 1"),
            "{e}"
        );
        let e = err(&format!("{OK}method: qsd_pbt\n"));
        assert!(
            e.contains("unknown value `qsd_pbt`") && e.contains("did you mean `qsd-pbt`"),
            "{e}"
        );
        let e = err(&format!("{OK}ppo: {{ gamma: 1.5 }}\n"));
        assert!(e.contains("c.yaml:5:") && e.contains("[0, 1]"), "{e}");
        let e = err(&format!("{OK}lambda:\n  quality_gate: 1.5\n"));
        assert!(e.contains("c.yaml:6:3") && e.contains("[0, 1]"), "{e}");
        let e = err(&format!("{OK}population: 1\n"));
        assert!(e.contains("c.yaml:5:1") && e.contains("at least 2"), "{e}");
        let e = err("env: { id: x }\n");
        assert!(
            e.starts_with("c.yaml:1:1: the config has no `bd:` section"),
            "{e}"
        );
    }

    #[test]
    fn guidance_coefficients_follow_the_public_code() {
        let g = GuidanceConfig {
            weight: NonNeg(2.0),
            below: Unit(0.8),
        };
        let c = g.coefficients(&[100.0, 90.0, 50.0, -10.0]);
        assert_eq!(c[0], 0.0, "the best agent is not guided");
        assert_eq!(c[1], 0.0, "90 is not below 0.8 · 100");
        assert_eq!(c[2], 2.0 * (-0.5f64).exp());
        assert_eq!(c[3], 2.0 * (0.1f64).exp());
        assert!(g.coefficients(&[-5.0, -9.0]).iter().all(|&x| x == 0.0));
        assert!(GuidanceConfig::default()
            .coefficients(&[100.0, 1.0])
            .iter()
            .all(|&x| x == 0.0));
    }

    #[test]
    fn cnn_frame_must_match_the_observation() {
        let c = parse(OK, "c.yaml", PathBuf::from(".")).unwrap();
        assert_eq!(c.config.network.net_kind(), NetKind::Mlp);
        assert!(c.check_obs_width(3).is_ok());
        let src = format!("{OK}network:\n  kind: nature_cnn\n  frame: [4, 84, 84]\n");
        let c = parse(&src, "c.yaml", PathBuf::from(".")).unwrap();
        assert_eq!(
            c.config.network.net_kind(),
            NetKind::NatureCnn {
                frame: [4, 84, 84],
                shared: true
            }
        );
        assert!(c.check_obs_width(4 * 84 * 84).is_ok());
        let e = c.check_obs_width(3).unwrap_err().to_string();
        assert!(
            e.starts_with("c.yaml:7:3:") && e.contains("28224") && e.contains("observes 3"),
            "{e}"
        );
        // `shared_trunk: false` gives one CNN per net; with `mlp` it is an error.
        let src = format!("{OK}network: {{ kind: nature_cnn, shared_trunk: false }}\n");
        let c = parse(&src, "c.yaml", PathBuf::from(".")).unwrap();
        assert_eq!(
            c.config.network.net_kind(),
            NetKind::NatureCnn {
                frame: [4, 84, 84],
                shared: false
            }
        );
        let src = format!("{OK}network: {{ shared_trunk: true }}\n");
        let e = parse(&src, "c.yaml", PathBuf::from("."))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("shared_trunk") && e.contains("nature_cnn"),
            "{e}"
        );
        // Without `frame`, the default [4, 84, 84] is checked, located at `kind`.
        let src = format!("{OK}network: {{ kind: nature_cnn }}\n");
        let c = parse(&src, "c.yaml", PathBuf::from(".")).unwrap();
        let e = c.check_obs_width(10).unwrap_err().to_string();
        assert!(e.starts_with("c.yaml:5:") && e.contains("28224"), "{e}");
        let e = err(&format!(
            "{OK}network: {{ kind: nature_cnn, frame: [4, 20, 20] }}\n"
        ));
        assert!(e.contains("c.yaml:5:") && e.contains("36"), "{e}");
        let e = err(&format!("{OK}network: {{ kind: cnn }}\n"));
        assert!(e.contains("c.yaml:5:") && e.contains("`nature_cnn`"), "{e}");
    }
}
