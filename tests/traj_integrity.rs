//! Issue 10's trajectory reproducers: a member failing its CRC-32, zero
//! episodes, streams checked against the file before any bulk read, headers
//! that claim more than a member holds, and JSON Lines fields that are
//! skipped without being built.

use qsd::schema::{Schema, Stream, StreamType};
use qsd::traj::{self, TrajError};
use std::io::Write;
use std::path::Path;
use std::process::Command;

fn schema() -> Schema {
    let s = |name: &str, ty| Stream {
        name: name.into(),
        ty,
        doc: String::new(),
    };
    Schema {
        name: "test".into(),
        streams: vec![
            s("reward", StreamType::Number(None)),
            s("x", StreamType::Number(None)),
        ],
    }
}

fn npy(descr: &str, shape: &[u64], data: &[u8]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| format!("{d},")).collect();
    let head = format!(
        "{{'descr': '{descr}', 'fortran_order': False, 'shape': ({}), }}",
        dims.join(" ")
    );
    let pad = (64 - (10 + head.len() + 1) % 64) % 64;
    let head = format!("{head}{}\n", " ".repeat(pad));
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((head.len() as u16).to_le_bytes());
    out.extend(head.as_bytes());
    out.extend(data);
    out
}

fn f64s(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// An NPZ of (member name, npy bytes, deflated?).
fn npz(path: &Path, members: &[(&str, Vec<u8>, bool)]) {
    let mut zip = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
    for (name, bytes, deflate) in members {
        let method = if *deflate {
            zip::CompressionMethod::Deflated
        } else {
            zip::CompressionMethod::Stored
        };
        let opts = zip::write::FileOptions::default().compression_method(method);
        zip.start_file(*name, opts).unwrap();
        zip.write_all(bytes).unwrap();
    }
    zip.finish().unwrap();
}

/// Where a member's (possibly compressed) data starts in the file.
fn data_start(path: &Path, member: &str) -> u64 {
    let mut zip = zip::ZipArchive::new(std::fs::File::open(path).unwrap()).unwrap();
    let entry = zip.by_name(member).unwrap();
    entry.data_start()
}

fn flip_byte(path: &Path, at: u64) {
    let mut bytes = std::fs::read(path).unwrap();
    bytes[at as usize] ^= 0x01;
    std::fs::write(path, bytes).unwrap();
}

fn lengths(v: &[i64]) -> (&'static str, Vec<u8>, bool) {
    let data: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
    (
        "episode_lengths.npy",
        npy("<i8", &[v.len() as u64], &data),
        false,
    )
}

#[test]
fn a_flipped_byte_fails_the_crc_and_names_file_and_member() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("t.npz");
    let reward = npy("<f8", &[4], &f64s(&[1.0, 2.0, 3.0, 4.0]));
    let header_len = reward.len() - 32;
    npz(&p, &[lengths(&[4]), ("reward.npy", reward, false)]);
    assert!(traj::read(&p, &schema(), &["reward"]).is_ok());
    // One bit of the third value: still a valid f64, so only the CRC can tell.
    flip_byte(&p, data_start(&p, "reward.npy") + header_len as u64 + 17);
    let e = traj::read(&p, &schema(), &["reward"]).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, TrajError::Corrupt { .. }), "{e:?}");
    assert!(
        msg.contains("t.npz") && msg.contains("`reward.npy`") && msg.contains("CRC-32"),
        "{msg}"
    );
    // The episode lengths are checked too.
    let p2 = d.path().join("l.npz");
    npz(&p2, &[lengths(&[4])]);
    let lengths_header = lengths(&[4]).1.len() as u64 - 8;
    flip_byte(&p2, data_start(&p2, "episode_lengths.npy") + lengths_header);
    let e = traj::read(&p2, &schema(), &[]).unwrap_err();
    assert!(e.to_string().contains("`episode_lengths.npy`"), "{e}");
}

#[test]
fn a_damaged_deflated_member_is_an_error() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("t.npz");
    let reward = npy("<f8", &[512], &f64s(&[0.25; 512]));
    npz(&p, &[lengths(&[512]), ("reward.npy", reward, true)]);
    assert!(traj::read(&p, &schema(), &["reward"]).is_ok());
    flip_byte(&p, data_start(&p, "reward.npy") + 20);
    let e = traj::read(&p, &schema(), &["reward"]).unwrap_err();
    assert!(matches!(e, TrajError::Corrupt { .. }), "{e:?}");
    assert!(e.to_string().contains("reward"), "{e}");
}

