//! rosbag2 bags compressed with zstd (`ros2 bag record --compression-format zstd`): in `file`
//! mode each storage file is one zstd stream (`bag_0.db3.zstd`), which is unpacked, streaming,
//! into a temporary `.db3` beside the other temporary files and removed when the conversion
//! ends; in `message` mode each row's `data` is one zstd frame, unpacked as it is read.
//! Memory stays bounded either way (one decoder window, one message).

use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::log::LogError;

/// How a bag's data is compressed (its metadata's `compression_mode`; zstd the one format).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Compression {
    None,
    /// Each storage file is a zstd stream.
    File,
    /// Each message's data is a zstd frame.
    Message,
}

/// A storage file unpacked into a temporary `.db3`, removed when dropped.
pub(super) struct Unpacked {
    pub path: PathBuf,
    /// Why the unpacked file ends early, if the stream was cut or damaged.
    pub warning: Option<String>,
}

impl Drop for Unpacked {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Unpacks the zstd stream `src` into a temporary file. A stream cut short or damaged keeps
/// what decoded before the damage (SQLite then reads the pages that are there), with a warning.
pub(super) fn unpack(src: &Path) -> Result<Unpacked, LogError> {
    let input = File::open(src)
        .map_err(|e| LogError::Other(format!("{}: cannot open: {e}", src.display())))?;
    let out = Unpacked {
        path: crate::log::convert::temp_path(src).with_extension("db3"),
        warning: None,
    };
    let file = File::create(&out.path).map_err(|e| {
        LogError::Other(format!(
            "{}: cannot write the unpacked bag file {}: {e}",
            src.display(),
            out.path.display()
        ))
    })?;
    let mut writer = BufWriter::new(file);
    let copied = zstd::stream::read::Decoder::new(BufReader::new(input))
        .and_then(|mut d| std::io::copy(&mut d, &mut writer));
    writer
        .flush()
        .map_err(|e| LogError::Other(format!("{}: {e}", out.path.display())))?;
    match copied {
        Ok(0) => Err(LogError::Other(format!(
            "{}: not a zstd stream of a .db3 file (nothing decompressed); is the bag's \
             compression_mode right in its metadata.yaml?",
            src.display()
        ))),
        Ok(_) => Ok(out),
        Err(e) => {
            let written = std::fs::metadata(&out.path).map(|m| m.len()).unwrap_or(0);
            if written == 0 {
                return Err(LogError::Other(format!(
                    "{}: its zstd stream is damaged from the start ({e}); the file is not a \
                     compressed .db3, or it is corrupt",
                    src.display()
                )));
            }
            let mut out = out;
            out.warning = Some(format!(
                "{}: its zstd stream ends after {written} bytes of the .db3 ({e}): the file was \
                 cut or damaged; the messages in the part that decompressed are read",
                src.display()
            ));
            Ok(out)
        }
    }
}

/// The largest message a frame may unpack to, bytes: a damaged header claiming more is refused
/// instead of allocated.
const MAX_MESSAGE_BYTES: usize = 1 << 30;

/// Unpacks messages' zstd frames with one decoder context for them all (a context per message
/// costs more than the message: 8× slower on the shipped log's 180 000 small messages).
pub(super) struct MessageUnpacker(zstd::bulk::Decompressor<'static>);

impl MessageUnpacker {
    pub(super) fn new() -> Result<MessageUnpacker, LogError> {
        zstd::bulk::Decompressor::new()
            .map(MessageUnpacker)
            .map_err(|e| LogError::Other(format!("zstd: {e}")))
    }

    /// A message's data unpacked from its zstd frame, or why not.
    pub(super) fn unpack(&mut self, data: &[u8]) -> Result<Vec<u8>, String> {
        match zstd::bulk::Decompressor::upper_bound(data) {
            Some(n) if n > MAX_MESSAGE_BYTES => Err(format!(
                "a frame claims {n} bytes, more than any message; its header is damaged"
            )),
            Some(n) => self.0.decompress(data, n).map_err(|e| e.to_string()),
            // A frame that records no size: streamed.
            None => zstd::stream::decode_all(data).map_err(|e| e.to_string()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stream_cut_short_keeps_its_decoded_prefix_with_a_warning() {
        let dir = std::env::temp_dir().join(format!("lolo-id-zstd-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // Text-like bytes that compress about 2:1, so that part of the stream holds whole blocks.
        let mut x = 1u32;
        let plain: Vec<u8> = (0..1_000_000)
            .map(|_| {
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12_345);
                b'a' + ((x >> 16) % 16) as u8
            })
            .collect();
        let packed = zstd::stream::encode_all(&plain[..], 3).unwrap();
        let whole = dir.join("whole.db3.zstd");
        std::fs::write(&whole, &packed).unwrap();
        let u = unpack(&whole).unwrap();
        assert_eq!(std::fs::read(&u.path).unwrap(), plain);
        assert!(u.warning.is_none());
        let cut = dir.join("cut.db3.zstd");
        std::fs::write(&cut, &packed[..packed.len() / 2]).unwrap();
        let u = unpack(&cut).unwrap();
        let got = std::fs::read(&u.path).unwrap();
        assert!(!got.is_empty() && got.len() < plain.len() && plain.starts_with(&got));
        assert!(u.warning.as_deref().unwrap().contains("was cut or damaged"));
        let path = u.path.clone();
        drop(u);
        assert!(!path.exists(), "the unpacked file is removed");
        let junk = dir.join("junk.db3.zstd");
        std::fs::write(&junk, b"SQLite format 3\0 not compressed").unwrap();
        let e = unpack(&junk).err().unwrap().to_string();
        assert!(e.contains("damaged from the start"), "{e}");
        let mut m = MessageUnpacker::new().unwrap();
        let frame = zstd::stream::encode_all(&plain[..1000], 1).unwrap();
        assert_eq!(m.unpack(&frame).unwrap(), &plain[..1000]);
        assert!(m.unpack(b"abc").is_err());
        assert!(m.unpack(&frame[..frame.len() - 3]).is_err(), "a cut frame");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
