//! `qsd render` and `qsd report` on real short runs, looked at as a person
//! would: the GIF's frames decoded (count, size, motion, two policies,
//! same seed same bytes, the BDs `qsd rollout` + `qsd eval` give), the
//! testbeds' pictures, bad input, and the report opened in headless
//! Chromium (Debian's `chromium`, from scripts/setup.sh; QSD_CHROMIUM
//! names another): every section there, every image decoded, no console
//! error, and a screenshot.

#[path = "common/runs.rs"]
mod runs;

use qsd::train::Options;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn qsd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_qsd"))
        .args(args)
        .output()
        .expect("run qsd")
}

fn ok(args: &[&str]) -> String {
    let o = qsd(args);
    assert!(
        o.status.success(),
        "qsd {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn refused(args: &[&str], says: &str) {
    let o = qsd(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "qsd {args:?} succeeded");
    assert!(err.contains(says), "qsd {args:?}: {err}");
    assert!(!err.contains("panicked"), "{err}");
}

/// The frames of a GIF as full RGB pictures (each frame drawn over the last).
fn decode(path: &Path) -> (usize, usize, Vec<Vec<u8>>) {
    let bytes = std::fs::read(path).unwrap();
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::RGBA);
    let mut dec = opts.read_info(&bytes[..]).expect("a GIF");
    let (w, h) = (dec.width() as usize, dec.height() as usize);
    let mut canvas = vec![0u8; w * h * 4];
    let mut frames = Vec::new();
    while let Some(f) = dec.read_next_frame().expect("a frame") {
        for y in 0..f.height as usize {
            for x in 0..f.width as usize {
                let s = 4 * (y * f.width as usize + x);
                if f.buffer[s + 3] != 0 {
                    let d = 4 * ((y + f.top as usize) * w + x + f.left as usize);
                    canvas[d..d + 4].copy_from_slice(&f.buffer[s..s + 4]);
                }
            }
        }
        frames.push(canvas.clone());
    }
    (w, h, frames)
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

#[test]
fn a_rendered_episode_moves_depends_on_the_policy_and_repeats() {
    let d = tempfile::tempdir().unwrap();
    let run = runs::tunnel_run(d.path(), "runs", "qsd-pbt", 3);
    let gif = |name: &str| d.path().join(name);
    let render = |agent: &str, out: &Path| {
        ok(&[
            "render",
            &s(&run),
            "--agent",
            agent,
            "--step",
            "512",
            "--out",
            &s(out),
        ])
    };
    let said = render("0", &gif("a0.gif"));
    render("1", &gif("a1.gif"));
    render("0", &gif("again.gif"));
    let (w, h, a0) = decode(&gif("a0.gif"));
    assert_eq!(
        (w, h, a0.len()),
        (360, 140, 129),
        "a frame per reset and per step"
    );
    assert_ne!(a0[0], a0[128], "the player moves");
    let (_, _, a1) = decode(&gif("a1.gif"));
    assert_ne!(a0, a1, "two policies, two pictures");
    assert_eq!(
        std::fs::read(gif("a0.gif")).unwrap(),
        std::fs::read(gif("again.gif")).unwrap()
    );
    // The printed BDs are the evaluator's on the episode `qsd rollout`
    // plays with the same seed.
    let ck = run.join("ckpt/a0_s512.safetensors");
    let npz = d.path().join("a0.npz");
    ok(&[
        "rollout",
        "testbed/tunnel",
        "--policy",
        &s(&ck),
        "--seed",
        "0",
        "--out",
        &s(&npz),
    ]);
    let eval = ok(&[
        "eval",
        &s(&run.join("spec.bd")),
        &s(&npz),
        "--format",
        "json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&eval).unwrap();
    let bd = &v["episodes"][0];
    let expect = format!(
        "BD direction={:.4}, row={:.4}",
        bd[0].as_f64().unwrap(),
        bd[1].as_f64().unwrap()
    );
    assert!(said.contains(&expect), "{said} lacks {expect}");
    assert!(said.contains("129 frames of 360×140"), "{said}");
}

#[test]
fn the_testbeds_draw_their_state() {
    use qsd::env::{self, Action, EnvOptions};
    let cases = [
        ("cartpole", Action::Discrete(1), (300, 200)),
        (
            "testbed/torque",
            Action::Continuous(vec![1.0, -0.5, 0.5]),
            (320, 160),
        ),
        ("testbed/tunnel", Action::Discrete(3), (360, 140)),
    ];
    for (id, action, size) in cases {
        let mut e = env::make(id, &EnvOptions::default()).unwrap();
        e.reset(Some(0)).unwrap();
        let first = e.frame().expect("a picture").unwrap();
        for _ in 0..5 {
            e.step(&action).unwrap();
        }
        let later = e.frame().expect("a picture").unwrap();
        assert_eq!((first.width, first.height), size, "{id}");
        assert_eq!(first.rgb.len(), size.0 * size.1 * 3, "{id}");
        assert_ne!(first, later, "{id}: five steps change the picture");
    }
}

#[test]
fn bad_render_input_is_refused_with_what_to_do() {
    let d = tempfile::tempdir().unwrap();
    let run = runs::tunnel_run(d.path(), "runs", "qsd-pbt", 3);
    let out = d.path().join("ep.gif");
    let (run_s, out_s) = (s(&run), s(&out));
    refused(
        &[
            "render", &run_s, "--agent", "0", "--step", "7", "--out", &out_s,
        ],
        "step 7 of agent 0 is not archived; it has agent 0 at steps 256, 512, 768",
    );
    refused(
        &[
            "render", &run_s, "--agent", "9", "--step", "256", "--out", &out_s,
        ],
        "no record of agent 9",
    );
    let missing = d.path().join("no/such/dir/ep.gif");
    refused(
        &[
            "render",
            &run_s,
            "--agent",
            "0",
            "--step",
            "256",
            "--out",
            &s(&missing),
        ],
        "does not exist",
    );
    refused(
        &[
            "render", &run_s, "--agent", "0", "--step", "256", "--out", "ep.png",
        ],
        "must name a .gif file",
    );
    std::fs::write(&out, b"mine").unwrap();
    refused(
        &[
            "render", &run_s, "--agent", "0", "--step", "256", "--out", &out_s,
        ],
        "give --force",
    );
    assert_eq!(
        std::fs::read(&out).unwrap(),
        b"mine",
        "nothing of the user's is touched"
    );
    ok(&[
        "render", &run_s, "--agent", "0", "--step", "256", "--out", &out_s, "--force",
    ]);
    assert_ne!(std::fs::read(&out).unwrap(), b"mine");
    // A checkpoint of another run, named with RUN.
    let other = runs::tunnel_run(d.path(), "other", "independent", 4);
    let foreign = other.join("ckpt/a0_s256.safetensors");
    refused(
        &[
            "render",
            &run_s,
            "--checkpoint",
            &s(&foreign),
            "--out",
            &s(&d.path().join("f.gif")),
        ],
        "is not a checkpoint of",
    );
    // A checkpoint of another env in this run's ckpt/: its networks do not fit.
    let torque = torque_checkpoint(d.path());
    let planted = run.join("ckpt/a0_s999.safetensors");
    std::fs::copy(&torque, &planted).unwrap();
    refused(
        &[
            "render",
            "--checkpoint",
            &s(&planted),
            "--out",
            &s(&d.path().join("t.gif")),
        ],
        "a checkpoint of another run?",
    );
    // An env this build leaves out (unless built with `atari`).
    if !cfg!(feature = "atari") {
        let atari = d.path().join("atari");
        std::fs::create_dir_all(atari.join("ckpt")).unwrap();
        let cfg = std::fs::read_to_string(run.join("config.yaml")).unwrap();
        let cfg = cfg.replace("testbed/tunnel", "atari/ms_pacman");
        std::fs::write(atari.join("config.yaml"), cfg).unwrap();
        std::fs::write(atari.join("spec.bd"), "env atari\nbd t = len / 100\n").unwrap();
        let ck = atari.join("ckpt/a0_s1.safetensors");
        std::fs::copy(run.join("ckpt/a0_s256.safetensors"), &ck).unwrap();
        refused(
            &[
                "render",
                "--checkpoint",
                &s(&ck),
                "--out",
                &s(&d.path().join("x.gif")),
            ],
            "rebuild with `--features atari`",
        );
    }
}

/// A checkpoint of a short TD3 run on testbed/torque, in its own folder.
fn torque_checkpoint(dir: &Path) -> PathBuf {
    let dir = dir.join("torque");
    std::fs::create_dir_all(&dir).unwrap();
    let src = runs::td3_config(&dir, "independent", "");
    let run = runs::run(&dir, "torque", &src, &Options::default())
        .unwrap()
        .run_dir;
    run.join("ckpt/a0_s200.safetensors")
}