/// The members the spec needs are looked up in the zip's directory first:
/// a missing stream is reported without inflating the others, and a member
/// the spec does not use is never read at all (its data here is not even
/// valid deflate).
#[test]
fn streams_are_checked_before_any_bulk_read_and_unused_members_are_not_read() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("t.npz");
    let big = npy("<f8", &[4096], &vec![0u8; 4096 * 8]);
    npz(
        &p,
        &[
            lengths(&[4096]),
            ("reward.npy", big.clone(), true),
            ("unused.npy", big, true),
        ],
    );
    // Garbage over both deflated members' data.
    let mut bytes = std::fs::read(&p).unwrap();
    for m in ["reward.npy", "unused.npy"] {
        let at = data_start(&p, m) as usize;
        bytes[at..at + 8].copy_from_slice(b"\xff\xff\xff\xff\xff\xff\xff\xff");
    }
    std::fs::write(&p, bytes).unwrap();
    let e = traj::read(&p, &schema(), &["reward", "x"]).unwrap_err();
    assert!(
        matches!(&e, TrajError::MissingStream { stream, .. } if stream == "x"),
        "{e:?}"
    );
    // Only `episode_lengths` is read when no stream is asked for.
    let set = traj::read(&p, &schema(), &[]).unwrap();
    assert_eq!(set.episode_lengths, [4096]);
}

#[test]
fn a_header_claiming_more_than_its_member_is_refused_before_allocating() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("t.npz");
    // Shape products that overflow u64, and one that is merely huge.
    for shape in [vec![1u64 << 62, 1 << 62], vec![1 << 40]] {
        npz(
            &p,
            &[
                lengths(&[1 << 40]),
                ("reward.npy", npy("<f8", &shape, &f64s(&[1.0])), false),
            ],
        );
        let e = traj::read(&p, &schema(), &["reward"]).unwrap_err();
        assert!(
            matches!(e, TrajError::Corrupt { .. } | TrajError::WrongShape { .. }),
            "{e:?}"
        );
    }
    // `episode_lengths` itself claiming 2^50 entries over 8 bytes.
    npz(
        &p,
        &[(
            "episode_lengths.npy",
            npy("<i8", &[1 << 50], &1i64.to_le_bytes()),
            false,
        )],
    );
    let e = traj::read(&p, &schema(), &[]).unwrap_err();
    assert!(e.to_string().contains("truncated"), "{e}");
}

fn qsd_eval(spec: &str, traj: &Path) -> std::process::Output {
    let dir = traj.parent().unwrap();
    let spec_path = dir.join("s.bd");
    std::fs::write(&spec_path, spec).unwrap();
    Command::new(env!("CARGO_BIN_EXE_qsd"))
        .arg("eval")
        .arg(&spec_path)
        .arg(traj)
        .output()
        .unwrap()
}

#[test]
fn zero_episodes_is_an_error_not_a_mean_of_minus_zero() {
    let d = tempfile::tempdir().unwrap();
    let spec = "streams { reward: number }\nbd total = sum(reward)\n";
    let jsonl = d.path().join("empty.jsonl");
    std::fs::write(&jsonl, "\n  \n").unwrap();
    let n = d.path().join("empty.npz");
    npz(
        &n,
        &[lengths(&[]), ("reward.npy", npy("<f8", &[0], &[]), false)],
    );
    for t in [&jsonl, &n] {
        let out = qsd_eval(spec, t);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{err}");
        assert!(err.contains("bd::no-episodes"), "{err}");
        assert!(err.contains(&*t.display().to_string()), "{err}");
        assert!(
            out.stdout.is_empty(),
            "{}",
            String::from_utf8_lossy(&out.stdout)
        );
    }
}

/// Fields the spec does not use are skipped, not built: a JSON Lines file
/// whose unused field is deeply nested garbage of every JSON kind reads the
/// same as the file without it.
#[test]
fn jsonl_unused_fields_are_skipped_and_used_ones_read_exactly() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("t.jsonl");
    let junk = r#"{"a": [1, "two", null, {"b": [true, 3.5e300]}], "c": "\u00e9\n"}"#;
    std::fs::write(
        &p,
        format!(
            "{{\"junk\": {junk}, \"reward\": [0.1, 2, -3e-5]}}\r\n\n{{\"reward\": [1e3], \"x\": [[7]]}}"
        ),
    )
    .unwrap();
    let set = traj::read(&p, &schema(), &["reward"]).unwrap();
    assert_eq!(set.episode_lengths, [3, 1]);
    match &set.columns["reward"].data {
        traj::ColumnData::F64(v) => assert_eq!(v, &[0.1, 2.0, -3e-5, 1e3]),
        other => panic!("{other:?}"),
    }
    // A stream given twice, and trailing garbage, are located errors.
    std::fs::write(&p, "{\"reward\": [1], \"reward\": [2]}\n").unwrap();
    let e = traj::read(&p, &schema(), &["reward"]).unwrap_err();
    assert!(
        e.to_string().contains("line 1") && e.to_string().contains("twice"),
        "{e}"
    );
    std::fs::write(&p, "{\"reward\": [1]}\n{\"reward\": [2]} x\n").unwrap();
    let e = traj::read(&p, &schema(), &["reward"]).unwrap_err();
    assert!(e.to_string().contains("line 2, column"), "{e}");
}
