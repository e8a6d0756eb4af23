//! Step rows: one env step laid out as the schema's streams, as the
//! streaming encoder and the exact evaluator read them.

use crate::compile::{Batch, Column, ColumnRef, EvalError, Evaluator};
use crate::env::{Action, StreamSource};
use crate::schema::{Schema, StreamType};

#[derive(Debug, Clone)]
pub struct RowLayout {
    /// Each stream's source, offset and width in the row, in schema order.
    fields: Vec<(StreamSource, usize, usize)>,
    pub width: usize,
    schema: Schema,
}

impl RowLayout {
    pub fn new(schema: &Schema) -> RowLayout {
        let mut off = 0;
        let fields = schema
            .streams
            .iter()
            .map(|s| {
                let w = s.ty.width();
                let f = (StreamSource::of(&s.name), off, w);
                off += w;
                f
            })
            .collect();
        RowLayout {
            fields,
            width: off,
            schema: schema.clone(),
        }
    }

    /// Fills `row` for one step: `obs` is the observation the action was chosen in.
    pub fn fill(
        &self,
        row: &mut [f64],
        action: &Action,
        obs: &[f64],
        step: &crate::env::Step,
    ) -> Result<(), String> {
        for ((src, off, w), stream) in self.fields.iter().zip(&self.schema.streams) {
            let value = src.value(action, obs, step).ok_or_else(|| {
                format!(
                    "env `{}` did not report stream `{}`",
                    self.schema.name, stream.name
                )
            })?;
            value.write_f64(&mut row[*off..*off + *w])?;
        }
        Ok(())
    }

    /// Evaluates whole episodes (rows laid end to end) with the exact evaluator.
    pub fn evaluate(
        &self,
        ev: &Evaluator,
        rows: &[f64],
        lengths: &[usize],
    ) -> Result<Vec<Vec<f64>>, EvalError> {
        let steps = rows.len() / self.width.max(1);
        let mut f64s: Vec<Vec<f64>> = Vec::new();
        let mut i64s: Vec<Vec<i64>> = Vec::new();
        let mut bools: Vec<Vec<bool>> = Vec::new();
        let mut kinds = Vec::new();
        for (s, (_, off, w)) in self.schema.streams.iter().zip(&self.fields) {
            let col = |k: usize| (0..steps).map(move |t| rows[t * self.width + off + k]);
            match s.ty {
                StreamType::Discrete(_) => {
                    i64s.push(col(0).map(|x| x as i64).collect());
                    kinds.push((1, i64s.len() - 1, *w));
                }
                StreamType::Bool => {
                    bools.push(col(0).map(|x| x != 0.0).collect());
                    kinds.push((2, bools.len() - 1, *w));
                }
                _ => {
                    let v: Vec<f64> = (0..steps)
                        .flat_map(|t| {
                            rows[t * self.width + off..t * self.width + off + w]
                                .iter()
                                .copied()
                        })
                        .collect();
                    f64s.push(v);
                    kinds.push((0, f64s.len() - 1, *w));
                }
            }
        }
        let columns = kinds
            .iter()
            .map(|&(k, i, w)| {
                let data = match k {
                    0 => ColumnRef::F64(&f64s[i]),
                    1 => ColumnRef::I64(&i64s[i]),
                    _ => ColumnRef::Bool(&bools[i]),
                };
                Some(Column { data, width: w })
            })
            .collect();
        ev.evaluate(&Batch {
            episode_lengths: lengths,
            columns,
        })
    }
}

#[cfg(test)]
mod row_tests {
    use super::*;
    use crate::env::StreamValue;

    #[test]
    fn the_env_reported_action_id_is_recorded() {
        let schema = crate::schema::builtin("atari").expect("atari schema");
        let layout = RowLayout::new(&schema);
        let mut row = vec![0.0; layout.width];
        let mut step = crate::env::Step {
            obs: vec![],
            reward: 1.0,
            terminated: false,
            truncated: false,
            info: vec![
                ("lives", StreamValue::Number(3.0)),
                ("ram", StreamValue::Vector(vec![0.0; 128])),
            ],
        };
        // Without a report, the agent's index is the action.
        layout
            .fill(&mut row, &Action::Discrete(3), &[], &step)
            .unwrap();
        assert_eq!(row[0], 3.0);
        // MsPacMan's minimal-set index 3 is LEFT, ALE id 4.
        step.info.push(("action", StreamValue::Id(4)));
        layout
            .fill(&mut row, &Action::Discrete(3), &[], &step)
            .unwrap();
        assert_eq!(row[0], 4.0);
        assert_eq!(row[1], 1.0);
    }
}
