//! Which `.db3` files make up a rosbag2 bag, from its `metadata.yaml` or its folder.
//!
//! rosbag2's metadata file (<https://github.com/ros2/rosbag2#metadata>, key
//! `rosbag2_bagfile_information`) lists the bag's files under `relative_file_paths` and says
//! under `compression_format` / `compression_mode` whether they (mode `file`) or each message
//! (mode `message`) are compressed. Only the few keys needed here are read, line by line:
//! lolo-id has no YAML parser and needs none for this.

use std::path::{Path, PathBuf};

use super::compressed::Compression;
use crate::log::LogError;

/// The bag's files in recording order, checked to exist, and how they are compressed.
pub(super) fn bag_files(input: &Path) -> Result<(Vec<PathBuf>, Compression), LogError> {
    if !input.is_dir() {
        if input.is_file() {
            let packed = input.extension().is_some_and(|e| e == "zstd");
            let compression = if packed {
                Compression::File
            } else {
                Compression::None
            };
            return Ok((vec![input.to_path_buf()], compression));
        }
        return Err(LogError::Other(format!(
            "{}: no such file or folder; give a rosbag2 folder (with metadata.yaml) or a .db3 file",
            input.display()
        )));
    }
    let yaml = input.join("metadata.yaml");
    let (listed, compression) = match std::fs::read_to_string(&yaml) {
        Ok(text) => {
            let compression = compression(&yaml, &text)?;
            let list = list_value(&text, "relative_file_paths");
            (list.iter().map(|f| input.join(f)).collect(), compression)
        }
        Err(_) => (Vec::new(), Compression::None),
    };
    let files = if listed.is_empty() {
        db3_files(input)?
    } else {
        listed
    };
    if let Some(f) = files.iter().find(|f| !f.is_file()) {
        return Err(LogError::Other(format!(
            "{}: lists {}, which is missing; copy the whole bag folder",
            yaml.display(),
            f.display()
        )));
    }
    if files.is_empty() {
        return Err(LogError::Other(format!(
            "{}: no .db3 file in this folder; is it a rosbag2 bag in sqlite3 storage?",
            input.display()
        )));
    }
    Ok((files, compression))
}

/// The `.db3` files of `dir`, in natural order (`bag_2` before `bag_10`).
fn db3_files(dir: &Path) -> Result<Vec<PathBuf>, LogError> {
    let entries = std::fs::read_dir(dir).map_err(|source| LogError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    let mut files: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("db3")))
        .collect();
    files.sort_by_key(|p| natural_key(p));
    Ok(files)
}

/// `(stem without its trailing number, that number)`.
fn natural_key(path: &Path) -> (String, u64) {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let digits = stem.len() - stem.trim_end_matches(|c: char| c.is_ascii_digit()).len();
    let (head, number) = stem.split_at(stem.len() - digits);
    (head.to_string(), number.parse().unwrap_or(0))
}

/// How the bag is compressed: zstd in `file` or `message` mode (rosbag2 writes the mode in
/// capitals, rosbags in small letters); another format or mode is refused with what to do.
fn compression(yaml: &Path, text: &str) -> Result<Compression, LogError> {
    let format = scalar_value(text, "compression_format").unwrap_or_default();
    if format.is_empty() {
        return Ok(Compression::None);
    }
    let mode = scalar_value(text, "compression_mode").unwrap_or_default();
    match (format.as_str(), mode.to_ascii_lowercase().as_str()) {
        ("zstd", "file") => Ok(Compression::File),
        ("zstd", "message") => Ok(Compression::Message),
        _ => Err(LogError::Other(format!(
            "{}: the bag is compressed ({format}, mode `{mode}`); lolo-id reads zstd in file \
             and message mode; decompress it first (`ros2 bag convert` with an output of \
             compression_format \"\", or `rosbags-convert --src BAG --dst OUT.mcap`)",
            yaml.display()
        ))),
    }
}

/// The value of the first `key: value` line, unquoted.
fn scalar_value(text: &str, key: &str) -> Option<String> {
    text.lines().find_map(|line| {
        let rest = line.trim_start().strip_prefix(key)?.strip_prefix(':')?;
        Some(unquote(rest.trim()).to_string())
    })
}

/// The items of the block list under the first `key:` line (`- item` lines).
fn list_value(text: &str, key: &str) -> Vec<String> {
    let mut lines = text.lines();
    let start = lines.find(|l| l.trim_start().strip_prefix(key) == Some(":"));
    if start.is_none() {
        return Vec::new();
    }
    lines
        .map(str::trim)
        .take_while(|l| l.starts_with('-'))
        .map(|l| unquote(l[1..].trim()).to_string())
        .filter(|s| !s.is_empty())
        .collect()
}

fn unquote(s: &str) -> &str {
    for q in ['"', '\''] {
        if let Some(inner) = s.strip_prefix(q).and_then(|s| s.strip_suffix(q)) {
            return inner;
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    const YAML: &str = "rosbag2_bagfile_information:\n  version: 5\n  relative_file_paths:\n    \
                        - a_0.db3\n    - \"a_1.db3\"\n  compression_format: \"\"\n  \
                        compression_mode: \"\"\n  files:\n    - path: a_0.db3\n";

    #[test]
    fn metadata_lists_files_and_compression() {
        assert_eq!(
            list_value(YAML, "relative_file_paths"),
            ["a_0.db3", "a_1.db3"]
        );
        assert_eq!(
            scalar_value(YAML, "compression_format").as_deref(),
            Some("")
        );
        let m = Path::new("m.yaml");
        assert_eq!(compression(m, YAML).unwrap(), Compression::None);
        let zstd = |mode: &str| {
            YAML.replace("compression_format: \"\"", "compression_format: zstd")
                .replace(
                    "compression_mode: \"\"",
                    &format!("compression_mode: {mode}"),
                )
        };
        assert_eq!(compression(m, &zstd("FILE")).unwrap(), Compression::File);
        assert_eq!(
            compression(m, &zstd("message")).unwrap(),
            Compression::Message
        );
        let e = compression(m, &zstd("storage")).unwrap_err().to_string();
        assert!(e.contains("compressed (zstd, mode `storage`)"), "{e}");
        let lz4 = YAML.replace("compression_format: \"\"", "compression_format: lz4");
        assert!(compression(m, &lz4).is_err());
        // rosbags writes the list without indentation of its items.
        let flat = "relative_file_paths:\n- x.db3\nstorage_identifier: sqlite3\n";
        assert_eq!(list_value(flat, "relative_file_paths"), ["x.db3"]);
    }

    #[test]
    fn files_sort_naturally() {
        let mut v: Vec<PathBuf> = ["b_10.db3", "b_2.db3", "b_0.db3"].map(PathBuf::from).into();
        v.sort_by_key(|p| natural_key(p));
        assert_eq!(v, ["b_0.db3", "b_2.db3", "b_10.db3"].map(PathBuf::from));
    }
}
