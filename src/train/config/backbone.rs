//! The backbone's config: which backbone (`backbone:`), the BD estimator's
//! own section (`bd_estimator:`), and the checks that keep a backbone's
//! section with its backbone and say where keys moved out of `ppo:` went.

use super::{Activation, Count, KeyProblem, Loaded, NonNeg, Unit};
use crate::yaml::{self, ConfigError, Problem};
use serde::{Deserialize, Serialize};

/// Which RL algorithm each agent runs (`train::backbone`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Backbone {
    /// PPO with the BD estimator V_B (the paper's Atari half, Table 10).
    #[default]
    Ppo,
    /// TD3 with a state-action BD estimator Q_B (the paper's MuJoCo half).
    Td3,
}

impl Backbone {
    /// Every backbone, each with its own config section named [`Backbone::name`].
    pub const ALL: [Backbone; 2] = [Backbone::Ppo, Backbone::Td3];

    pub fn name(self) -> &'static str {
        match self {
            Backbone::Ppo => "ppo",
            Backbone::Td3 => "td3",
        }
    }
}

/// The BD estimator: V_B over [observation, encoder features] for PPO,
/// trained toward the episode's final BD (eq. 4, γ = 1).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct BdEstimatorConfig {
    /// Weight of its MSE loss in the agent's loss.
    pub coef: NonNeg,
    /// GAE λ for the BD advantages Â_B (γ is always 1 there).
    pub gae_lambda: Unit,
    /// Its hidden widths (default: `network.hidden`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hidden: Option<Vec<Count>>,
    /// Its activation (default: `network.activation`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub activation: Option<Activation>,
    /// How V_B credits a step for the final BD (docs/training.md, "Credit
    /// for the BD"): `terminal` (the paper) or `dense`.
    #[serde(skip_serializing_if = "BdCredit::is_terminal")]
    pub credit: BdCredit,
}

/// How the diversity advantage Â_B credits each step for the episode's
/// final BD.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BdCredit {
    /// The BD is a terminal reward (γ = 1) and V_B predicts it from every
    /// state (the paper's eq. 4): a step learns of its effect on the BD only
    /// through V_B's differences or at the episode's end.
    #[default]
    Terminal,
    /// The BD is paid as it accrues: step t's BD reward is the change of the
    /// spec's BD value so far, `B(τ_{0:t+1}) − B(τ_{0:t})` (the encoder's
    /// exact value; 0 where the BD is not yet defined), which telescopes to
    /// the final BD, and V_B predicts what is still to come. The same
    /// gradient in expectation; a step's own effect on the BD is exact.
    Dense,
}

impl BdCredit {
    pub fn is_terminal(&self) -> bool {
        *self == BdCredit::Terminal
    }
}

impl Default for BdEstimatorConfig {
    fn default() -> Self {
        BdEstimatorConfig {
            coef: NonNeg(0.5),
            gae_lambda: Unit(0.95),
            hidden: None,
            activation: None,
            credit: BdCredit::Terminal,
        }
    }
}

/// Keys that moved out of `ppo:`: (old path, new path).
const MOVED_KEYS: [(&[&str], &str); 2] = [
    (&["ppo", "bd_coef"], "bd_estimator.coef"),
    (&["ppo", "bd_gae_lambda"], "bd_estimator.gae_lambda"),
];

/// The sections that size or weigh PPO's networks, which `backbone: td3`
/// does not read: (key, why, and what to write instead). TD3's nets are
/// Table 9's ReLU MLPs on flat observations (no CNN, no activation to
/// choose), and Q_B trains with the critics (no loss weight, no GAE), so
/// reading `network:` would offer only its widths, a second place for
/// `td3.hidden`.
const PPO_ONLY_SECTIONS: [(&str, &str); 2] = [
    (
        "network",
        "sizes PPO's networks, but `backbone: td3` sizes its actor, critics and Q_B with \
         `td3.hidden` (ReLU, Table 9): move the widths there \
         (`td3: { hidden: [256, 256] }`) and remove `network:`",
    ),
    (
        "bd_estimator",
        "configures PPO's V_B, but `backbone: td3` trains its BD estimator Q_B beside \
         its critics, with `td3.hidden` and `td3.learning_rate` (no loss weight, no GAE): \
         remove `bd_estimator:`",
    ),
];

