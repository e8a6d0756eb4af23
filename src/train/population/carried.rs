//! The agents' envs mid-episode in the resume point, so that a resumed run
//! continues the episodes the interrupted one was playing (issue 26): per
//! agent one blob ([`Envs::save_state`]: each env's own state with its RNG
//! position, each encoder's accumulators, the current observations and
//! partial returns), stored as a `u8` tensor `envs.aJ` in the resume
//! tensors file, so it is written atomically with the rest and moves
//! between ranks with the agents' tensors. Outside the `aJ.` names, so no
//! checkpoint and no PBT copy carries it.

use super::TrainError;
use crate::train::experience::Envs;
use candle_core::{Device, Tensor};
use std::collections::HashMap;

fn name(j: usize) -> String {
    format!("envs.a{j}")
}

/// Agents `first`, `first + 1`, …'s env states as resume tensors; none when
/// some agent's envs cannot save their state (envs made in Python).
pub fn tensors(envs: &[Envs], first: usize) -> Result<Vec<(String, Tensor)>, TrainError> {
    let mut out = Vec::with_capacity(envs.len());
    for (i, e) in envs.iter().enumerate() {
        let Some(blob) = e.save_state() else {
            return Ok(Vec::new());
        };
        let n = blob.len();
        let t = Tensor::from_vec(blob, n, &Device::Cpu)
            .map_err(|x| TrainError::Internal(format!("agent {}'s env state: {x}", first + i)))?;
        out.push((name(first + i), t));
    }
    Ok(out)
}

/// What [`restore`] did.
#[derive(Debug, PartialEq)]
pub enum Restored {
    /// Every agent's envs continue their episodes.
    Exactly,
    /// The resume point holds no env state (`why`); the envs start fresh
    /// episodes, a valid run but not the uninterrupted one.
    Fresh(&'static str),
}

/// Restores agents `first`, `first + 1`, …'s envs from the resume tensors
/// `map` (of the resume point in `file`, for errors). A state that does
/// not fit (another env, spec, build or env version, or damaged) is an
/// error naming the agent; a resume point with the states of only some
/// agents is an error too.
pub fn restore(
    envs: &mut [Envs],
    map: &HashMap<String, Tensor>,
    first: usize,
    file: &std::path::Path,
) -> Result<Restored, TrainError> {
    let at = |j: usize, m: String| {
        TrainError::Io(format!("{}: agent {j}'s env state: {m}", file.display()))
    };
    let saved: Vec<Option<&Tensor>> = (0..envs.len()).map(|i| map.get(&name(first + i))).collect();
    if saved.iter().all(Option::is_none) {
        let can_save = envs.iter().all(|e| e.save_state().is_some());
        return Ok(Restored::Fresh(match can_save {
            true => "the resume point was written by an earlier qsd, which did not save the envs",
            false => "these envs (made outside qsd, e.g. in Python) cannot save their state",
        }));
    }
    for (i, (e, t)) in envs.iter_mut().zip(saved).enumerate() {
        let j = first + i;
        let t = t.ok_or_else(|| at(j, "missing (the resume point holds other agents')".into()))?;
        let blob: Vec<u8> = t.to_vec1().map_err(|x| at(j, x.to_string()))?;
        e.load_state(&blob).map_err(|x| at(j, x.to_string()))?;
    }
    Ok(Restored::Exactly)
}
