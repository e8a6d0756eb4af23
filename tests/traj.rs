//! Trajectory files: round trips, NumPy-made files, and every error case.

use qsd::schema::{Bounds, DiscreteSet, Schema, Stream, StreamType};
use qsd::traj::{self, Column, ColumnData, TrajError, TrajSet};
use std::io::Write;
use std::path::{Path, PathBuf};

const ALE: [&str; 18] = qsd::schema::builtins::ALE_ACTIONS;

fn schema() -> Schema {
    let s = |name: &str, ty| Stream {
        name: name.into(),
        ty,
        doc: String::new(),
    };
    Schema {
        name: "test".into(),
        streams: vec![
            s(
                "action",
                StreamType::Discrete(DiscreteSet::new(
                    ALE.iter().map(|a| a.to_string()).collect(),
                )),
            ),
            s("reward", StreamType::Number(None)),
            s("done", StreamType::Bool),
            s(
                "obs",
                StreamType::Vector {
                    len: 3,
                    bounds: Some(Bounds::new(-10.0, 10.0)),
                },
            ),
            s(
                "ram",
                StreamType::Vector {
                    len: 4,
                    bounds: None,
                },
            ),
        ],
    }
}

const ALL: [&str; 4] = ["action", "reward", "done", "obs"];

fn sample() -> TrajSet {
    let mut set = TrajSet {
        episode_lengths: vec![3, 2],
        columns: Default::default(),
    };
    let col = |width, data| Column { width, data };
    set.columns.insert(
        "action".into(),
        col(1, ColumnData::I64(vec![0, 4, 3, 1, 17])),
    );
    set.columns.insert(
        "reward".into(),
        col(1, ColumnData::F64(vec![0.5, 1.0, -2.0, 0.0, 3.25])),
    );
    set.columns.insert(
        "done".into(),
        col(1, ColumnData::Bool(vec![false, false, true, false, true])),
    );
    set.columns.insert(
        "obs".into(),
        col(
            3,
            ColumnData::F64((0..15).map(|i| i as f64 / 4.0).collect()),
        ),
    );
    set
}

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

#[test]
fn offsets_and_total() {
    let s = sample();
    assert_eq!(s.episode_offsets(), vec![0, 3, 5]);
    assert_eq!(s.total_steps(), 5);
}

#[test]
fn npz_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("t.npz");
    traj::write_npz(&p, &sample()).unwrap();
    let back = traj::read(&p, &schema(), &ALL).unwrap();
    assert_eq!(back, sample());
    // Only the requested streams are returned.
    let some = traj::read(&p, &schema(), &["reward"]).unwrap();
    assert_eq!(some.columns.keys().collect::<Vec<_>>(), ["reward"]);
    // No temporary file is left behind.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn numpy_fixtures_read_back_exactly() {
    for f in ["numpy_traj.npz", "numpy_traj_compressed.npz"] {
        let got = traj::read(&data(f), &schema(), &ALL).unwrap();
        assert_eq!(got, sample(), "{f}");
        let ram = traj::read(&data(f), &schema(), &["ram"]).unwrap();
        assert_eq!(
            ram.columns["ram"].data,
            ColumnData::F64((0..20).map(f64::from).collect())
        );
    }
}

#[test]
fn jsonl_ids_and_names_agree_with_npz() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("t.jsonl");
    let text = r#"{"action": [0, "LEFT", 3], "reward": [0.5, 1, -2.0], "done": [false, 0, true], "obs": [[0, 0.25, 0.5], [0.75, 1, 1.25], [1.5, 1.75, 2]]}

{"action": ["FIRE", 17], "reward": [0, 3.25], "done": [0, 1], "obs": [[2.25, 2.5, 2.75], [3, 3.25, 3.5]], "extra": "ignored"}
"#;
    std::fs::write(&p, text).unwrap();
    assert_eq!(traj::read(&p, &schema(), &ALL).unwrap(), sample());
}

