//! A chunk's records: decompressed once and CRC-checked before any is handed on.

use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::crc32::crc32;
use super::records::{walk_records, Rd, RecordFn, RECORD_HEADER};

/// A chunk claiming more uncompressed bytes than this, or more than 64 MiB at over 1024 times
/// its compressed size, is taken as damaged rather than allocated: writers use chunks of a
/// few MB (a chunk is larger only to hold one large message).
const MAX_PLAUSIBLE_CHUNK: u64 = 1 << 30;

/// What the chunk index says of a chunk, checked against the chunk's own header before it is
/// decompressed.
#[derive(Debug, Clone)]
pub(super) struct ChunkSizes {
    pub(super) compression: std::sync::Arc<str>,
    pub(super) compressed: u64,
    pub(super) uncompressed: u64,
}

/// The records of a chunk record `rec` (opcode and length included): decompressed once,
/// CRC-checked before any record is passed on, and checked against the chunk index when
/// there is one.
pub(super) fn chunk_records(
    rec: &[u8],
    index: Option<&ChunkSizes>,
    f: &mut RecordFn<'_>,
) -> Result<(), String> {
    let body = rec.get(RECORD_HEADER..).unwrap_or_default();
    let mut r = Rd::new(body);
    let _start = r.u64("message start time")?;
    let _end = r.u64("message end time")?;
    let uncompressed = r.u64("uncompressed size")?;
    let crc = r.u32("uncompressed CRC")?;
    let compression = r.string("compression")?;
    let compressed = r.u64("compressed size")?;
    let payload = r.bytes(compressed, "compressed records")?;
    if let Some(ix) = index {
        if *ix.compression != *compression
            || ix.compressed != compressed
            || ix.uncompressed != uncompressed
        {
            let (c, cs, us) = (&ix.compression, ix.compressed, ix.uncompressed);
            return Err(format!(
                "its header (compression `{compression}`, {compressed} → {uncompressed} bytes) disagrees with the chunk index (`{c}`, {cs} → {us} bytes)"
            ));
        }
    }
    if uncompressed > MAX_PLAUSIBLE_CHUNK
        || (uncompressed > 64 << 20 && uncompressed / 1024 > compressed)
    {
        return Err(format!(
            "it claims {uncompressed} uncompressed bytes from {compressed} compressed ones"
        ));
    }
    if compression.is_empty() {
        if compressed != uncompressed {
            return Err(format!(
                "it is uncompressed but gives {compressed} compressed and {uncompressed} uncompressed bytes"
            ));
        }
        if crc != 0 {
            let calculated = crc32(payload);
            if calculated != crc {
                return Err(crc_mismatch(crc, calculated));
            }
        }
        return walk_records(payload, f);
    }
    // Decompression is mcap's (the decoders are not public otherwise): its linear reader,
    // fed this one chunk record, decompresses it whole into one buffer, checks the CRC and
    // then hands out the records from that buffer.
    let limit = usize::try_from(uncompressed.max(rec.len() as u64))
        .map_err(|_| format!("it claims {uncompressed} uncompressed bytes"))?;
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(limit),
    );
    let mut fed = false;
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| mcap_reason(&e, &compression))? {
            LinearReadEvent::ReadRequest(_) if !fed => {
                reader.insert(rec.len()).copy_from_slice(rec);
                reader.notify_read(rec.len());
                fed = true;
            }
            // Asking for more than the whole record: the chunk is short of data.
            LinearReadEvent::ReadRequest(_) => reader.notify_read(0),
            LinearReadEvent::Record { data, opcode } => f(opcode, data)?,
        }
    }
    Ok(())
}

fn crc_mismatch(saved: u32, calculated: u32) -> String {
    format!("its CRC does not match: stored {saved:08x}, computed {calculated:08x}")
}

/// A reason in words for an error of mcap's chunk reader.
fn mcap_reason(e: &mcap::McapError, compression: &str) -> String {
    use mcap::McapError as E;
    match e {
        E::BadChunkCrc { saved, calculated } => crc_mismatch(*saved, *calculated),
        E::UnsupportedCompression(_) => format!(
            "compression `{compression}` is not supported: this build reads zstd and uncompressed chunks"
        ),
        E::DecompressionError(m) => format!("{compression} decompression failed: {m}"),
        E::UnexpectedEof | E::UnexpectedEoc => {
            "its compressed data ends before its records do".to_string()
        }
        other => other.to_string(),
    }
}
