//! A small refillable byte buffer shared by all readers.
//!
//! Why not `BufReader`: the binary readers want a *contiguous* slice of exactly one record
//! (`need`), the text readers want one line as a borrowed slice without copying it
//! (`next_line`), and every error wants the absolute byte offset or line number. One buffer
//! that does all three keeps memory bounded (one chunk, grown only for a single over-long
//! record or line, and never beyond the caller's limit) whatever the file declares.

use std::io::{self, Read};

use super::MeshIoError;

/// Default chunk size: large enough that refills are rare, small against any mesh.
const CHUNK: usize = 256 * 1024;

pub(crate) struct Input<R> {
    inner: R,
    buf: Vec<u8>,
    pos: usize,
    end: usize,
    /// Absolute offset of `buf[0]` in the input.
    base: u64,
    eof: bool,
    /// Total size of the input when known (file length, slice length).
    total: Option<u64>,
    /// Number of lines handed out by `next_line` so far (so the last one is line `line`).
    line: usize,
}

impl<R: Read> Input<R> {
    pub(crate) fn new(inner: R, total: Option<u64>) -> Self {
        Input {
            inner,
            buf: vec![0; CHUNK],
            pos: 0,
            end: 0,
            base: 0,
            eof: false,
            total,
            line: 0,
        }
    }

    /// Absolute offset of the next unread byte.
    pub(crate) fn offset(&self) -> u64 {
        self.base + self.pos as u64
    }

    /// 1-based number of the line most recently returned by `next_line`.
    pub(crate) fn line(&self) -> usize {
        self.line
    }

    /// Bytes left after the current position, when the input size is known.
    pub(crate) fn remaining_hint(&self) -> Option<u64> {
        self.total.map(|t| t.saturating_sub(self.offset()))
    }

    pub(crate) fn total(&self) -> Option<u64> {
        self.total
    }

    fn compact(&mut self) {
        if self.pos > 0 {
            self.buf.copy_within(self.pos..self.end, 0);
            self.base += self.pos as u64;
            self.end -= self.pos;
            self.pos = 0;
        }
    }

    /// Reads more bytes after `end`, making room first. `false` at end of input.
    fn refill(&mut self) -> io::Result<bool> {
        if self.eof {
            return Ok(false);
        }
        if self.end == self.buf.len() {
            if self.pos > 0 {
                self.compact();
            } else {
                let len = self.buf.len().max(CHUNK);
                self.buf.resize(len * 2, 0);
            }
        }
        loop {
            match self.inner.read(&mut self.buf[self.end..]) {
                Ok(0) => {
                    self.eof = true;
                    return Ok(false);
                }
                Ok(n) => {
                    self.end += n;
                    return Ok(true);
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e),
            }
        }
    }

    /// Up to `n` bytes from the current position without consuming them (fewer at end).
    pub(crate) fn peek(&mut self, n: usize) -> io::Result<&[u8]> {
        while self.end - self.pos < n {
            if !self.refill()? {
                break;
            }
        }
        let stop = self.end.min(self.pos + n);
        Ok(&self.buf[self.pos..stop])
    }

    /// Exactly `n` contiguous bytes, consumed; `None` when the input ends first.
    /// `n` comes from a header-declared record size, never from a per-record value, so
    /// growing the buffer to `n` is bounded by the header's own length.
    #[inline]
    pub(crate) fn need(&mut self, n: usize) -> io::Result<Option<&[u8]>> {
        if self.end - self.pos < n && !self.fill_to(n)? {
            return Ok(None);
        }
        let start = self.pos;
        self.pos += n;
        Ok(Some(&self.buf[start..start + n]))
    }

    #[cold]
    fn fill_to(&mut self, n: usize) -> io::Result<bool> {
        if self.buf.len() - self.pos < n {
            self.compact();
            if self.buf.len() < n {
                self.buf.resize(n, 0);
            }
        }
        while self.end - self.pos < n {
            if !self.refill()? {
                return Ok(false);
            }
        }
        Ok(true)
    }

    /// Skips `n` bytes (which may be many); `false` when the input ends first.
    pub(crate) fn skip(&mut self, mut n: u64) -> io::Result<bool> {
        loop {
            let avail = (self.end - self.pos) as u64;
            if avail >= n {
                self.pos += n as usize;
                return Ok(true);
            }
            n -= avail;
            self.pos = self.end;
            if !self.refill()? {
                return Ok(false);
            }
        }
    }

    /// Whether everything from here to the end is ASCII whitespace (consumes it).
    pub(crate) fn rest_is_whitespace(&mut self) -> io::Result<Option<u64>> {
        loop {
            while self.pos < self.end {
                if !self.buf[self.pos].is_ascii_whitespace() {
                    return Ok(Some(self.offset()));
                }
                self.pos += 1;
            }
            if !self.refill()? {
                return Ok(None);
            }
        }
    }

    /// The next line (its 1-based number, and its bytes without `\n` / `\r\n`), borrowed until
    /// the next call; `None` at end.
    /// A line longer than `max_len` is an error rather than an unbounded allocation.
    pub(crate) fn next_line(&mut self, max_len: usize) -> Result<Option<(usize, &[u8])>, MeshIoError> {
        Ok(self.next_line_range(max_len)?.map(|(no, r)| (no, &self.buf[r])))
    }