/// A backbone's section belongs to that backbone: `td3:` with `backbone:
/// ppo` (the default) or `ppo:` with `backbone: td3` is an error at the
/// section, and so are `network:` and `bd_estimator:` with `backbone:
/// td3` ([`PPO_ONLY_SECTIONS`]); the `td3:` values are checked
/// (`Td3Config::problems`).
pub(super) fn problems(l: &Loaded) -> Vec<KeyProblem> {
    let c = &l.config;
    let own = c.backbone.name();
    let other = Backbone::ALL
        .map(Backbone::name)
        .into_iter()
        .find(|&other| other != own && yaml::locate_key(&l.src, &[other]).is_some());
    if let Some(other) = other {
        return vec![(
            vec![other],
            format!(
                "`{other}:` configures `backbone: {other}`, but this config trains with \
                 `backbone: {own}`{}; remove the section or set `backbone: {other}`",
                if yaml::locate_key(&l.src, &["backbone"]).is_none() {
                    " (the default)"
                } else {
                    ""
                }
            ),
        )];
    }
    if c.backbone == Backbone::Ppo {
        return action_effect_problems(c);
    }
    if let Some((key, why)) = PPO_ONLY_SECTIONS
        .into_iter()
        .find(|(key, _)| yaml::locate_key(&l.src, &[key]).is_some())
    {
        return vec![(vec![key], format!("`{key}:` {why}"))];
    }
    let td3 = c.td3.clone().unwrap_or_default();
    // The archive methods run no per-agent TD3 learner (EDO-CS moves
    // parameters by ES, QD-PG learns in its shared learner), so its
    // warm-up cannot be too long for them.
    let read = |key: &&str| *key != "learning_starts" || !super::has_archive(c.method);
    let mut problems = td3.problems(c.total_steps.0).into_iter();
    if let Some((key, msg)) = problems.find(|(key, _)| read(key)) {
        // An absent section has only defaults: the fix is in the run's size.
        let at = match c.td3.is_some() {
            true => vec!["td3", key],
            false => vec!["total_steps"],
        };
        return vec![(at, format!("td3.{key}: {msg}"))];
    }
    Vec::new()
}

/// `ppo.action_effect: step` is read by the exact push alone, and its unit
/// (the BD's sum over steps) is defined only under the push's
/// normalization (`train::sensitivity::step`).
fn action_effect_problems(c: &super::TrainConfig) -> Vec<KeyProblem> {
    let at = vec!["ppo", "action_effect"];
    if c.ppo.action_effect.is_episode() {
        return Vec::new();
    }
    if !c.ppo.action_gradient.uses_exact() {
        return vec![(
            at,
            "`action_effect: step` is what the exact push reads, and \
             `action_gradient: learned` (the default) pushes with V_B alone: set \
             `ppo.action_gradient` to `split`, `exact` or `both`, or remove `action_effect`"
                .into(),
        )];
    }
    if !c.lambda.normalize_diversity {
        return vec![(
            at,
            "a step's effect is counted in the BD's sum over the episode's steps (its \
             length is not known mid-episode), so its push is defined only divided by \
             its spread: keep `lambda.normalize_diversity: true` (the default) or set \
             `ppo.action_effect: episode`"
                .into(),
        )];
    }
    Vec::new()
}

