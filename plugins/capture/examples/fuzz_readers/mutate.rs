//! Structure-aware byte mutations of real sample files, for fuzzing the file readers on stable
//! Rust: bit flips, interesting integers and floats (in both byte orders), truncation, chunk
//! insertion, duplication and deletion, biased towards the header and parameter blocks of C3D
//! files and the header lines of text files.

use rand::{Rng, RngCore};

const INTERESTING16: [u16; 10] = [
    0, 1, 0x7f, 0x80, 0xff, 0x100, 0x7fff, 0x8000, 0xfffe, 0xffff,
];
const INTERESTING_F32: [f32; 9] = [
    0.0,
    -0.0,
    -1.0,
    1.0e38,
    -32768.0,
    f32::NAN,
    f32::INFINITY,
    1.0e-40,
    65536.0,
];
const TEXT_TOKENS: [&str; 12] = [
    "\t",
    "\n",
    "NaN",
    "-",
    "1e308",
    "99999999999",
    "",
    "inf",
    ",",
    "\r\n",
    "0",
    "-1",
];

/// Applies 1 to 8 random mutations to `data`. `hot` is how many leading bytes to favour.
pub fn mutate(rng: &mut impl RngCore, data: &mut Vec<u8>, hot: usize, text: bool) {
    let n = rng.random_range(1..=8);
    for _ in 0..n {
        if data.is_empty() {
            data.push(rng.random());
        }
        let len = data.len();
        let span = if rng.random_bool(0.6) {
            hot.min(len).max(1)
        } else {
            len
        };
        let at = rng.random_range(0..span);
        match rng.random_range(0..if text { 8 } else { 7 }) {
            0 => data[at] ^= 1 << rng.random_range(0..8),
            1 => data[at] = rng.random(),
            2 => {
                let v = INTERESTING16[rng.random_range(0..INTERESTING16.len())];
                let b = if rng.random_bool(0.5) {
                    v.to_le_bytes()
                } else {
                    v.to_be_bytes()
                };
                put(data, at, &b);
            }
            3 => {
                let v = INTERESTING_F32[rng.random_range(0..INTERESTING_F32.len())];
                put(data, at, &v.to_le_bytes());
            }
            4 => data.truncate(at),
            5 => {
                let end = (at + rng.random_range(1..=64)).min(len);
                let chunk = data[at..end].to_vec();
                let to = rng.random_range(0..=data.len());
                data.splice(to..to, chunk);
            }
            6 => {
                let end = (at + rng.random_range(1..=512)).min(len);
                data.drain(at..end);
            }
            _ => {
                let tok = TEXT_TOKENS[rng.random_range(0..TEXT_TOKENS.len())].as_bytes();
                let end = (at + rng.random_range(0..8)).min(len);
                data.splice(at..end, tok.iter().copied());
            }
        }
    }
}

fn put(data: &mut [u8], at: usize, bytes: &[u8]) {
    for (d, s) in data.iter_mut().skip(at).zip(bytes) {
        *d = *s;
    }
}
