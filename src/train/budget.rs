//! What a config's budget leaves of the diversity signal, said before a run
//! (`qsd train` and `qsd train --check` print these as warnings): a budget
//! of fewer than two rounds that carry a diversity signal, and a λ schedule
//! that has decayed below 1 % of λ0 for more than half the budget. Both make
//! `qsd-pbt` train as `independent` without an error (issues 22 and 24).
//! Any method is warned of a budget that whole rounds overshoot by more than
//! 5 %.

use super::config::{Backbone, Method, TrainConfig};

/// Rounds with a diversity signal below which a run warns: the first round
/// has none (no agent has finished an episode), so two need three rounds.
const MIN_SIGNAL_ROUNDS: u64 = 2;

/// λ's fraction of λ0 under which the push counts as gone.
const LAMBDA_FLOOR: f64 = 0.01;

/// Vector steps per agent per round: PPO's rollout, TD3's round.
pub fn round_steps(cfg: &TrainConfig) -> usize {
    match cfg.backbone {
        Backbone::Ppo => cfg.ppo.rollout_steps.0,
        Backbone::Td3 => cfg.td3.clone().unwrap_or_default().round_steps,
    }
}

/// Env steps per agent per round (a round's vector steps on every env).
pub fn steps_per_round(cfg: &TrainConfig) -> u64 {
    (round_steps(cfg) * cfg.env.num_envs.0) as u64
}

/// The overshoot of `total_steps` (rounds are whole) worth a warning, as a
/// fraction of it.
const OVERSHOOT: f64 = 0.05;

/// The warnings for `cfg`, each naming the settings that fix it.
pub fn warnings(cfg: &TrainConfig) -> Vec<String> {
    let mut out = Vec::new();
    let per_round = steps_per_round(cfg);
    let total = cfg.total_steps.0 as u64;
    let rounds = total.div_ceil(per_round.max(1));
    let key = match cfg.backbone {
        Backbone::Ppo => "ppo.rollout_steps",
        Backbone::Td3 => "td3.round_steps",
    };
    let trained = rounds * per_round;
    if (trained - total) as f64 > OVERSHOOT * total as f64 {
        out.push(format!(
            "the run trains {trained} env steps per agent, {} past total_steps {total}: a round \
             is whole ({per_round} env steps: {key} {} × env.num_envs {}); give total_steps \
             as a multiple of {per_round}",
            trained - total,
            round_steps(cfg),
            cfg.env.num_envs.0,
        ));
    }
    out.extend(exploit_warning(cfg, trained));
    if !matches!(cfg.method, Method::QsdPbt | Method::Dvd) {
        return out;
    }
    let signal_rounds = rounds.saturating_sub(1);
    if signal_rounds < MIN_SIGNAL_ROUNDS {
        out.push(format!(
            "total_steps {total} is {rounds} round(s) of {per_round} env steps per agent \
             ({key} {} × env.num_envs {}), so {signal_rounds} round(s) carry a diversity \
             signal (the first has none) and `{}` trains mostly as `independent`; give \
             total_steps ≥ {} or lower {key} or env.num_envs",
            round_steps(cfg),
            cfg.env.num_envs.0,
            cfg.method.name(),
            per_round * (MIN_SIGNAL_ROUNDS + 1),
        ));
    }
    if cfg.method == Method::QsdPbt {
        let (lambda0, t0) = (cfg.lambda.lambda0.0, cfg.lambda.t0_for(total));
        // λ ≤ λ0 · exp(−t/t0) (the adaptive rule only lowers it), under the
        // floor from t = t0 · ln(1/floor) on.
        let gone = t0 * (1.0 / LAMBDA_FLOOR).ln();
        if lambda0 > 0.0 && gone < total as f64 / 2.0 {
            out.push(format!(
                "lambda.t0 {t0} leaves λ below {}% of lambda.lambda0 from step {} on, more \
                 than half of total_steps {total} (λ = λ0·exp(−t/t0), less with the adaptive \
                 rule); set lambda.t0 ≥ {} to keep the push for half the run",
                LAMBDA_FLOOR * 100.0,
                gone.round(),
                (total as f64 / 2.0 / (1.0 / LAMBDA_FLOOR).ln()).ceil(),
            ));
        }
    }
    out
}

