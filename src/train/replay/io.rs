//! A replay buffer on disk, for `--resume`: one safetensors file per agent
//! holding the columns (`f32`, rows × width) and a `meta` tensor (`i64`:
//! capacity, cursor, pushed, then the four widths), written atomically
//! (`fsio::write_atomic_with`: temp file + rename), so a kill during the
//! write leaves the previous file whole. safetensors checks the header
//! and every tensor's byte range on load: a torn or foreign file is an
//! error that names it, never a silently shorter buffer.

use super::{ReplayBuffer, Widths};
use candle_core::{DType, Device, Tensor};
use std::collections::HashMap;
use std::path::Path;

/// Writes `buf` to `path` atomically.
pub fn save(path: &Path, buf: &ReplayBuffer) -> std::io::Result<()> {
    let w = buf.widths();
    let meta = [
        buf.capacity() as i64,
        buf.cursor() as i64,
        buf.pushed() as i64,
        w.obs as i64,
        w.feats as i64,
        w.act as i64,
        w.bd as i64,
    ];
    let mut map = HashMap::new();
    let err = std::io::Error::other;
    map.insert(
        "meta".to_string(),
        Tensor::new(&meta[..], &Device::Cpu).map_err(err)?,
    );
    for (name, width, data) in buf.columns() {
        let rows = buf.len();
        let t =
            Tensor::from_slice(&data[..rows * width], (rows, width), &Device::Cpu).map_err(err)?;
        map.insert(name.to_string(), t);
    }
    crate::fsio::write_atomic_with(path, ".safetensors", |_, tmp| {
        candle_core::safetensors::save(&map, tmp).map_err(std::io::Error::other)
    })
}

/// Reads a buffer written by [`save`] for an agent of `widths` and
/// `capacity` (the run's config); any mismatch or damage is an error that
/// names `path`.
pub fn load(path: &Path, widths: Widths, capacity: usize) -> Result<ReplayBuffer, String> {
    let at = |msg: String| format!("{}: {msg}", path.display());
    if !path.exists() {
        return Err(at("the replay buffer file is missing (the resume state needs it; start the run afresh without --resume)".into()));
    }
    let map = candle_core::safetensors::load(path, &Device::Cpu).map_err(|e| {
        at(format!(
            "not a readable replay buffer (torn or damaged?): {e}"
        ))
    })?;
    let meta = map
        .get("meta")
        .ok_or_else(|| at("no `meta` tensor: not a qsd replay buffer".into()))?;
    let meta: Vec<i64> = meta
        .to_dtype(DType::I64)
        .and_then(|m| m.to_vec1())
        .map_err(|e| at(format!("a bad `meta` tensor: {e}")))?;
    let [cap, cursor, pushed, obs, feats, act, bd] = meta[..] else {
        return Err(at(format!("`meta` has {} entries, expected 7", meta.len())));
    };
    let stored = Widths {
        obs: obs as usize,
        feats: feats as usize,
        act: act as usize,
        bd: bd as usize,
    };
    if stored != widths || cap as usize != capacity {
        return Err(at(format!(
            "written for widths {stored:?} and capacity {cap}, the run has {widths:?} and {capacity}"
        )));
    }
    let mut cols = Vec::new();
    for (name, t) in map {
        if name == "meta" {
            continue;
        }
        let data = t
            .to_dtype(DType::F32)
            .and_then(|t| t.flatten_all())
            .and_then(|t| t.to_vec1::<f32>())
            .map_err(|e| at(format!("the column `{name}`: {e}")))?;
        cols.push((name, data));
    }
    ReplayBuffer::from_columns(widths, capacity, cursor as usize, pushed as u64, cols).map_err(at)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::replay::Transition;

    const W: Widths = Widths {
        obs: 2,
        feats: 1,
        act: 1,
        bd: 1,
    };

    fn filled(n: usize) -> ReplayBuffer {
        let mut buf = ReplayBuffer::new(W, 8);
        for k in 0..n {
            let x = k as f32;
            let ended = k % 4 == 3;
            buf.push(&Transition {
                obs: &[x, 1.0],
                feats: &[x],
                action: &[0.5],
                reward: x,
                terminated: false,
                ended,
                next_obs: &[x + 1.0, 1.0],
                next_feats: &[x + 1.0],
                final_bd: ended.then_some(&[x][..]),
            })
            .unwrap();
        }
        buf
    }

    #[test]
    fn round_trips_partly_filled_and_wrapped_buffers() {
        let dir = tempfile::tempdir().unwrap();
        for n in [0, 5, 13] {
            let path = dir.path().join(format!("buf{n}.safetensors"));
            let buf = filled(n);
            save(&path, &buf).unwrap();
            assert_eq!(load(&path, W, 8).unwrap(), buf, "{n} transitions");
        }
    }

    #[test]
    fn torn_missing_or_foreign_files_are_errors_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("agent0.safetensors");
        let e = load(&path, W, 8).unwrap_err();
        assert!(
            e.contains("agent0.safetensors") && e.contains("missing"),
            "{e}"
        );
        save(&path, &filled(13)).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 9]).unwrap();
        let e = load(&path, W, 8).unwrap_err();
        assert!(
            e.contains("agent0.safetensors") && e.contains("torn"),
            "{e}"
        );
        std::fs::write(&path, &bytes).unwrap();
        let e = load(&path, W, 16).unwrap_err();
        assert!(e.contains("capacity 8"), "{e}");
        assert!(load(&path, W, 8).is_ok());
    }
}
