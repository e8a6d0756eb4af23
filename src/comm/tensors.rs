//! Named tensors as bytes for the exchanges that move an agent (PBT's copy of
//! a top agent into a bottom one on another rank, guidance's frozen best
//! agent, the resume state gathered to rank 0): the safetensors format, the
//! one the checkpoints use, so values cross bit-exactly with their names,
//! dtypes and shapes. A message may carry a text note beside the tensors
//! (the scalars that go with them, as JSON) in the format's metadata.

use candle_core::{Device, Tensor};
use std::collections::HashMap;

/// The metadata key of a message's note.
const NOTE: &str = "qsd.note";

/// Encodes named tensors (names must be unique) and a note.
pub fn to_bytes(tensors: &[(String, Tensor)], note: &str) -> Result<Vec<u8>, String> {
    let mut seen = std::collections::HashSet::new();
    if let Some((n, _)) = tensors.iter().find(|(n, _)| !seen.insert(n.as_str())) {
        return Err(format!("tensor `{n}` is named twice"));
    }
    let map: HashMap<String, Tensor> = tensors.iter().cloned().collect();
    let meta = HashMap::from([(NOTE.to_string(), note.to_string())]);
    safetensors::tensor::serialize(&map, Some(meta)).map_err(|e| e.to_string())
}

/// Decodes bytes from [`to_bytes`] onto the CPU: the tensors and the note.
pub fn from_bytes(bytes: &[u8]) -> Result<(HashMap<String, Tensor>, String), String> {
    let bad = |e: String| format!("received tensors are unreadable: {e}");
    let (_, meta) =
        safetensors::SafeTensors::read_metadata(bytes).map_err(|e| bad(e.to_string()))?;
    let note = meta
        .metadata()
        .as_ref()
        .and_then(|m| m.get(NOTE).cloned())
        .unwrap_or_default();
    let map = candle_core::safetensors::load_buffer(bytes, &Device::Cpu)
        .map_err(|e| bad(e.to_string()))?;
    Ok((map, note))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn named_tensors_round_trip_bit_exactly() {
        let w = Tensor::new(
            &[[1.5f32, -0.0], [f32::MIN_POSITIVE, 3.25e-30]],
            &Device::Cpu,
        )
        .unwrap();
        let t = Tensor::new(&[7u32], &Device::Cpu).unwrap();
        let b = to_bytes(
            &[("pi.w".into(), w.clone()), ("adam.t".into(), t)],
            "{\"lr\":0.5}",
        )
        .unwrap();
        let (m, note) = from_bytes(&b).unwrap();
        assert_eq!(note, "{\"lr\":0.5}");
        let back: Vec<Vec<f32>> = m["pi.w"].to_vec2().unwrap();
        let want: Vec<Vec<f32>> = w.to_vec2().unwrap();
        let bits =
            |v: &Vec<Vec<f32>>| -> Vec<u32> { v.iter().flatten().map(|x| x.to_bits()).collect() };
        assert_eq!(bits(&back), bits(&want));
        assert_eq!(m["adam.t"].to_vec1::<u32>().unwrap(), vec![7]);
    }

    #[test]
    fn duplicate_names_and_torn_bytes_are_errors() {
        let t = Tensor::new(&[1f32], &Device::Cpu).unwrap();
        let e = to_bytes(&[("a".into(), t.clone()), ("a".into(), t.clone())], "").unwrap_err();
        assert!(e.contains("`a` is named twice"), "{e}");
        let b = to_bytes(&[("a".into(), t)], "").unwrap();
        let e = from_bytes(&b[..b.len() - 2]).unwrap_err();
        assert!(e.contains("unreadable"), "{e}");
    }
}
