//! Which value of an env step goes to which schema stream: the one mapping
//! that the trainer's step rows (`train::rows`) and the recorder of
//! `qsd rollout` / `qsd cross-eval` (`cli::play`) both read, so that what is
//! trained on and what is recorded cannot drift apart.

use super::{Action, Step, StreamValue};

/// Where a schema stream's value comes from in one step, resolved once from
/// the stream's name so the per-step lookup does not compare strings for the
/// fixed streams.
#[derive(Debug, Clone, PartialEq)]
pub enum StreamSource {
    /// The action played: the env's own report in `Step::info` when it makes
    /// one, else the action passed to `step`.
    Action,
    Reward,
    /// The observation the action was chosen in (the previous step's).
    Obs,
    /// A named entry of `Step::info`.
    Info(String),
}

/// One stream's value in one step, borrowed from the step where it can be.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepValue<'a> {
    Number(f64),
    Bool(bool),
    Id(i64),
    Vector(&'a [f64]),
}

impl StreamSource {
    pub fn of(name: &str) -> StreamSource {
        match name {
            "action" => StreamSource::Action,
            "reward" => StreamSource::Reward,
            "obs" => StreamSource::Obs,
            other => StreamSource::Info(other.to_string()),
        }
    }

    /// The stream's value in `step`, played with `action` from `obs`;
    /// `None` when the env did not report an info stream.
    pub fn value<'a>(
        &self,
        action: &'a Action,
        obs: &'a [f64],
        step: &'a Step,
    ) -> Option<StepValue<'a>> {
        let info = |name: &str| step.info.iter().find(|(n, _)| *n == name).map(|(_, v)| v);
        Some(match self {
            // The env's own report wins: Atari maps a minimal-set index to its
            // ALE id, and the `.bd` schema speaks ALE ids (`action has LEFT`).
            StreamSource::Action => match info("action") {
                Some(v) => borrow(v),
                None => match action {
                    Action::Discrete(a) => StepValue::Id(*a as i64),
                    Action::Continuous(v) => StepValue::Vector(v),
                },
            },
            StreamSource::Reward => StepValue::Number(step.reward),
            StreamSource::Obs => StepValue::Vector(obs),
            StreamSource::Info(name) => borrow(info(name)?),
        })
    }
}

fn borrow(v: &StreamValue) -> StepValue<'_> {
    match v {
        StreamValue::Number(x) => StepValue::Number(*x),
        StreamValue::Bool(b) => StepValue::Bool(*b),
        StreamValue::Id(i) => StepValue::Id(*i),
        StreamValue::Vector(v) => StepValue::Vector(v),
    }
}

impl StepValue<'_> {
    /// Writes the value as reals into `dst` (a bool as 0 or 1, an id as its
    /// number), the step-row encoding; an error when the widths differ.
    pub fn write_f64(&self, dst: &mut [f64]) -> Result<(), String> {
        let one;
        let v: &[f64] = match *self {
            StepValue::Number(x) => {
                one = [x];
                &one
            }
            StepValue::Bool(b) => {
                one = [f64::from(u8::from(b))];
                &one
            }
            StepValue::Id(i) => {
                one = [i as f64];
                &one
            }
            StepValue::Vector(v) => v,
        };
        if v.len() != dst.len() {
            return Err(format!(
                "a stream has width {}, expected {}",
                v.len(),
                dst.len()
            ));
        }
        dst.copy_from_slice(v);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(info: Vec<(&'static str, StreamValue)>) -> Step {
        Step {
            obs: vec![9.0],
            reward: 1.5,
            terminated: false,
            truncated: false,
            info,
        }
    }

    #[test]
    fn the_env_reported_action_wins_over_the_played_one() {
        let played = Action::Discrete(3);
        let plain = step(vec![]);
        let src = StreamSource::of("action");
        assert_eq!(src.value(&played, &[], &plain), Some(StepValue::Id(3)));
        // MsPacMan's minimal-set index 3 is LEFT, ALE id 4.
        let atari = step(vec![("action", StreamValue::Id(4))]);
        assert_eq!(src.value(&played, &[], &atari), Some(StepValue::Id(4)));
    }

    #[test]
    fn fixed_and_info_streams_map_and_a_missing_one_is_none() {
        let s = step(vec![("lives", StreamValue::Bool(true))]);
        let a = Action::Continuous(vec![0.5, -0.5]);
        let prev = [2.0, 3.0];
        assert_eq!(
            StreamSource::of("action").value(&a, &prev, &s),
            Some(StepValue::Vector(&[0.5, -0.5]))
        );
        assert_eq!(
            StreamSource::of("obs").value(&a, &prev, &s),
            Some(StepValue::Vector(&prev))
        );
        assert_eq!(
            StreamSource::of("reward").value(&a, &prev, &s),
            Some(StepValue::Number(1.5))
        );
        let lives = StreamSource::of("lives").value(&a, &prev, &s).unwrap();
        let mut dst = [7.0];
        lives.write_f64(&mut dst).unwrap();
        assert_eq!(dst, [1.0]);
        assert_eq!(StreamSource::of("ram").value(&a, &prev, &s), None);
        let err = StepValue::Vector(&prev).write_f64(&mut dst).unwrap_err();
        assert_eq!(err, "a stream has width 2, expected 1");
    }
}
