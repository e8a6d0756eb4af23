//! Vector steps as rows of f64 for an all-gather (QD-PG's shared replay
//! buffer learns from every offspring's play, on every rank): the fields the
//! replay buffer and the descriptor archive read — observations, features,
//! actions, rewards, episode ends, final BDs — bit-exactly (f32 and f64
//! both cross as f64). The estimators' extras (dense BD credit, action
//! sensitivities and effects) are not sent: the shared learner reads none.

use crate::env::Action;
use crate::train::experience::Step;

/// Appends `values`, after their count.
fn push_list<T: Copy + Into<f64>>(row: &mut Vec<f64>, values: &[T]) {
    row.push(values.len() as f64);
    row.extend(values.iter().map(|&v| v.into()));
}

/// One agent's steps of a round as a row: their count, then each step's
/// fields.
pub fn encode(steps: &[Step]) -> Vec<f64> {
    let mut row = vec![steps.len() as f64];
    for s in steps {
        encode_step(s, &mut row);
    }
    row
}

fn encode_step(s: &Step, row: &mut Vec<f64>) {
    row.push(s.envs as f64);
    for v in [&s.obs, &s.feats, &s.next_obs, &s.next_feats] {
        push_list(row, v);
    }
    push_list(row, &s.rewards);
    let flags = |v: &[bool]| -> Vec<f64> { v.iter().map(|&b| f64::from(u8::from(b))).collect() };
    push_list(row, &flags(&s.terminated));
    push_list(row, &flags(&s.truncated));
    row.push(s.actions.len() as f64);
    for a in &s.actions {
        match a {
            // A discrete action as its index after a −1 tag.
            Action::Discrete(i) => row.extend([-1.0, *i as f64]),
            Action::Continuous(v) => push_list(row, v),
        }
    }
    row.push(s.final_bd.len() as f64);
    for b in &s.final_bd {
        match b {
            None => row.push(-1.0),
            Some(b) => push_list(row, b),
        }
    }
}

/// Reads a row written by [`encode`].
struct Reader<'r> {
    row: &'r [f64],
}

type Torn = String;

impl Reader<'_> {
    fn one(&mut self) -> Result<f64, Torn> {
        let (&v, rest) = self
            .row
            .split_first()
            .ok_or("a gathered step row is torn")?;
        self.row = rest;
        Ok(v)
    }

    fn count(&mut self) -> Result<usize, Torn> {
        let v = self.one()?;
        match v >= 0.0 && v.fract() == 0.0 {
            true => Ok(v as usize),
            false => Err(format!("a gathered step row has a bad count {v}")),
        }
    }

    fn values(&mut self, n: usize) -> Result<&[f64], Torn> {
        let vals = self.row.get(..n).ok_or("a gathered step row is torn")?;
        self.row = &self.row[n..];
        Ok(vals)
    }

    fn list(&mut self) -> Result<Vec<f64>, Torn> {
        let n = self.count()?;
        Ok(self.values(n)?.to_vec())
    }

    fn list_f32(&mut self) -> Result<Vec<f32>, Torn> {
        Ok(self.list()?.into_iter().map(|v| v as f32).collect())
    }

    fn flags(&mut self) -> Result<Vec<bool>, Torn> {
        Ok(self.list()?.into_iter().map(|v| v != 0.0).collect())
    }

    /// A list, or `None` for a −1 tag.
    fn tagged(&mut self) -> Result<Option<Vec<f64>>, Torn> {
        match self.row.first() == Some(&-1.0) {
            true => {
                self.one()?;
                Ok(None)
            }
            false => self.list().map(Some),
        }
    }

    fn step(&mut self) -> Result<Step, Torn> {
        let envs = self.count()?;
        let (obs, feats) = (self.list_f32()?, self.list_f32()?);
        let (next_obs, next_feats) = (self.list_f32()?, self.list_f32()?);
        let rewards = self.list()?;
        let (terminated, truncated) = (self.flags()?, self.flags()?);
        let actions = (0..self.count()?)
            .map(|_| match self.tagged()? {
                None => Ok(Action::Discrete(self.count()?)),
                Some(v) => Ok(Action::Continuous(v)),
            })
            .collect::<Result<_, Torn>>()?;
        let final_bd = (0..self.count()?)
            .map(|_| self.tagged())
            .collect::<Result<_, Torn>>()?;
        Ok(Step {
            envs,
            obs,
            feats,
            actions,
            rewards,
            terminated,
            truncated,
            next_obs,
            next_feats,
            final_bd,
            ..Step::default()
        })
    }
}

/// One agent's steps from its row (what [`encode`] wrote).
pub fn decode(row: &[f64]) -> Result<Vec<Step>, Torn> {
    let mut r = Reader { row };
    let steps = (0..r.count()?)
        .map(|_| r.step())
        .collect::<Result<Vec<_>, _>>()?;
    match r.row.is_empty() {
        true => Ok(steps),
        false => Err("a gathered step row has trailing values".into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two envs, one of them ending with a final BD; values whose bits must
    /// survive (f32 through f64, a subnormal, −0).
    fn step(t: usize) -> Step {
        let x = |i: usize| (t * 10 + i) as f32 * 0.1 + f32::EPSILON;
        Step {
            envs: 2,
            obs: vec![x(0), -0.0, x(2), f32::MIN_POSITIVE / 2.0],
            feats: vec![x(4), x(5)],
            actions: vec![
                Action::Continuous(vec![0.25, -1.0 / 3.0]),
                Action::Continuous(vec![1.0, f64::MIN_POSITIVE]),
            ],
            rewards: vec![0.1 + t as f64, -2.5],
            terminated: vec![false, t == 1],
            truncated: vec![t == 0, false],
            next_obs: vec![x(6), x(7), x(8), x(9)],
            next_feats: vec![x(10), x(11)],
            final_bd: vec![None, Some(vec![0.5, 1.0 / 7.0])],
            ..Step::default()
        }
    }

    fn bits(s: &Step) -> String {
        let f32s = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        format!(
            "{} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?}",
            s.envs,
            f32s(&s.obs),
            f32s(&s.feats),
            f32s(&s.next_obs),
            f32s(&s.next_feats),
            s.actions,
            s.rewards.iter().map(|r| r.to_bits()).collect::<Vec<_>>(),
            s.terminated,
            s.truncated,
            s.final_bd,
            s.final_bd
                .iter()
                .flatten()
                .flatten()
                .map(|v| v.to_bits())
                .collect::<Vec<_>>()
        )
    }

    #[test]
    fn steps_cross_as_a_row_bit_for_bit() {
        let steps: Vec<Step> = (0..3).map(step).collect();
        let back = decode(&encode(&steps)).unwrap();
        assert_eq!(back.len(), 3);
        for (a, b) in steps.iter().zip(&back) {
            assert_eq!(bits(a), bits(b));
        }
        let mut discrete = step(0);
        discrete.actions = vec![Action::Discrete(3), Action::Discrete(0)];
        let row = encode(std::slice::from_ref(&discrete));
        assert_eq!(bits(&decode(&row).unwrap()[0]), bits(&discrete));
    }

    #[test]
    fn a_torn_row_is_an_error() {
        let mut row = encode(&[step(0)]);
        let e = decode(&row[..row.len() - 1]).unwrap_err();
        assert!(e.contains("torn"), "{e}");
        row.push(0.0);
        assert!(decode(&row).unwrap_err().contains("trailing"));
        assert!(decode(&[1.5]).unwrap_err().contains("bad count"));
    }
}