/// A key that moved out of `ppo:` is an error at the key that says where it went.
pub(super) fn check_moved_keys(src: &str, file: &str) -> Result<(), ConfigError> {
    for (old, new) in MOVED_KEYS {
        if let Some(at) = yaml::locate_key(src, old) {
            return Err(ConfigError::Invalid {
                file: file.to_string(),
                at: Some(at),
                problem: Box::new(Problem::Other {
                    message: format!(
                        "`{}` moved to `{new}`: the BD estimator has its own section \
                         `bd_estimator:` (coef, gae_lambda, hidden, activation)",
                        old.join(".")
                    ),
                }),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::tests::{err, OK};
    use super::super::*;

    #[test]
    fn bd_estimator_keys_moved_out_of_ppo_are_located_errors() {
        let e = err(&format!("{OK}ppo:\n  clip: 0.1\n  bd_coef: 0.3\n"));
        assert!(
            e.starts_with("c.yaml:7:3:")
                && e.contains("`ppo.bd_coef` moved to `bd_estimator.coef`"),
            "{e}"
        );
        let e = err(&format!("{OK}ppo: {{ bd_gae_lambda: 0.9 }}\n"));
        assert!(
            e.starts_with("c.yaml:5:")
                && e.contains("`ppo.bd_gae_lambda` moved to `bd_estimator.gae_lambda`"),
            "{e}"
        );
        // The new section, with its own network.
        let src = format!(
            "{OK}network: {{ hidden: [16] }}\nbd_estimator: {{ coef: 0.2, gae_lambda: 0.9, hidden: [32, 8], activation: relu }}\n"
        );
        let c = parse(&src, "c.yaml", PathBuf::from(".")).unwrap().config;
        assert_eq!(c.bd_estimator.coef.0, 0.2);
        assert_eq!(c.bd_estimator.gae_lambda.0, 0.9);
        assert_eq!(c.bd_estimator.hidden, Some(vec![Count(32), Count(8)]));
        assert_eq!(c.bd_estimator.activation, Some(Activation::Relu));
        let e = err(&format!("{OK}bd_estimator: {{ hidden: [] }}\n"));
        assert!(e.contains("c.yaml:5:") && e.contains("at least one"), "{e}");
        let e = err(&format!("{OK}bd_estimator:\n  gae_lambda: 2\n"));
        assert!(e.starts_with("c.yaml:6:") && e.contains("[0, 1]"), "{e}");
    }

    #[test]
    fn each_steps_action_effect_needs_the_exact_push_and_its_normalization() {
        let ppo = |body: &str| format!("{OK}ppo:\n  action_effect: step\n{body}");
        let c = parse(&ppo("  action_gradient: split\n"), "c.yaml", ".".into())
            .unwrap()
            .config;
        assert_eq!(
            c.ppo.action_effect,
            crate::train::sensitivity::ActionEffect::Step
        );
        let e = err(&ppo(""));
        assert!(
            e.starts_with("c.yaml:6:3:")
                && e.contains("pushes with V_B alone")
                && e.contains("`split`"),
            "{e}"
        );
        let e = err(&format!(
            "{}lambda: {{ normalize_diversity: false }}\n",
            ppo("  action_gradient: exact\n")
        ));
        assert!(
            e.starts_with("c.yaml:6:3:") && e.contains("normalize_diversity: true"),
            "{e}"
        );
        let e = err(&ppo("  action_gradient: split\n").replace(": step\n", ": steps\n"));
        assert!(e.starts_with("c.yaml:6:") && e.contains("step"), "{e}");
    }

    #[test]
    fn a_backbone_section_belongs_to_its_backbone() {
        let c = parse(OK, "c.yaml", PathBuf::from(".")).unwrap().config;
        assert_eq!(c.backbone, Backbone::Ppo);
        let ok = parse(
            &format!("{OK}backbone: ppo\nppo: {{ clip: 0.1 }}\n"),
            "c.yaml",
            ".".into(),
        );
        assert!(ok.is_ok());
        let e = err(&format!("{OK}td3:\n  tau: 0.005\n"));
        assert!(
            e.starts_with("c.yaml:5:1:")
                && e.contains("`td3:` configures `backbone: td3`")
                && e.contains("`backbone: ppo` (the default)"),
            "{e}"
        );
        let e = err(&format!("{OK}backbone: td3\nppo: {{ clip: 0.1 }}\n"));
        assert!(
            e.starts_with("c.yaml:6:1:") && e.contains("`ppo:` configures `backbone: ppo`"),
            "{e}"
        );
        // Table 9's 10k random steps do not fit a 1000-step run.
        let e = err(&format!("{OK}backbone: td3\n"));
        assert!(
            e.starts_with("c.yaml:4:")
                && e.contains("td3.learning_starts")
                && e.contains("never learn"),
            "{e}"
        );
        let td3 = |body: &str| format!("{OK}backbone: td3\ntd3:\n  learning_starts: 100\n{body}");
        assert!(parse(&td3(""), "c.yaml", ".".into()).is_ok());
        let e = err(&td3("  tau: 0\n"));
        assert!(e.starts_with("c.yaml:8:") && e.contains("(0, 1]"), "{e}");
        let e = err(&td3("  policy_noise: -0.2\n"));
        assert!(e.starts_with("c.yaml:8:") && e.contains(">= 0"), "{e}");
        let e = err(&td3("  batch_size: 512\n  buffer_size: 256\n"));
        assert!(
            e.starts_with("c.yaml:8:") && e.contains("larger than the replay buffer"),
            "{e}"
        );
        let e = err(&td3("  learning_starts: 5000\n").replace("  learning_starts: 100\n", ""));
        assert!(
            e.starts_with("c.yaml:7:") && e.contains("never learn"),
            "{e}"
        );
        let e = err(&td3("  taw: 0.1\n"));
        assert!(e.contains("c.yaml:8:") && e.contains("tau"), "{e}");
        let e = err(&format!("{OK}backbone: sac\n"));
        assert!(e.contains("c.yaml:5:") && e.contains("`td3`"), "{e}");
    }

    /// `network:` and `bd_estimator:` size PPO's nets; under `backbone: td3`,
    /// which reads neither, they are errors at the section that say where
    /// TD3's widths go.
    #[test]
    fn ppo_network_sections_are_refused_under_td3() {
        let td3 = |extra: &str| {
            format!("{OK}backbone: td3\ntd3:\n  learning_starts: 100\n  hidden: [32]\n{extra}")
        };
        assert!(parse(&td3(""), "c.yaml", ".".into()).is_ok());
        let e = err(&td3("network:\n  hidden: [64, 64]\n"));
        assert!(
            e.starts_with("c.yaml:9:1:")
                && e.contains("`network:` sizes PPO's networks")
                && e.contains("`td3.hidden`"),
            "{e}"
        );
        let e = err(&td3("bd_estimator: { coef: 0.2 }\n"));
        assert!(
            e.starts_with("c.yaml:9:1:")
                && e.contains("`bd_estimator:` configures PPO's V_B")
                && e.contains("remove `bd_estimator:`"),
            "{e}"
        );
        // Under PPO both stay what they are.
        let ppo = format!("{OK}network: {{ hidden: [8] }}\nbd_estimator: {{ coef: 0.2 }}\n");
        assert!(parse(&ppo, "c.yaml", ".".into()).is_ok());
    }
}
