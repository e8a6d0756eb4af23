//! The resume state's f64 scalars bit for bit: `state.json` shows the
//! monitor windows and the hyperparameters PBT perturbs as JSON numbers,
//! which serde_json's default parser may read one ULP off (its exact
//! parser, feature `float_roundtrip`, would change how every other JSON
//! number is read, the reference runs' losses among them). So the tensors
//! file also holds their bits — `exact.aJ.window` (per episode its return,
//! its BD's length and its entries) and `exact.aJ.hyper.NAME` — and a
//! resume reads those where present (a resume point of an earlier qsd has
//! only the JSON). Outside the `aJ.` names: no checkpoint carries them.

use super::AgentState;
use candle_core::{DType, Device, Tensor};
use std::collections::HashMap;

fn window_name(j: usize) -> String {
    format!("exact.a{j}.window")
}

fn hyper_name(j: usize, name: &str) -> String {
    format!("exact.a{j}.hyper.{name}")
}

/// Every agent's window and hyperparameters as exact f64 tensors.
pub fn tensors(agents: &[AgentState]) -> Result<Vec<(String, Tensor)>, String> {
    let mut out = Vec::new();
    let f64s = |v: Vec<f64>| {
        let n = v.len();
        Tensor::from_vec(v, n, &Device::Cpu).map_err(|e| e.to_string())
    };
    for (j, a) in agents.iter().enumerate() {
        let mut w = Vec::new();
        for (ret, bd) in &a.window {
            w.push(*ret);
            w.push(bd.len() as f64);
            w.extend(bd);
        }
        if !w.is_empty() {
            out.push((window_name(j), f64s(w)?));
        }
        for (name, v) in &a.hyper {
            out.push((hyper_name(j, name), f64s(vec![*v])?));
        }
    }
    Ok(out)
}

/// Replaces the JSON-read windows and hyperparameters of `agents` by their
/// exact copies in `map`, where it has them. A copy that does not match the
/// JSON (another resume point's) is an error.
pub fn apply(map: &HashMap<String, Tensor>, agents: &mut [AgentState]) -> Result<(), String> {
    let read = |name: &str| -> Result<Option<Vec<f64>>, String> {
        map.get(name)
            .map(|t| t.to_dtype(DType::F64).and_then(|t| t.to_vec1::<f64>()))
            .transpose()
            .map_err(|e| format!("`{name}`: {e}"))
    };
    let mismatch = |name: &str| {
        format!("`{name}` does not match state.json (files of different resume points?)")
    };
    for (j, a) in agents.iter_mut().enumerate() {
        let name = window_name(j);
        if let Some(w) = read(&name)? {
            let mut rest = &w[..];
            for (ret, bd) in a.window.iter_mut() {
                let (r, l) = match rest {
                    [r, l, tail @ ..] if *l as usize == bd.len() && tail.len() >= bd.len() => {
                        (*r, *l as usize)
                    }
                    _ => return Err(mismatch(&name)),
                };
                if !close(r, *ret)
                    || !rest[2..2 + l]
                        .iter()
                        .zip(bd.iter())
                        .all(|(x, y)| close(*x, *y))
                {
                    return Err(mismatch(&name));
                }
                *ret = r;
                bd.copy_from_slice(&rest[2..2 + l]);
                rest = &rest[2 + l..];
            }
            if !rest.is_empty() {
                return Err(mismatch(&name));
            }
        }
        for (h, v) in a.hyper.iter_mut() {
            let name = hyper_name(j, h);
            if let Some(x) = read(&name)? {
                match x[..] {
                    [x] if close(x, *v) => *v = x,
                    _ => return Err(mismatch(&name)),
                }
            }
        }
    }
    Ok(())
}

/// Equal up to the JSON parse's rounding (a few ULPs).
fn close(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a - b).abs() <= 1e-12 * a.abs().max(b.abs())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::VecDeque;

    fn agent(ret: f64, lr: f64) -> AgentState {
        AgentState {
            hyper: [("learning_rate".to_string(), lr)].into(),
            optimizer_steps: Default::default(),
            window: VecDeque::from([(ret, vec![0.25, ret / 3.0]), (1.0, vec![0.5, 0.1])]),
        }
    }

    /// The bits come back where the JSON's are one ULP off; a copy from
    /// another state is refused.
    #[test]
    fn exact_copies_replace_the_json_values_and_must_match_them() {
        let (ret, lr) = (0.1 + 0.2, 3e-4 * 1.2);
        let saved = vec![agent(ret, lr)];
        let map: HashMap<String, Tensor> = tensors(&saved).unwrap().into_iter().collect();
        let mut read = vec![agent(
            f64::from_bits(ret.to_bits() + 1),
            f64::from_bits(lr.to_bits() - 1),
        )];
        read[0].window[0].1[1] = f64::from_bits((ret / 3.0).to_bits() + 1);
        apply(&map, &mut read).unwrap();
        assert_eq!(read, saved);
        let mut other = vec![agent(2.0, lr)];
        let e = apply(&map, &mut other).unwrap_err();
        assert!(
            e.contains("exact.a0.window") && e.contains("does not match"),
            "{e}"
        );
    }
}