/// PBT's exploitation (method `pbt`, and `qsd-pbt` with `lambda.exploit`)
/// is due every `pbt.interval` agent env steps; an interval past the
/// steps the run trains never comes, and the run trains as `independent`.
fn exploit_warning(cfg: &TrainConfig, trained: u64) -> Option<String> {
    let exploits = match cfg.method {
        Method::Pbt => "`pbt`",
        Method::QsdPbt if cfg.lambda.exploit => "`qsd-pbt` (lambda.exploit)",
        _ => return None,
    };
    let interval = cfg.pbt.interval_for(cfg.total_steps.0 as u64);
    if interval <= trained {
        return None;
    }
    let key = match cfg.pbt.interval_budget {
        Some(f) => format!("pbt.interval_budget {} (× total_steps: {interval})", f.0),
        None => format!("pbt.interval {interval}"),
    };
    Some(format!(
        "{key} is past the {trained} env steps per agent the run trains, so {exploits} never \
         exploits and trains as `independent`; lower it, or give pbt.interval_budget below 1 \
         (0.25: every quarter of the budget)"
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(extra: &str) -> TrainConfig {
        let yaml = format!(
            "env: {{ id: testbed/tunnel, num_envs: 4 }}\nbd: x.bd\n\
             diversity: {{ measure: mean_pairwise }}\n{extra}"
        );
        crate::train::config::parse(&yaml, "c.yaml", ".".into())
            .unwrap()
            .config
    }

    #[test]
    fn a_budget_of_one_signal_round_is_named_with_its_fix() {
        // 4 envs × 128 rollout steps = 512 per round: 1024 steps are 2 rounds.
        let w = warnings(&cfg("total_steps: 1024\nlambda: { t0: 100000 }\n"));
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].contains("1 round(s) carry a diversity signal")
                && w[0].contains("total_steps ≥ 1536"),
            "{w:?}"
        );
        assert!(warnings(&cfg("total_steps: 1536\nlambda: { t0: 100000 }\n")).is_empty());
        // TD3's round (the Pendulum case: 1000 × 4 envs in one round).
        let td3 = cfg(
            "total_steps: 3000\nbackbone: td3\ntd3: { learning_starts: 100 }\nlambda: { t0: 100000 }\n",
        );
        let w = warnings(&td3);
        assert!(
            w.len() == 2
                && w[0].contains("trains 4000 env steps per agent, 1000 past total_steps 3000")
                && w[1].contains("td3.round_steps 1000"),
            "{w:?}"
        );
        // Methods without a diversity signal do not warn of it.
        assert!(warnings(&cfg("total_steps: 1024\nmethod: independent\n")).is_empty());
        // 5 % past total_steps is said; less is not.
        let w = warnings(&cfg("total_steps: 1600\nmethod: independent\n"));
        assert!(
            w.len() == 1 && w[0].contains("448 past total_steps 1600"),
            "{w:?}"
        );
        assert!(warnings(&cfg("total_steps: 2000\nmethod: independent\n")).is_empty());
    }

    #[test]
    fn a_lambda_gone_before_half_the_budget_is_named_with_its_fix() {
        // Table 9's t0 = 2·10⁴ on a 10⁶-step run: below 1 % from 92,103 on.
        let w = warnings(&cfg("total_steps: 1000000\nlambda: { t0: 20000 }\n"));
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].contains("from step 92103") && w[0].contains("lambda.t0 ≥ 108574"),
            "{w:?}"
        );
        assert!(warnings(&cfg("total_steps: 1000000\nlambda: { t0: 108574 }\n")).is_empty());
    }

    #[test]
    fn an_exploitation_past_the_budget_is_named_with_its_fix() {
        // 2048 steps are 4 whole rounds: the default interval (20,000) never comes.
        let w = warnings(&cfg("total_steps: 2048\nmethod: pbt\n"));
        assert!(
            w.len() == 1
                && w[0].contains("pbt.interval 20000 is past the 2048 env steps")
                && w[0].contains("`pbt` never exploits"),
            "{w:?}"
        );
        let w = warnings(&cfg(
            "total_steps: 2048\nmethod: pbt\npbt: { interval_budget: 1.5 }\n",
        ));
        assert!(
            w.len() == 1 && w[0].contains("pbt.interval_budget 1.5 (× total_steps: 3072)"),
            "{w:?}"
        );
        // Due within the run (at the last round too) is fine.
        assert!(warnings(&cfg(
            "total_steps: 2048\nmethod: pbt\npbt: { interval: 2048 }\n"
        ))
        .is_empty());
        assert!(warnings(&cfg(
            "total_steps: 2048\nmethod: pbt\npbt: { interval_budget: 0.25 }\n"
        ))
        .is_empty());
        // qsd-pbt exploits only with lambda.exploit; other methods never do.
        let qsd = "total_steps: 100000\nmethod: qsd-pbt\npbt: { interval: 200000 }\n";
        assert!(warnings(&cfg(&format!("{qsd}lambda: {{ t0_budget: 1.0 }}\n"))).is_empty());
        let w = warnings(&cfg(&format!(
            "{qsd}lambda: {{ t0_budget: 1.0, exploit: true }}\n"
        )));
        assert!(
            w.len() == 1 && w[0].contains("`qsd-pbt` (lambda.exploit) never exploits"),
            "{w:?}"
        );
        assert!(warnings(&cfg("total_steps: 2048\nmethod: independent\n")).is_empty());
    }

    #[test]
    fn the_examples_as_shipped_do_not_warn() {
        for ex in ["testbed", "torque", "cartpole"] {
            let l =
                crate::train::load(std::path::Path::new(&format!("examples/{ex}.yaml"))).unwrap();
            assert!(
                warnings(&l.config).is_empty(),
                "{ex}: {:?}",
                warnings(&l.config)
            );
        }
    }
}
