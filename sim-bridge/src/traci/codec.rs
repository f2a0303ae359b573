//! Byte-level encoding: a checked reader over a reply and append-only writers for requests.
//!
//! All integers are big-endian. The reader never panics: every read checks the bytes left
//! and returns a [`DecodeError`] naming the field and its offset.

use super::error::{DecodeError, Problem};

/// A checked cursor over the bytes of one reply message.
#[derive(Debug, Clone)]
pub struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    /// A reader at the start of `bytes`.
    pub fn new(bytes: &'a [u8]) -> Self {
        Reader { bytes, pos: 0 }
    }

    /// Offset of the next byte to read.
    pub fn position(&self) -> usize {
        self.pos
    }

    /// Bytes not yet read.
    pub fn remaining(&self) -> usize {
        self.bytes.len().saturating_sub(self.pos)
    }

    /// True when every byte was read.
    pub fn is_empty(&self) -> bool {
        self.remaining() == 0
    }

    /// An error for the field `what` at the current position.
    pub fn error(&self, what: &'static str, problem: Problem) -> DecodeError {
        DecodeError {
            what,
            offset: self.pos,
            problem,
        }
    }

    /// The next `n` bytes.
    pub fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], DecodeError> {
        let available = self.remaining();
        let end = self.pos.checked_add(n).filter(|_| n <= available);
        match end.and_then(|end| self.bytes.get(self.pos..end)) {
            Some(slice) => {
                self.pos += n;
                Ok(slice)
            }
            None => Err(self.error(
                what,
                Problem::Truncated {
                    needed: n,
                    available,
                },
            )),
        }
    }

    fn array<const N: usize>(&mut self, what: &'static str) -> Result<[u8; N], DecodeError> {
        let slice = self.take(N, what)?;
        let mut out = [0u8; N];
        out.copy_from_slice(slice);
        Ok(out)
    }

    /// An unsigned byte.
    pub fn u8(&mut self, what: &'static str) -> Result<u8, DecodeError> {
        Ok(self.array::<1>(what)?[0])
    }

    /// A signed byte.
    pub fn i8(&mut self, what: &'static str) -> Result<i8, DecodeError> {
        Ok(i8::from_be_bytes(self.array(what)?))
    }

    /// A big-endian int32.
    pub fn i32(&mut self, what: &'static str) -> Result<i32, DecodeError> {
        Ok(i32::from_be_bytes(self.array(what)?))
    }

    /// A big-endian IEEE double.
    pub fn f64(&mut self, what: &'static str) -> Result<f64, DecodeError> {
        Ok(f64::from_be_bytes(self.array(what)?))
    }

    /// An int32 count of items that each take at least `min_item_size` bytes; rejects
    /// negative counts and counts the rest of the reply cannot hold (so a corrupt count
    /// never triggers a huge allocation).
    pub fn count(
        &mut self,
        min_item_size: usize,
        what: &'static str,
    ) -> Result<usize, DecodeError> {
        let start = self.pos;
        let n = self.i32(what)?;
        let fits = usize::try_from(n)
            .ok()
            .filter(|&n| n.saturating_mul(min_item_size) <= self.remaining());
        fits.ok_or(DecodeError {
            what,
            offset: start,
            problem: Problem::BadLength(i64::from(n)),
        })
    }

    /// A command length: one byte, or 0 followed by an int32 ("extended" length). Returns
    /// the length as stated (it includes the length field itself).
    pub fn command_length(&mut self, what: &'static str) -> Result<usize, DecodeError> {
        let start = self.pos;
        let short = self.u8(what)?;
        if short != 0 {
            return Ok(usize::from(short));
        }
        let long = self.i32(what)?;
        usize::try_from(long).map_err(|_| DecodeError {
            what,
            offset: start,
            problem: Problem::BadLength(i64::from(long)),
        })
    }

    /// An int32-length-prefixed UTF-8 string.
    pub fn string(&mut self, what: &'static str) -> Result<&'a str, DecodeError> {
        let len = self.count(1, what)?;
        let start = self.pos;
        let bytes = self.take(len, what)?;
        std::str::from_utf8(bytes).map_err(|_| DecodeError {
            what,
            offset: start,
            problem: Problem::NotUtf8,
        })
    }

    /// A type tag that must equal `expected`.
    pub fn expect_type(&mut self, expected: u8, what: &'static str) -> Result<(), DecodeError> {
        let start = self.pos;
        let found = self.u8(what)?;
        if found == expected {
            Ok(())
        } else {
            Err(DecodeError {
                what,
                offset: start,
                problem: Problem::UnexpectedType { expected, found },
            })
        }
    }

    /// A typed string (tag 0x0c, then the string).
    pub fn typed_string(&mut self, what: &'static str) -> Result<&'a str, DecodeError> {
        self.expect_type(super::ids::ty::STRING, what)?;
        self.string(what)
    }

    /// A typed double (tag 0x0b, then the double).
    pub fn typed_f64(&mut self, what: &'static str) -> Result<f64, DecodeError> {
        self.expect_type(super::ids::ty::DOUBLE, what)?;
        self.f64(what)
    }

    /// A typed int (tag 0x09, then the int32).
    pub fn typed_i32(&mut self, what: &'static str) -> Result<i32, DecodeError> {
        self.expect_type(super::ids::ty::INTEGER, what)?;
        self.i32(what)
    }

    /// Skips to absolute offset `end` (must not lie behind the cursor nor past the end).
    pub fn seek_to(&mut self, end: usize, what: &'static str) -> Result<(), DecodeError> {
        if end < self.pos {
            return Err(self.error(what, Problem::BadLength(end as i64)));
        }
        self.take(end - self.pos, what).map(|_| ())
    }
}

/// Append-only request encoding into a reusable byte buffer.
pub(crate) mod put {
    use super::super::error::Error;
    use super::super::ids::ty;

    pub fn u8(buf: &mut Vec<u8>, v: u8) {
        buf.push(v);
    }

    pub fn i32(buf: &mut Vec<u8>, v: i32) {
        buf.extend_from_slice(&v.to_be_bytes());
    }

    pub fn f64(buf: &mut Vec<u8>, v: f64) {
        buf.extend_from_slice(&v.to_be_bytes());
    }

    pub fn len_i32(n: usize) -> Result<i32, Error> {
        i32::try_from(n).map_err(|_| Error::Encode("length does not fit in an int32"))
    }

    pub fn string(buf: &mut Vec<u8>, s: &str) -> Result<(), Error> {
        i32(buf, len_i32(s.len())?);
        buf.extend_from_slice(s.as_bytes());
        Ok(())
    }

    pub fn typed_i32(buf: &mut Vec<u8>, v: i32) {
        u8(buf, ty::INTEGER);
        i32(buf, v);
    }

    pub fn typed_f64(buf: &mut Vec<u8>, v: f64) {
        u8(buf, ty::DOUBLE);
        f64(buf, v);
    }

    pub fn typed_byte(buf: &mut Vec<u8>, v: i8) {
        u8(buf, ty::BYTE);
        buf.extend_from_slice(&v.to_be_bytes());
    }

    pub fn typed_ubyte(buf: &mut Vec<u8>, v: u8) {
        u8(buf, ty::UBYTE);
        u8(buf, v);
    }

    pub fn typed_string(buf: &mut Vec<u8>, s: &str) -> Result<(), Error> {
        u8(buf, ty::STRING);
        string(buf, s)
    }

    pub fn compound(buf: &mut Vec<u8>, items: i32) {
        u8(buf, ty::COMPOUND);
        i32(buf, items);
    }

    /// Starts a command: reserves the extended 6-byte header `[0][len i32][id]` and
    /// returns where it starts, for [`end_command`].
    pub fn begin_command(buf: &mut Vec<u8>, id: u8) -> usize {
        let start = buf.len();
        buf.extend_from_slice(&[0, 0, 0, 0, 0, id]);
        start
    }

    /// Finishes the command begun at `start`: writes its length, and shrinks the header
    /// to the short form `[len u8][id]` when the command fits in 255 bytes.
    pub fn end_command(buf: &mut Vec<u8>, start: usize) -> Result<(), Error> {
        let body = buf.len() - start - 6;
        if body + 2 <= 255 {
            // Short form: drop the 4 bytes of the int32 length.
            buf.drain(start + 1..start + 5);
            if let Some(len) = buf.get_mut(start) {
                *len = (body + 2) as u8;
            }
        } else {
            let total = len_i32(body + 6)?.to_be_bytes();
            if let Some(field) = buf.get_mut(start + 1..start + 5) {
                field.copy_from_slice(&total);
            }
        }
        Ok(())
    }
}