    /// The next line that is not blank once a `comment` byte and what follows it are cut.
    pub(crate) fn next_content_line(&mut self, max_len: usize, comment: u8) -> Result<Option<(usize, &[u8])>, MeshIoError> {
        loop {
            let Some((no, r)) = self.next_line_range(max_len)? else {
                return Ok(None);
            };
            let line = &self.buf[r.clone()];
            let cut = line.iter().position(|&b| b == comment).unwrap_or(line.len());
            if !line[..cut].trim_ascii().is_empty() {
                return Ok(Some((no, &self.buf[r.start..r.start + cut])));
            }
        }
    }

    fn next_line_range(&mut self, max_len: usize) -> Result<Option<(usize, std::ops::Range<usize>)>, MeshIoError> {
        let mut scanned = 0usize; // bytes after `pos` known to hold no '\n'
        loop {
            if let Some(i) = self.buf[self.pos + scanned..self.end].iter().position(|&b| b == b'\n') {
                let start = self.pos;
                let mut stop = self.pos + scanned + i;
                self.pos = stop + 1;
                self.line += 1;
                if stop > start && self.buf[stop - 1] == b'\r' {
                    stop -= 1;
                }
                return Ok(Some((self.line, start..stop)));
            }
            scanned = self.end - self.pos;
            if scanned > max_len {
                return Err(MeshIoError::LineTooLong {
                    line: self.line + 1,
                    limit: max_len,
                });
            }
            if !self.refill()? {
                if self.pos == self.end {
                    return Ok(None);
                }
                // Last line without a terminator.
                let start = self.pos;
                let mut stop = self.end;
                self.pos = self.end;
                self.line += 1;
                if self.buf[stop - 1] == b'\r' {
                    stop -= 1;
                }
                return Ok(Some((self.line, start..stop)));
            }
        }
    }
}

/// Splits a line into whitespace-separated tokens.
pub(crate) fn tokens(line: &[u8]) -> impl Iterator<Item = &[u8]> {
    line.split(|b| b.is_ascii_whitespace()).filter(|t| !t.is_empty())
}

/// A token as `&str` for `str::parse` (non-UTF-8 bytes never form a number anyway).
pub(crate) fn token_str(tok: &[u8]) -> Option<&str> {
    std::str::from_utf8(tok).ok()
}

/// Short printable excerpt of untrusted bytes for an error message. Control characters and
/// the invisible formatting ones (zero-width spaces and joiners, direction marks, the BOM)
/// are escaped (`\u{0}`, `\u{200b}`), not dropped: a token that fails to parse because of an
/// invisible character would otherwise be quoted as a valid-looking number.
pub(crate) fn excerpt(bytes: &[u8]) -> String {
    let cut = &bytes[..bytes.len().min(40)];
    let mut s = String::new();
    for c in String::from_utf8_lossy(cut).chars() {
        let invisible = matches!(c, '\u{200b}'..='\u{200f}' | '\u{202a}'..='\u{202e}' | '\u{2060}'..='\u{2064}' | '\u{feff}');
        if c.is_control() || invisible {
            s.extend(c.escape_default());
        } else {
            s.push(c);
        }
    }
    if bytes.len() > 40 {
        s.push('…');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn excerpt_escapes_control_bytes_and_cuts_long_tokens() {
        assert_eq!(excerpt(b"0.0\x0042"), "0.0\\u{0}42");
        assert_eq!(excerpt(b"1\t2"), "1\\t2");
        assert_eq!(excerpt("0.5\u{200b}".as_bytes()), "0.5\\u{200b}");
        assert_eq!(excerpt(&[b'7'; 50]), format!("{}…", "7".repeat(40)));
    }

    #[test]
    fn lines_across_refills() {
        let text: Vec<u8> = (0..100_000).flat_map(|i| format!("line {i}\r\n").into_bytes()).collect();
        let mut input = Input::new(&text[..], Some(text.len() as u64));
        let mut n = 0;
        while let Some((no, l)) = input.next_line(1024).unwrap() {
            assert_eq!(l, format!("line {n}").as_bytes());
            assert_eq!(no, n + 1);
            n += 1;
        }
        assert_eq!(n, 100_000);
        assert_eq!(input.line(), 100_000);
    }

    #[test]
    fn need_and_skip() {
        let data: Vec<u8> = (0..1_000_000u32).map(|i| i as u8).collect();
        let mut input = Input::new(&data[..], None);
        assert!(input.skip(999_990).unwrap());
        assert_eq!(input.need(4).unwrap().unwrap(), &data[999_990..999_994]);
        assert!(input.need(7).unwrap().is_none());
    }

    #[test]
    fn long_line_is_an_error() {
        let data = vec![b'a'; 10_000];
        let mut input = Input::new(&data[..], None);
        assert!(matches!(input.next_line(100), Err(MeshIoError::LineTooLong { .. })));
    }
}
