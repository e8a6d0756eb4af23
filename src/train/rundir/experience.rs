//! Experience files (TD3's replay buffers, `Backbone::save_experience`) as
//! messages between ranks: rank 0 alone writes the run directory, so at an
//! archive point the other ranks send their agents' files to it, and on
//! `--resume` rank 0 reads them and sends each rank its agents' files. The
//! files travel whole, as bytes (a `u8` tensor per file, named
//! `exp/NAME`), so what rank 0 writes is exactly what the agent wrote.

use super::experience_prefix;
use crate::train::backbone::Backbone;
use candle_core::{Device, Tensor};
use std::collections::HashMap;
use std::path::Path;

/// The tensor-name prefix of an experience file in a message.
const TAG: &str = "exp/";

/// Experience files as a message's named tensors, and the files' names.
pub type Packed = (Vec<(String, Tensor)>, Vec<String>);

/// Whether the experience file `name` belongs to agent `j` at `iteration`:
/// its name is `exp-ITERATION-aJ.` followed by the backbone's suffix.
pub fn belongs_to(name: &str, iteration: u64, j: usize) -> bool {
    name.starts_with(&format!("exp-{iteration}-a{j}."))
}

/// Agents `first`, `first + 1`, … (`agents`) write their experience into a
/// temporary directory; returns the files as named tensors for a message,
/// in agent order, and their names.
pub fn pack_agents(
    agents: &[Box<dyn Backbone>],
    first: usize,
    iteration: u64,
) -> Result<Packed, String> {
    let tmp = tempfile::tempdir().map_err(|e| format!("a temporary directory: {e}"))?;
    std::fs::create_dir_all(tmp.path().join("state"))
        .map_err(|e| format!("{}: {e}", tmp.path().display()))?;
    let mut names = Vec::new();
    for (i, a) in agents.iter().enumerate() {
        for f in a.save_experience(&experience_prefix(tmp.path(), iteration, first + i))? {
            let name = f
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .ok_or_else(|| format!("{}: not a file name", f.display()))?;
            names.push(name);
        }
    }
    let files = pack_files(&tmp.path().join("state"), &names)?;
    Ok((files, names))
}

/// The files `names` under `sdir` (a run's `state/`) as named tensors.
pub fn pack_files(sdir: &Path, names: &[String]) -> Result<Vec<(String, Tensor)>, String> {
    names
        .iter()
        .map(|name| {
            let path = sdir.join(name);
            let bytes = std::fs::read(&path).map_err(|e| {
                format!(
                    "{}: {e} (the resume state lists this experience file; start the run \
                     afresh without --resume)",
                    path.display()
                )
            })?;
            let n = bytes.len();
            let t = Tensor::from_vec(bytes, n, &Device::Cpu)
                .map_err(|e| format!("{}: {e}", path.display()))?;
            Ok((format!("{TAG}{name}"), t))
        })
        .collect()
}

/// Takes the experience files out of a message's tensors (the rest stay).
pub fn take_files(tensors: &mut HashMap<String, Tensor>) -> Result<Vec<(String, Vec<u8>)>, String> {
    let keys: Vec<String> = tensors
        .keys()
        .filter(|k| k.starts_with(TAG))
        .cloned()
        .collect();
    let mut out = Vec::with_capacity(keys.len());
    for k in keys {
        let t = tensors.remove(&k).ok_or("a message lost a file")?;
        let name = k[TAG.len()..].to_string();
        // A name from another rank becomes a path under `state/`: a plain
        // file name only.
        if name.is_empty() || name.contains('/') || name.starts_with('.') {
            return Err(format!("an experience file named `{name}` in a message"));
        }
        let bytes = t
            .to_vec1::<u8>()
            .map_err(|e| format!("the experience file `{name}`: {e}"))?;
        out.push((name, bytes));
    }
    Ok(out)
}

/// Writes `files` under `dir`'s `state/`, each atomically.
pub fn write_files(dir: &Path, files: &[(String, Vec<u8>)]) -> Result<(), String> {
    let sdir = dir.join("state");
    std::fs::create_dir_all(&sdir).map_err(|e| format!("{}: {e}", sdir.display()))?;
    for (name, bytes) in files {
        let path = sdir.join(name);
        crate::fsio::write_atomic(&path, bytes).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_cross_as_tensors_bit_exactly_and_names_are_checked() {
        let d = tempfile::tempdir().unwrap();
        let sdir = d.path().join("state");
        std::fs::create_dir_all(&sdir).unwrap();
        let bytes: Vec<u8> = (0..=255u8).chain([0, 7, 255]).collect();
        std::fs::write(sdir.join("exp-3-a10.replay.safetensors"), &bytes).unwrap();
        let names = vec!["exp-3-a10.replay.safetensors".to_string()];
        let packed = pack_files(&sdir, &names).unwrap();
        let mut map: HashMap<String, Tensor> = packed.into_iter().collect();
        let other = Tensor::new(&[1f32], &Device::Cpu).unwrap();
        map.insert("a0.pi.w".into(), other);
        let files = take_files(&mut map).unwrap();
        assert_eq!(files, vec![(names[0].clone(), bytes.clone())]);
        assert_eq!(map.len(), 1, "the parameters stay");
        let out = tempfile::tempdir().unwrap();
        write_files(out.path(), &files).unwrap();
        assert_eq!(
            std::fs::read(out.path().join("state").join(&names[0])).unwrap(),
            bytes
        );

        assert!(belongs_to(&names[0], 3, 10));
        assert!(!belongs_to(&names[0], 3, 1), "a1 is not a10");
        assert!(!belongs_to(&names[0], 30, 10));

        let e = pack_files(&sdir, &["exp-3-a2.replay.safetensors".into()]).unwrap_err();
        assert!(
            e.contains("exp-3-a2.replay.safetensors") && e.contains("afresh"),
            "{e}"
        );
        let bad = Tensor::from_vec(vec![1u8], 1, &Device::Cpu).unwrap();
        let mut evil = HashMap::from([("exp/../config.yaml".to_string(), bad)]);
        assert!(take_files(&mut evil)
            .unwrap_err()
            .contains("../config.yaml"));
    }
}
