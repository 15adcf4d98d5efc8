//! The messages as the file stores them: block after block by byte offset, each chunk's
//! messages in their stored order (reads hand them out in log-time order instead).

use mcap::records::op;

use super::records::message_header;
use super::{damaged_chunk, McapLog};

/// A message's header, as the file stores it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StoredMessage<'a> {
    pub topic: &'a str,
    pub channel_id: u16,
    /// Log and publish times, ns.
    pub log_time: u64,
    pub publish_time: u64,
}

impl McapLog {
    /// Visits the header of every message in file order (a message on a channel the file
    /// does not define is passed over). One chunk is decompressed at a time and its pages are
    /// released after it, so memory stays that of one chunk whatever the file's size. A
    /// damaged block is skipped and named in [`Self::warnings`], as reads do; returns how many
    /// were skipped.
    pub fn walk_file_order(&self, visit: &mut dyn FnMut(StoredMessage<'_>)) -> usize {
        let mut order: Vec<usize> = (0..self.blocks.len()).collect();
        order.sort_unstable_by_key(|&i| self.blocks[i].offset);
        let mut skipped = 0;
        for i in order {
            let b = &self.blocks[i];
            let res = self.block_records(b, &mut |opcode, body| {
                if opcode == op::MESSAGE {
                    let h = message_header(body)?;
                    if let Some(ch) = self.channels.get(&h.channel_id) {
                        visit(StoredMessage {
                            topic: &ch.topic,
                            channel_id: h.channel_id,
                            log_time: h.log_time,
                            publish_time: h.publish_time,
                        });
                    }
                }
                Ok(())
            });
            self.data.release(b.offset..b.end);
            if let Err(e) = res {
                skipped += 1;
                self.warn_once(b.offset, || damaged_chunk(b, &e));
            }
        }
        skipped
    }
}
