//! Helpers shared by the video I/O tests.
#![allow(dead_code)]

use std::path::PathBuf;

/// `../shared/data` next to the project root.
pub const DATA_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data");

/// Path of a real recording in the shared data directory; panics saying where it looked when
/// the file is missing.
pub fn data_file(name: &str) -> PathBuf {
    let p = PathBuf::from(DATA_DIR).join(name);
    assert!(
        p.is_file(),
        "test data file {name} not found: looked for {} (the shared data directory ../shared/data must sit next to the project root)",
        p.display()
    );
    p
}

/// Resident set size of this process in kB (`VmRSS` in /proc/self/status).
pub fn rss_kb() -> Option<u64> {
    status_kb("VmRSS:")
}

/// Peak resident set size of this process since the last reset in kB (`VmHWM`; reset by
/// writing `5` to /proc/self/clear_refs).
pub fn peak_rss_kb() -> Option<u64> {
    status_kb("VmHWM:")
}

/// A kB field of /proc/self/status.
fn status_kb(key: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines()
        .find(|l| l.starts_with(key))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

/// Small deterministic generator for test data (xorshift64*).
pub struct Rng(pub u64);

impl Rng {
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    pub fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
    pub fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.next() as u8).collect()
    }
}

/// Pack 12-bit samples two per three bytes (`p0 = b0 << 4 | b1 >> 4`, `p1 = (b1 & 0xF) << 8 | b2`).
pub fn pack12(samples: &[u16]) -> Vec<u8> {
    assert!(samples.len().is_multiple_of(2));
    let mut out = Vec::with_capacity(samples.len() / 2 * 3);
    for p in samples.chunks_exact(2) {
        let (a, b) = (p[0] & 0xFFF, p[1] & 0xFFF);
        out.push((a >> 4) as u8);
        out.push((((a & 0xF) << 4) | (b >> 8)) as u8);
        out.push((b & 0xFF) as u8);
    }
    out
}

/// A minimal `.cih` text header.
pub fn cih_text(
    width: usize,
    height: usize,
    frames: usize,
    bits: u32,
    rate: f64,
    step: u32,
) -> String {
    format!(
        "#Camera Information Header\r\nCamera Type : Test Camera\r\nRecord Rate(fps) : {rate}\r\nTotal Frame : {frames}\r\nSave Step : {step}\r\nImage Width : {width}\r\nImage Height : {height}\r\nColor Type : Mono\r\nColor Bit : {bits}\r\nFile Format : MRaw\r\nEffectiveBit Depth : 12\r\nEffectiveBit Side : Lower\r\nEND\r\n"
    )
}

/// Assert an error message is one line and contains every needle; returns it.
pub fn one_line_containing(err: &dyn std::fmt::Display, needles: &[&str]) -> String {
    let msg = err.to_string();
    println!("error message: {msg}");
    assert!(
        !msg.contains('\n'),
        "error message is not one line: {msg:?}"
    );
    for n in needles {
        assert!(
            msg.contains(n),
            "error message {msg:?} does not mention {n:?}"
        );
    }
    msg
}