/// Generates NPZ files with NumPy at test time when a Python with NumPy is
/// available (the repo's `.venv`, else `python3`): big-endian floats, small
/// and unsigned ints, integer bools, a savez_compressed archive.
#[test]
fn numpy_generated_dtypes() {
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    let python = if venv.exists() {
        venv.to_string_lossy().into_owned()
    } else {
        "python3".into()
    };
    let ok = std::process::Command::new(&python)
        .args(["-c", "import numpy"])
        .output()
        .map(|o| o.status.success());
    if !matches!(ok, Ok(true)) {
        eprintln!("numpy not available: covered by the committed fixtures only");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("gen.npz");
    let script = format!(
        "import numpy as np\nnp.savez_compressed({:?}, episode_lengths=np.array([3, 2], dtype=np.uint16), \
         action=np.array([0, 4, 3, 1, 17], dtype=np.uint8), reward=np.array([0.5, 1, -2, 0, 3.25], dtype='>f8'), \
         done=np.array([0, 0, 1, 0, 1], dtype=np.int16), obs=(np.arange(15, dtype=np.float32) / 4).reshape(5, 3))",
        p.to_string_lossy()
    );
    let out = std::process::Command::new(&python)
        .args(["-c", &script])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(traj::read(&p, &schema(), &ALL).unwrap(), sample());
}

// ---- error cases ----

/// Writes an NPZ with arbitrary arrays (name, dtype descr, shape, raw bytes).
fn raw_npz(dir: &Path, arrays: &[(&str, &str, Vec<u64>, Vec<u8>)]) -> PathBuf {
    let p = dir.join("bad.npz");
    let mut zip = zip::ZipWriter::new(std::fs::File::create(&p).unwrap());
    for (name, descr, shape, bytes) in arrays {
        zip.start_file(format!("{name}.npy"), zip::write::FileOptions::default())
            .unwrap();
        let dims: Vec<String> = shape.iter().map(|d| format!("{d},")).collect();
        let head = format!(
            "{{'descr': '{descr}', 'fortran_order': False, 'shape': ({}), }}",
            dims.join(" ")
        );
        let pad = 64 - (10 + head.len() + 1) % 64;
        let head = format!("{head}{}\n", " ".repeat(pad % 64));
        zip.write_all(b"\x93NUMPY\x01\x00").unwrap();
        zip.write_all(&(head.len() as u16).to_le_bytes()).unwrap();
        zip.write_all(head.as_bytes()).unwrap();
        zip.write_all(bytes).unwrap();
    }
    zip.finish().unwrap();
    p
}

fn i64s(v: &[i64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}
fn f64s(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn npz_err(arrays: &[(&str, &str, Vec<u64>, Vec<u8>)], streams: &[&str]) -> TrajError {
    let dir = tempfile::tempdir().unwrap();
    let p = raw_npz(dir.path(), arrays);
    let e = traj::read(&p, &schema(), streams).unwrap_err();
    // Every message names the file.
    assert!(e.to_string().contains("bad.npz"), "{e}");
    e
}

fn lengths(v: &[i64]) -> (&'static str, &'static str, Vec<u64>, Vec<u8>) {
    ("episode_lengths", "<i8", vec![v.len() as u64], i64s(v))
}

#[test]
fn npz_empty_episode() {
    let e = npz_err(
        &[
            lengths(&[2, 0, 1]),
            ("reward", "<f8", vec![3], f64s(&[1.0; 3])),
        ],
        &["reward"],
    );
    assert!(
        matches!(
            e,
            TrajError::EmptyEpisode {
                episode: 1,
                line: None,
                ..
            }
        ),
        "{e:?}"
    );
}

#[test]
fn npz_missing_stream_and_lengths() {
    let e = npz_err(&[lengths(&[2])], &["reward"]);
    assert!(
        matches!(&e, TrajError::MissingStream { stream, .. } if stream == "reward"),
        "{e:?}"
    );
    let e = npz_err(&[("reward", "<f8", vec![2], f64s(&[1.0; 2]))], &["reward"]);
    assert!(matches!(e, TrajError::BadEpisodeLengths { .. }), "{e:?}");
    let e = npz_err(&[lengths(&[2, -1])], &[]);
    assert!(e.to_string().contains("negative"), "{e}");
}

#[test]
fn npz_wrong_shape_and_sum() {
    let e = npz_err(
        &[lengths(&[2]), ("obs", "<f8", vec![2, 2], f64s(&[0.0; 4]))],
        &["obs"],
    );
    assert!(
        matches!(&e, TrajError::WrongShape { expected, found, .. } if expected == "(T, 3)" && found == "(2, 2)"),
        "{e:?}"
    );
    let e = npz_err(
        &[
            lengths(&[2, 2]),
            ("reward", "<f8", vec![3], f64s(&[0.0; 3])),
        ],
        &["reward"],
    );
    assert!(
        matches!(
            e,
            TrajError::LengthMismatch {
                expected: 4,
                found: 3,
                ..
            }
        ),
        "{e:?}"
    );
}

#[test]
fn npz_wrong_dtype() {
    let e = npz_err(
        &[lengths(&[2]), ("action", "<f8", vec![2], f64s(&[0.0, 1.0]))],
        &["action"],
    );
    assert!(
        matches!(&e, TrajError::WrongDtype { found, .. } if found == "<f8"),
        "{e:?}"
    );
    let e = npz_err(
        &[lengths(&[2]), ("reward", "<U3", vec![2], vec![0; 24])],
        &["reward"],
    );
    assert!(matches!(e, TrajError::WrongDtype { .. }), "{e:?}");
}

#[test]
fn npz_id_out_of_range_names_episode_and_step() {
    let e = npz_err(
        &[
            lengths(&[2, 3]),
            ("action", "<i8", vec![5], i64s(&[0, 1, 2, 18, 3])),
        ],
        &["action"],
    );
    assert!(
        matches!(
            e,
            TrajError::IdOutOfRange {
                episode: 1,
                step: 1,
                id: 18,
                n: 18,
                ..
            }
        ),
        "{e:?}"
    );
    assert!(
        e.to_string().contains("episode 1") && e.to_string().contains("step 1"),
        "{e}"
    );
    let e = npz_err(
        &[lengths(&[2]), ("action", "<i8", vec![2], i64s(&[-1, 0]))],
        &["action"],
    );
    assert!(
        matches!(
            e,
            TrajError::IdOutOfRange {
                episode: 0,
                step: 0,
                id: -1,
                ..
            }
        ),
        "{e:?}"
    );
}

#[test]
fn npz_nan_names_stream_episode_step() {
    let e = npz_err(
        &[
            lengths(&[1, 2]),
            (
                "obs",
                "<f8",
                vec![3, 3],
                f64s(&[0., 0., 0., 0., 0., 0., 0., f64::NAN, 0.]),
            ),
        ],
        &["obs"],
    );
    assert!(
        matches!(&e, TrajError::NonFinite { stream, episode: 1, step: 1, index: Some(1), .. } if stream == "obs"),
        "{e:?}"
    );
    let e = npz_err(
        &[
            lengths(&[2]),
            ("reward", "<f8", vec![2], f64s(&[0.0, f64::INFINITY])),
        ],
        &["reward"],
    );
    assert!(
        matches!(
            e,
            TrajError::NonFinite {
                episode: 0,
                step: 1,
                index: None,
                ..
            }
        ),
        "{e:?}"
    );
}

#[test]
fn npz_invalid_bool() {
    let e = npz_err(
        &[lengths(&[3]), ("done", "<i8", vec![3], i64s(&[0, 1, 2]))],
        &["done"],
    );
    assert!(
        matches!(
            e,
            TrajError::InvalidBool {
                episode: 0,
                step: 2,
                ..
            }
        ),
        "{e:?}"
    );
}

#[test]
fn npz_corrupt_files_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.npz");
    std::fs::write(&p, b"PK\x03\x04 this is not a zip archive").unwrap();
    assert!(matches!(
        traj::read(&p, &schema(), &[]),
        Err(TrajError::Corrupt { .. })
    ));
    // A valid zip whose entry has a broken npy header.
    let mut zip = zip::ZipWriter::new(std::fs::File::create(&p).unwrap());
    zip.start_file("episode_lengths.npy", zip::write::FileOptions::default())
        .unwrap();
    zip.write_all(b"\x93NUMPY\x01\x00\x10\x00{'descr': oops}\n")
        .unwrap();
    zip.finish().unwrap();
    assert!(matches!(
        traj::read(&p, &schema(), &[]),
        Err(TrajError::Corrupt { .. })
    ));
    // An absurd shape, and a truncated body.
    let e = npz_err(
        &[lengths(&[2]), ("reward", "<f8", vec![u64::MAX, 4], vec![])],
        &["reward"],
    );
    assert!(
        matches!(e, TrajError::Corrupt { .. } | TrajError::WrongShape { .. }),
        "{e:?}"
    );
    let e = npz_err(
        &[lengths(&[4]), ("reward", "<f8", vec![4], f64s(&[1.0]))],
        &["reward"],
    );
    assert!(
        matches!(&e, TrajError::Corrupt { message, .. } if message.contains("truncated")),
        "{e:?}"
    );
    // A header claiming 2^40 steps over 8 bytes of data: no huge allocation, an error.
    let e = npz_err(
        &[
            lengths(&[1 << 40]),
            ("reward", "<f8", vec![1 << 40], f64s(&[1.0])),
        ],
        &["reward"],
    );
    assert!(
        matches!(&e, TrajError::Corrupt { message, .. } if message.contains("truncated")),
        "{e:?}"
    );
    // Missing file, unknown extension, stream not in the schema.
    assert!(matches!(
        traj::read(&dir.path().join("none.npz"), &schema(), &[]),
        Err(TrajError::Io { .. })
    ));
    assert!(matches!(
        traj::read(Path::new("x.csv"), &schema(), &[]),
        Err(TrajError::UnknownFormat { .. })
    ));
    assert!(matches!(
        traj::read(&p, &schema(), &["lives"]),
        Err(TrajError::NotInSchema { .. })
    ));
}

fn jsonl_err(text: &str, streams: &[&str]) -> TrajError {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.jsonl");
    std::fs::write(&p, text).unwrap();
    let e = traj::read(&p, &schema(), streams).unwrap_err();
    assert!(e.to_string().contains("bad.jsonl"), "{e}");
    e
}

#[test]
fn jsonl_errors_name_the_line() {
    let ok = r#"{"action": [0], "reward": [1.0]}"#;
    let e = jsonl_err(
        &format!("{ok}\n{{\"action\": [], \"reward\": []}}\n"),
        &["action"],
    );
    assert!(
        matches!(
            e,
            TrajError::EmptyEpisode {
                episode: 1,
                line: Some(2),
                ..
            }
        ),
        "{e:?}"
    );
    let e = jsonl_err(
        &format!("{ok}\n{{\"action\": [1]}}\n"),
        &["action", "reward"],
    );
    assert!(
        matches!(e, TrajError::MissingStream { line: Some(2), .. }),
        "{e:?}"
    );
    let e = jsonl_err(
        &format!("{ok}\n{{\"action\": [1, 2], \"reward\": [1]}}\n"),
        &["action", "reward"],
    );
    assert!(
        matches!(e, TrajError::WrongShape { line: Some(2), .. }),
        "{e:?}"
    );
    let e = jsonl_err(r#"{"obs": [[1, 2]]}"#, &["obs"]);
    assert!(
        matches!(e, TrajError::WrongShape { line: Some(1), .. }),
        "{e:?}"
    );
    let e = jsonl_err(r#"{"action": [0.5]}"#, &["action"]);
    assert!(
        matches!(e, TrajError::WrongDtype { line: Some(1), .. }),
        "{e:?}"
    );
    let e = jsonl_err(&format!("{ok}\n{{\"action\": [0, 1, 40]}}\n"), &["action"]);
    assert!(
        matches!(
            e,
            TrajError::IdOutOfRange {
                episode: 1,
                step: 2,
                id: 40,
                line: Some(2),
                ..
            }
        ),
        "{e:?}"
    );
    let e = jsonl_err(r#"{"action": ["NOOP", "LEFTT"]}"#, &["action"]);
    assert!(
        matches!(&e, TrajError::UnknownName { step: 1, suggestion: Some(s), .. } if s == "LEFT"),
        "{e:?}"
    );
    let e = jsonl_err(r#"{"reward": [1, null]}"#, &["reward"]);
    assert!(matches!(e, TrajError::WrongDtype { .. }), "{e:?}");
    let e = jsonl_err(r#"{"done": [true, 3]}"#, &["done"]);
    assert!(matches!(e, TrajError::InvalidBool { step: 1, .. }), "{e:?}");
    let e = jsonl_err(&format!("{ok}\n{{\"action\": [0, NaN]}}\n"), &["action"]);
    assert!(
        matches!(&e, TrajError::Corrupt { message, .. } if message.starts_with("line 2")),
        "{e:?}"
    );
    let e = jsonl_err("[1, 2, 3]\n", &["action"]);
    assert!(matches!(e, TrajError::Corrupt { .. }), "{e:?}");
}

#[test]
fn write_rejects_inconsistent_sets() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = sample();
    s.episode_lengths = vec![3, 3];
    let e = traj::write_npz(&dir.path().join("x.npz"), &s).unwrap_err();
    assert!(matches!(e, TrajError::Write { .. }), "{e:?}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

// ---- NPZ: bool streams read straight into their column; members named ----

/// `v` (0/1, or anything for the error cases) as the raw bytes of `descr`.
fn encode(descr: &str, v: &[i64]) -> Vec<u8> {
    match descr {
        "|b1" | "|u1" | "|i1" => v.iter().map(|&x| x as u8).collect(),
        "<i8" => i64s(v),
        ">i2" => v.iter().flat_map(|&x| (x as i16).to_be_bytes()).collect(),
        "<u4" => v.iter().flat_map(|&x| (x as u32).to_le_bytes()).collect(),
        other => panic!("no encoder for {other}"),
    }
}

const BOOL_SPEC: &str = "streams {\n  done: bool\n  reward: number\n}\n\
    bd d = count(done) / len\nbd g = count(done and reward > 0) / len\n";

#[test]
fn npz_bool_streams_in_every_dtype_read_and_evaluate_bit_identically() {
    let lengths_v = [3i64, 4, 2];
    let done = [0i64, 0, 1, 0, 1, 0, 1, 1, 1];
    let reward = [1.0, -1.0, 2.0, 1.0, 1.0, -1.0, -2.0, 0.5, -0.5];
    let expected: Vec<bool> = done.iter().map(|&x| x == 1).collect();
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("b.bd"), BOOL_SPEC).unwrap();
    // The reference: the same episodes as JSON Lines (true/false), read by
    // the other reader.
    let jsonl = dir.path().join("b.jsonl");
    let mut text = String::new();
    let mut at = 0;
    for &l in &lengths_v {
        let r = at..at + l as usize;
        let d: Vec<&str> = expected[r.clone()]
            .iter()
            .map(|&b| if b { "true" } else { "false" })
            .collect();
        let w: Vec<String> = reward[r].iter().map(|x| format!("{x:?}")).collect();
        text += &format!(
            "{{\"done\": [{}], \"reward\": [{}]}}\n",
            d.join(", "),
            w.join(", ")
        );
        at += l as usize;
    }
    std::fs::write(&jsonl, text).unwrap();
    let eval = |traj: &Path| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_qsd"))
            .current_dir(dir.path())
            .args(["eval", "b.bd"])
            .arg(traj)
            .args(["--format", "json"])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        out.stdout
    };
    let reference = eval(&jsonl);
    let json: serde_json::Value = serde_json::from_slice(&reference).unwrap();
    assert_eq!(
        json["episodes"],
        serde_json::json!([[1.0 / 3.0, 1.0 / 3.0], [0.5, 0.25], [1.0, 0.5]])
    );
    for descr in ["|b1", "|u1", "|i1", "<i8", ">i2", "<u4"] {
        let sub = dir.path().join(descr.replace(['|', '<', '>'], "_"));
        std::fs::create_dir(&sub).unwrap();
        let p = raw_npz(
            &sub,
            &[
                lengths(&lengths_v),
                ("done", descr, vec![9], encode(descr, &done)),
                ("reward", "<f8", vec![9], f64s(&reward)),
            ],
        );
        let set = traj::read(&p, &schema(), &["done"]).unwrap();
        assert_eq!(set.columns["done"].data, ColumnData::Bool(expected.clone()));
        assert_eq!(eval(&p), reference, "dtype {descr}");
    }
}

#[test]
fn npz_bool_stream_with_a_value_other_than_0_or_1_names_episode_and_step() {
    for descr in ["|u1", ">i2", "<u4"] {
        let e = npz_err(
            &[
                lengths(&[2, 3]),
                ("done", descr, vec![5], encode(descr, &[0, 1, 1, 0, 7])),
            ],
            &["done"],
        );
        assert!(
            matches!(&e, TrajError::InvalidBool { episode: 1, step: 2, value, .. } if value == "7"),
            "{descr}: {e:?}"
        );
    }
}

/// Every damaged-member error names the member as the archive spells it.
#[test]
fn npz_damaged_members_are_named() {
    let msg = |arrays: &[(&str, &str, Vec<u64>, Vec<u8>)], streams: &[&str]| {
        let e = npz_err(arrays, streams);
        let s = e.to_string();
        let cut = s.find("bad.npz").unwrap();
        s[cut..].to_string()
    };
    // A body shorter than its header says, in a stream and in the lengths.
    assert_eq!(
        msg(
            &[lengths(&[4]), ("reward", "<f8", vec![4], f64s(&[1.0]))],
            &["reward"]
        ),
        "bad.npz: not a valid NPZ file: member `reward.npy`: array data is truncated"
    );
    assert_eq!(
        msg(&[("episode_lengths", "<i8", vec![3], i64s(&[1]))], &[]),
        "bad.npz: not a valid NPZ file: member `episode_lengths.npy`: array data is truncated"
    );
    // An absurd shape, a wrong lengths dtype, a negative length.
    let s = msg(
        &[lengths(&[2]), ("reward", "<f8", vec![u64::MAX, 4], vec![])],
        &["reward"],
    );
    assert!(s.contains("`reward.npy`") || s.contains("`reward`"), "{s}");
    let s = msg(&[("episode_lengths", "<f8", vec![1], f64s(&[1.0]))], &[]);
    assert!(
        s.contains("member `episode_lengths.npy`: has dtype <f8"),
        "{s}"
    );
    let s = msg(&[lengths(&[2, -1])], &[]);
    assert!(
        s.contains("member `episode_lengths.npy`: episode 1 has negative length -1"),
        "{s}"
    );
    // A member whose `.npy` header is not one.
    let dir = tempfile::tempdir().unwrap();
    let p = raw_npz(dir.path(), &[lengths(&[2])]);
    let mut zip = zip::ZipWriter::new_append(
        std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(&p)
            .unwrap(),
    )
    .unwrap();
    zip.start_file("reward.npy", zip::write::FileOptions::default())
        .unwrap();
    zip.write_all(b"\x93NUMPY\x01\x00\x10\x00{'descr': oops}\n")
        .unwrap();
    zip.finish().unwrap();
    let e = traj::read(&p, &schema(), &["reward"])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("bad.npz: not a valid NPZ file: member `reward.npy`: bad .npy header"),
        "{e}"
    );
}
