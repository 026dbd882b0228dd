//! Length fields of MCAP records checked against what remains of the record
//! before anything is sized by them: `mcap::parse_record` allocates strings
//! and byte arrays by their declared lengths.

use mcap::records::op as opcode;

/// A cursor over a record body that checks every length field against
/// what remains before anything is sized by it.
struct Fields<'a> {
    body: &'a [u8],
    pos: usize,
}

impl Fields<'_> {
    fn skip(&mut self, n: u64, what: &str) -> Result<(), String> {
        let left = (self.body.len() - self.pos) as u64;
        if n > left {
            return Err(format!(
                "{what} declares {n} bytes but only {left} remain in the record"
            ));
        }
        self.pos += n as usize;
        Ok(())
    }

    fn uint(&mut self, width: usize, what: &str) -> Result<u64, String> {
        let start = self.pos;
        self.skip(width as u64, what)?;
        let mut v = [0u8; 8];
        v[..width].copy_from_slice(&self.body[start..self.pos]);
        Ok(u64::from_le_bytes(v))
    }

    /// A u32-prefixed string or byte array.
    fn prefixed(&mut self, what: &str) -> Result<(), String> {
        let n = self.uint(4, what)?;
        self.skip(n, what)
    }

    /// A u32-prefixed map (byte length, then entries): each string entry checked.
    fn string_map(&mut self, what: &str) -> Result<(), String> {
        let n = self.uint(4, what)?;
        let start = self.pos;
        self.skip(n, what)?;
        self.pos = start;
        let end = start + n as usize;
        while self.pos < end {
            self.prefixed(what)?;
            self.prefixed(what)?;
        }
        Ok(())
    }
}

/// Check the length fields of a record whose parse would allocate by them
/// (strings and byte arrays): each must fit inside the record.
pub(super) fn check_lengths(op: u8, body: &[u8]) -> Result<(), String> {
    let mut f = Fields { body, pos: 0 };
    match op {
        opcode::HEADER => {
            f.prefixed("the profile")?;
            f.prefixed("the library")?;
        }
        opcode::SCHEMA => {
            f.uint(2, "the schema id")?;
            f.prefixed("the schema name")?;
            f.prefixed("the schema encoding")?;
            f.prefixed("the schema data")?;
        }
        opcode::CHANNEL => {
            f.uint(4, "the channel ids")?;
            f.prefixed("the topic")?;
            f.prefixed("the message encoding")?;
            f.string_map("the channel metadata")?;
        }
        opcode::CHUNK => {
            f.uint(8, "the chunk start time")?;
            f.uint(8, "the chunk end time")?;
            f.uint(8, "the uncompressed size")?;
            f.uint(4, "the uncompressed CRC")?;
            f.prefixed("the compression")?;
            let n = f.uint(8, "the compressed size")?;
            f.skip(n, "the compressed data")?;
        }
        opcode::CHUNK_INDEX => {
            f.skip(32, "the chunk index")?;
            let n = f.uint(4, "the message index offsets")?;
            f.skip(n, "the message index offsets")?;
            f.uint(8, "the message index length")?;
            f.prefixed("the compression")?;
        }
        opcode::ATTACHMENT => {
            f.skip(16, "the attachment times")?;
            f.prefixed("the attachment name")?;
            f.prefixed("the media type")?;
            let n = f.uint(8, "the attachment data")?;
            f.skip(n, "the attachment data")?;
            f.uint(4, "the attachment CRC")?;
        }
        opcode::ATTACHMENT_INDEX => {
            f.skip(40, "the attachment index")?;
            f.prefixed("the attachment name")?;
            f.prefixed("the media type")?;
        }
        opcode::METADATA => {
            f.prefixed("the metadata name")?;
            f.string_map("the metadata")?;
        }
        opcode::METADATA_INDEX => {
            f.skip(16, "the metadata index")?;
            f.prefixed("the metadata name")?;
        }
        _ => {}
    }
    Ok(())
}
