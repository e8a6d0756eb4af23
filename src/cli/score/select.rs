//! The BD selections of `qsd score` (`--bd`, `--per-bd`), one rule for
//! archive files and run directories, and the plot file name each gets.

use super::{Error, ScoreArgs};
use crate::score::{self, Archive};
use std::path::{Path, PathBuf};

/// The BDs one table is scored on; `None`: every BD of the spec.
pub(super) type Selection = Option<Vec<String>>;

/// The selections to score, one table each: every BD, `--bd A,B`, or each
/// of `names` (the first archive's BDs) alone for `--per-bd`.
pub(super) fn selections(args: &ScoreArgs, names: &[String]) -> Result<Vec<Selection>, Error> {
    if args.per_bd {
        return Ok(names.iter().map(|n| Some(vec![n.clone()])).collect());
    }
    match &args.bd {
        Some(list) => Ok(vec![Some(parse_bd_list(list)?)]),
        None => Ok(vec![None]),
    }
}

/// `--bd`'s comma-separated names, trimmed. An empty name (`a,`, `a,,b`,
/// `,a`) is a usage error rather than dropped: a stray comma most often
/// means a name was lost (an unset shell variable), and a score over fewer
/// BDs than intended would look like a real result. A name given twice is
/// refused too: it would count that BD twice in the diversity measure.
pub(super) fn parse_bd_list(list: &str) -> Result<Vec<String>, Error> {
    let mut names: Vec<String> = Vec::new();
    for (k, name) in list.split(',').map(str::trim).enumerate() {
        let at = k + 1;
        if name.is_empty() {
            return Err(Error::Usage(format!(
                "empty BD name in --bd at position {at} (`--bd {list}`): give names separated \
                 by single commas, e.g. --bd a,b"
            )));
        }
        if names.iter().any(|n| n == name) {
            return Err(Error::Usage(format!(
                "BD `{name}` is named twice in --bd (again at position {at})"
            )));
        }
        names.push(name.to_string());
    }
    Ok(names)
}

/// `archive` restricted to `sel`; an unknown name is an error naming
/// `origin` (the archive file or run directory) and listing its BDs.
pub(super) fn apply(archive: &Archive, sel: &Selection, origin: &Path) -> Result<Archive, Error> {
    match sel {
        Some(names) => score::select_bds(archive, names)
            .map_err(|m| Error::Invalid(format!("{}: {m}", origin.display()))),
        None => Ok(archive.clone()),
    }
}

/// The suffix that tells one BD table's plot from another's (`-a+b`), empty
/// when there is only one table.
pub(super) fn plot_suffix(sel: &Selection, tables: usize) -> String {
    match (sel, tables > 1) {
        (Some(names), true) => format!("-{}", sanitize(&names.join("+"))),
        _ => String::new(),
    }
}

/// A file-name-safe form of a task label or BD list.
pub(super) fn sanitize(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// `p` with `suffix` inserted before its extension (`out.svg` → `out-a.svg`).
pub(super) fn with_suffix(p: &Path, suffix: &str) -> PathBuf {
    if suffix.is_empty() {
        return p.to_path_buf();
    }
    let stem = p
        .file_stem()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    let name = match p.extension() {
        Some(e) => format!("{stem}{suffix}.{}", e.to_string_lossy()),
        None => format!("{stem}{suffix}"),
    };
    p.with_file_name(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bd_lists_are_trimmed_and_empty_or_repeated_names_refused() {
        assert_eq!(parse_bd_list(" a , b").unwrap(), vec!["a", "b"]);
        for (list, says) in [
            ("a,", "empty BD name in --bd at position 2"),
            (",a", "empty BD name in --bd at position 1"),
            ("a,,b", "empty BD name in --bd at position 2"),
            ("", "empty BD name in --bd at position 1"),
            (
                "a,b,a",
                "BD `a` is named twice in --bd (again at position 3)",
            ),
        ] {
            let e = parse_bd_list(list).unwrap_err();
            assert!(matches!(e, Error::Usage(_)), "{list}: {e:?}");
            assert!(e.to_string().contains(says), "{list}: {e}");
        }
    }

    #[test]
    fn plot_names_get_a_suffix_only_for_several_tables() {
        let sel = Some(vec!["x[0]".to_string(), "y".to_string()]);
        assert_eq!(plot_suffix(&sel, 1), "");
        assert_eq!(plot_suffix(&sel, 2), "-x_0__y");
        assert_eq!(plot_suffix(&None, 2), "");
        let p = with_suffix(Path::new("out/plot.svg"), "-a");
        assert_eq!(p, Path::new("out/plot-a.svg"));
    }
}
