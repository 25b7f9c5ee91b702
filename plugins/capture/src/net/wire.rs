//! Little-endian byte cursors for the network protocols: every read returns `None` past the
//! end instead of panicking, and the matching appends for the emulators.

/// A read position in a received packet.
#[derive(Clone, Copy, Debug)]
pub struct Cursor<'a> {
    buf: &'a [u8],
    pos: usize,
}

macro_rules! read_le {
    ($($name:ident: $t:ty),*) => {$(
        pub fn $name(&mut self) -> Option<$t> {
            let b = self.take(std::mem::size_of::<$t>())?;
            Some(<$t>::from_le_bytes(b.try_into().ok()?))
        }
    )*};
}

impl<'a> Cursor<'a> {
    pub fn new(buf: &'a [u8]) -> Self {
        Cursor { buf, pos: 0 }
    }

    pub fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    pub fn position(&self) -> usize {
        self.pos
    }

    /// The next `n` bytes.
    pub fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.buf.len())?;
        let b = &self.buf[self.pos..end];
        self.pos = end;
        Some(b)
    }

    pub fn skip(&mut self, n: usize) -> Option<()> {
        self.take(n).map(|_| ())
    }

    /// `count` items of `size` bytes each, skipped (`None` if they do not fit).
    pub fn skip_items(&mut self, count: u32, size: usize) -> Option<()> {
        self.skip(usize::try_from(count).ok()?.checked_mul(size)?)
    }

    read_le!(u16: u16, u32: u32, i32: i32, u64: u64, i64: i64, f32: f32, f64: f64);

    /// Three `f32`, widened.
    pub fn vec3(&mut self) -> Option<[f64; 3]> {
        Some([
            f64::from(self.f32()?),
            f64::from(self.f32()?),
            f64::from(self.f32()?),
        ])
    }

    /// A NUL-terminated string (the NUL consumed, not returned).
    pub fn cstr(&mut self) -> Option<&'a [u8]> {
        let rest = &self.buf[self.pos..];
        let n = rest.iter().position(|&b| b == 0)?;
        self.pos += n + 1;
        Some(&rest[..n])
    }

    /// A fixed-size field holding a NUL-padded string.
    pub fn fixed_str(&mut self, n: usize) -> Option<&'a [u8]> {
        let b = self.take(n)?;
        Some(&b[..b.iter().position(|&c| c == 0).unwrap_or(n)])
    }
}

/// Appends little-endian values to a packet being built.
pub trait Put {
    fn put_u16(&mut self, v: u16);
    fn put_u32(&mut self, v: u32);
    fn put_u64(&mut self, v: u64);
    fn put_i64(&mut self, v: i64);
    fn put_f32(&mut self, v: f32);
    fn put_f64(&mut self, v: f64);
    /// The bytes then a NUL.
    fn put_cstr(&mut self, s: &str);
    /// Overwrites the `u32` at `at` (a size known only once the rest is written).
    fn patch_u32(&mut self, at: usize, v: u32);
}

impl Put for Vec<u8> {
    fn put_u16(&mut self, v: u16) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn put_u32(&mut self, v: u32) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn put_u64(&mut self, v: u64) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn put_i64(&mut self, v: i64) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn put_f32(&mut self, v: f32) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn put_f64(&mut self, v: f64) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn put_cstr(&mut self, s: &str) {
        self.extend_from_slice(s.as_bytes());
        self.push(0);
    }
    fn patch_u32(&mut self, at: usize, v: u32) {
        self[at..at + 4].copy_from_slice(&v.to_le_bytes());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_what_was_put_and_stops_at_the_end() {
        let mut b = Vec::new();
        b.put_u32(7);
        b.put_f32(1.5);
        b.put_cstr("abc");
        b.put_u16(9);
        let mut c = Cursor::new(&b);
        assert_eq!(c.u32(), Some(7));
        assert_eq!(c.f32(), Some(1.5));
        assert_eq!(c.cstr(), Some(&b"abc"[..]));
        assert_eq!(c.u16(), Some(9));
        assert_eq!((c.remaining(), c.u16(), c.cstr()), (0, None, None));
        assert_eq!(Cursor::new(&[1, 2]).skip_items(u32::MAX, usize::MAX), None);
        assert_eq!(Cursor::new(b"ab\0\0cd").fixed_str(4), Some(&b"ab"[..]));
    }
}
