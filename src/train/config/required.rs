//! The sections every training config must have, checked before serde reads
//! the config: serde's "missing field `diversity`" names neither what the
//! section is for nor what to write, so each missing one is an error with an
//! example snippet to paste (issue 24).

use crate::yaml::{self, ConfigError, Location, Problem};

/// Each required top-level key, what it is, and a snippet that sets it.
const REQUIRED: [(&str, &str, &str); 4] = [
    (
        "env",
        "the environment the agents train on",
        "env:\n  id: cartpole        # `qsd envs` lists the ids\n  num_envs: 4",
    ),
    (
        "bd",
        "the `.bd` spec of the behaviour descriptors, relative to this file",
        "bd: bd_specs/cartpole.bd",
    ),
    (
        "diversity",
        "the diversity measure over the population's BDs: qsd-pbt and dvd train \
         with it and `qsd score` scores the run's archive with it, so every method \
         needs one (docs/diversity.md)",
        "diversity:\n  measure: mean_pairwise   # or dpp",
    ),
    (
        "total_steps",
        "the env steps per agent for the whole run",
        "total_steps: 100000",
    ),
];

/// The first required section missing from the config's top-level mapping,
/// as an error at that mapping's first key. Text that is not a mapping (or
/// not YAML) is left to serde, whose error says what it is.
pub(super) fn check(src: &str, file: &str) -> Result<(), ConfigError> {
    let Ok(serde_yaml::Value::Mapping(top)) = serde_yaml::from_str::<serde_yaml::Value>(src) else {
        return Ok(());
    };
    let Some((key, what, snippet)) = REQUIRED.iter().find(|(key, ..)| !top.contains_key(*key))
    else {
        return Ok(());
    };
    let first = top.keys().next().and_then(|k| k.as_str());
    // The mapping's first key, where the section belongs beside it (the
    // text's start when that key cannot be found again, e.g. not a string).
    let at = first
        .and_then(|k| yaml::locate_key(src, &[k]))
        .unwrap_or(Location { line: 1, column: 1 });
    let snippet = snippet.replace('\n', "\n    ");
    Err(ConfigError::Invalid {
        file: file.to_string(),
        at: Some(at),
        problem: Box::new(Problem::Other {
            message: format!(
                "the config has no `{key}:` section ({what}); add one at the top level, \
                 e.g.\n\n    {snippet}\n"
            ),
        }),
    })
}

#[cfg(test)]
mod tests {
    use super::super::tests::{err, OK};

    #[test]
    fn a_config_without_diversity_names_the_section_with_an_example() {
        let src = OK.replace("diversity: { measure: mean_pairwise }\n", "");
        let src = format!("# the issue's Pendulum config\n{src}");
        let e = err(&src);
        assert!(
            e.starts_with("c.yaml:2:1: the config has no `diversity:` section")
                && e.contains("every method needs one")
                && e.contains("\n    diversity:\n      measure: mean_pairwise   # or dpp"),
            "{e}"
        );
        // The snippet, pasted in, makes the config parse.
        let fixed = format!("{src}diversity:\n  measure: mean_pairwise   # or dpp\n");
        super::super::parse(&fixed, "c.yaml", ".".into()).unwrap();
    }

    #[test]
    fn each_required_section_is_named_and_other_text_is_left_to_serde() {
        for (key, line) in [
            ("env", "env: { id: testbed/tunnel }\n"),
            ("bd", "bd: t.bd\n"),
            ("total_steps", "total_steps: 1000\n"),
        ] {
            let e = err(&OK.replace(line, ""));
            assert!(
                e.contains(&format!("has no `{key}:` section")),
                "{key}: {e}"
            );
        }
        // Not a mapping: serde's own message.
        let e = err("- a list\n");
        assert!(!e.contains("has no"), "{e}");
    }
}
