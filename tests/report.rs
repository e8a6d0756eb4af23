//! `qsd report` on real short runs of two methods, opened in headless
//! Chromium (Debian's `chromium`, installed by scripts/setup.sh;
//! QSD_CHROMIUM names another binary): every section there, every image
//! decoded by the browser, no console message, nothing fetched from the
//! network; a screenshot (kept where QSD_REPORT_SCREENSHOT says).

#[path = "common/runs.rs"]
mod runs;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A short PPO run of `method` on testbed/tunnel, on a seed of its own so
/// that two methods' runs differ from the first round.
fn train_run(dir: &Path, method: &str) -> PathBuf {
    runs::tunnel_run(dir, method, method, method.len() as u64)
}

fn qsd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_qsd"))
        .args(args)
        .output()
        .expect("run qsd")
}

fn report(runs: &[PathBuf], out: &Path, gallery: &str, extra: &[&str]) -> Output {
    let mut args: Vec<String> = vec!["report".into()];
    args.extend(runs.iter().map(|r| r.display().to_string()));
    args.extend(["--out".into(), out.display().to_string()]);
    // A small gallery: the top interval of each method, 40 steps each.
    for a in [
        "--intervals",
        "4",
        "--gallery-intervals",
        gallery,
        "--gallery-steps",
        "40",
    ] {
        args.push(a.into());
    }
    args.extend(extra.iter().map(|a| a.to_string()));
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    qsd(&refs)
}

fn chromium() -> String {
    std::env::var("QSD_CHROMIUM").unwrap_or_else(|_| "chromium".into())
}

/// Runs headless Chromium on `page` with `args`: (stdout, console lines).
fn browse(page: &Path, args: &[&str]) -> (String, Vec<String>) {
    let url = format!("file://{}", page.display());
    let o = Command::new(chromium())
        .args(["--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars"])
        .args(["--enable-logging=stderr", "--v=0", "--virtual-time-budget=10000"])
        .args(args)
        .arg(&url)
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "cannot run `{}`: {e}; run scripts/setup.sh (it installs Debian's chromium) or set QSD_CHROMIUM",
                chromium()
            )
        });
    let err = String::from_utf8_lossy(&o.stderr);
    let console = err
        .lines()
        .filter(|l| l.contains(":CONSOLE"))
        .map(String::from)
        .collect();
    (String::from_utf8_lossy(&o.stdout).into_owned(), console)
}

/// What a script added to a copy of the page finds once everything loaded.
const PROBE: &str = "<script>window.addEventListener('load', () => {
  const ids = [...document.querySelectorAll('section')].map(s => s.id).join(',');
  const imgs = [...document.images];
  const broken = imgs.filter(i => !(i.complete && i.naturalWidth > 0)).length;
  const svgs = document.querySelectorAll('svg').length;
  document.title = `PROBE sections=${ids} images=${imgs.length} broken=${broken} svgs=${svgs}`;
});</script></body>";

#[test]
fn the_report_opens_in_a_browser_whole() {
    let d = tempfile::tempdir().unwrap();
    let runs = vec![
        train_run(d.path(), "qsd-pbt"),
        train_run(d.path(), "independent"),
    ];
    let out = d.path().join("report");
    let o = report(&runs, &out, "1", &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let index = out.join("index.html");
    let html = std::fs::read_to_string(&index).unwrap();
    for (what, bad) in [
        ("a script", "<script"),
        ("a stylesheet link", "<link"),
        ("a remote source", "src=\"http"),
        ("a remote link", "href=\"http"),
        ("a CSS url", "url("),
    ] {
        assert!(!html.contains(bad), "the page holds {what}");
    }
    for want in [
        "<th>method</th>",
        "qsd-pbt",
        "independent",
        "env testbed/tunnel",
        "archived BD direction=",
    ] {
        assert!(html.contains(want), "no `{want}`");
    }
    let probe = d.path().join("probe.html");
    std::fs::write(&probe, html.replace("</body>", PROBE)).unwrap();
    let (dom, console) = browse(&probe, &["--dump-dom"]);
    assert!(console.is_empty(), "console: {console:?}");
    let title = dom
        .split("<title>")
        .nth(1)
        .and_then(|t| t.split("</title>").next())
        .unwrap_or("");
    let field = |k: &str| {
        title
            .split_whitespace()
            .find_map(|w| w.strip_prefix(&format!("{k}=")))
            .unwrap_or_else(|| panic!("no {k} in `{title}`"))
            .to_string()
    };
    assert_eq!(field("sections"), qsd::report::SECTIONS.join(","));
    let images: usize = field("images").parse().unwrap();
    assert!(
        images >= 2,
        "a gallery episode per method at least: {images}"
    );
    assert_eq!(field("broken"), "0", "every GIF decodes");
    // One curve plot and one map (the nested SVGs of plotters count too).
    assert!(field("svgs").parse::<usize>().unwrap() >= 2);
    let shot = std::env::var_os("QSD_REPORT_SCREENSHOT")
        .map_or_else(|| d.path().join("report.png"), PathBuf::from);
    let arg = format!("--screenshot={}", shot.display());
    let (_, console) = browse(&index, &[&arg, "--window-size=1200,3200"]);
    assert!(console.is_empty(), "console: {console:?}");
    let png = std::fs::read(&shot).expect("a screenshot");
    assert!(
        png.starts_with(b"\x89PNG") && png.len() > 20_000,
        "{} bytes",
        png.len()
    );
}

#[test]
fn the_report_keeps_what_is_there() {
    let d = tempfile::tempdir().unwrap();
    let runs = vec![train_run(d.path(), "independent")];
    let mine = d.path().join("mine");
    std::fs::create_dir_all(&mine).unwrap();
    std::fs::write(mine.join("notes.txt"), "keep").unwrap();
    let says = |o: &Output, what: &str| {
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(what), "{err}");
    };
    says(&report(&runs, &mine, "1", &[]), "exists; give --force");
    says(
        &report(&runs, &mine, "1", &["--force"]),
        "is not an earlier report",
    );
    assert_eq!(
        std::fs::read_to_string(mine.join("notes.txt")).unwrap(),
        "keep"
    );
    says(
        &report(&runs, &d.path().join("no/such/report"), "1", &[]),
        "does not exist",
    );
    let out = d.path().join("report");
    let first = report(&runs, &out, "0", &[]);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let again = report(&runs, &out, "1", &["--force"]);
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    let names: Vec<_> = std::fs::read_dir(d.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert!(
        !names
            .iter()
            .any(|n| n.to_string_lossy().starts_with(".qsd-tmp")),
        "{names:?}"
    );
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(
        html.contains("data:image/gif;base64,"),
        "the replaced report has its gallery"
    );
}
