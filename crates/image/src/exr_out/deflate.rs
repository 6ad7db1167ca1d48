//! The zlib stream of one EXR ZIP block, from its predicted bytes (split, then differenced plus
//! 128, as [`super::zip_words`] makes them). Knows nothing about EXR beyond what those bytes
//! look like.
//!
//! # What it finds
//!
//! Deflate (RFC 1950/1951) leaves the encoder free to choose its matches. After OpenEXR's
//! split and predictor, the repeats a render's floats have are short-range: a run of equal
//! samples (the background's colour, `depth.Z` = +∞, a zero normal, a constant alpha) becomes
//! a run of one byte (zero) or of two alternating ones (a sample's two bytes in a half), and
//! the previous row of the same channel is further back than deflate's 32 KiB window at any
//! width above 1 000 pixels with four AOVs. So the only match tried is at distance 2, which
//! also covers runs (distance 1): 16 positions are compared at once, and where no 4 bytes
//! repeat, 13 literals are taken at once. The mantissa's low bytes are noise whatever the
//! encoder; what compresses them is the Huffman code, so every block has its own (dynamic)
//! codes where zlib's level 1 uses the static ones.
//!
//! Photo 35 at 1 280 × 1 024 with four AOVs: 0.30 of the raw size, 3 % above zlib-rs's level 1
//! and 11 % above libdeflate's, in 0.45× zlib-rs's instructions (9.5 an input byte, Adler-32
//! included; benches/llvmpipe.md, "Session 8, EXR").
//!
//! # Output
//!
//! A zlib header (deflate, 32 KiB window, no dictionary, "fastest" level), dynamic-Huffman
//! blocks of [`BLOCK_IN`] input bytes, each code complete (a Huffman code with at least two
//! symbols, two distance codes at least) and at most 15 bits (7 for the code-length code), and
//! the Adler-32 of the input. The bytes depend on the input alone.

/// Input bytes per deflate block: each has its own codes. Longer blocks cost less to set up;
/// shorter ones follow the channels' statistics (a block's 16 rows hold 14 channels' halves):
/// at 64 KiB to 256 KiB the files differ by 0.2 %.
const BLOCK_IN: usize = 128 << 10;

use wide::u8x16;

/// The distance every match is at (see the module doc).
const DIST: usize = 2;

/// Longest match deflate codes.
const MAX_MATCH: usize = 258;

/// A run of literals, then a match of `len` bytes at [`DIST`] (`len` = 0: no match, the end of
/// a block).
#[derive(Clone, Copy)]
struct Token {
    literals: u32,
    len: u32,
}

/// What an encoder reuses from block to block.
#[derive(Default)]
pub(super) struct Deflater {
    tokens: Vec<Token>,
}

/// The bound [`Deflater::zlib`] writes within for `n` input bytes: a literal's code is at most
/// 15 bits, a match of 4 bytes or more at most 15 + 5 + 15 bits (DIST's code has no extra
/// bits), the end of a block 15, and a block's header at most 3 + 14 + 19 × 3 bits and 316
/// code-length symbols of 7 bits with 7 extra bits at most: 2 bytes an input byte, 600 a
/// block, the zlib header and Adler-32.
pub(super) fn bound(n: usize) -> usize {
    n * 2 + n.div_ceil(BLOCK_IN).max(1) * 600 + 8
}

impl Deflater {
    /// Writes the zlib stream of `data` at the start of `out` (grown to [`bound`] where it is
    /// shorter, never shrunk or cleared: every byte of the stream is written), and returns
    /// its length.
    pub(super) fn zlib(&mut self, data: &[u8], out: &mut Vec<u8>) -> usize {
        let need = bound(data.len());
        if out.len() < need {
            out.resize(need, 0);
        }
        // CMF: deflate, 32 KiB window; FLG: level "fastest", no dictionary, check bits
        // (0x7801 is a multiple of 31).
        out[0] = 0x78;
        out[1] = 0x01;
        let mut bits = Bits {
            out: &mut out[..],
            at: 2,
            buf: 0,
            n: 0,
        };
        let mut start = 0;
        loop {
            let end = (start + BLOCK_IN).min(data.len());
            let mut freq = Freq::default();
            tokens(data, start, end, &mut self.tokens, &mut freq);
            block(
                &mut bits,
                &data[start..end],
                &self.tokens,
                &freq,
                end == data.len(),
            );
            start = end;
            if start == data.len() {
                break;
            }
        }
        let at = bits.finish();
        let adler = zlib_rs::adler32::adler32(1, data);
        out[at..at + 4].copy_from_slice(&adler.to_be_bytes());
        at + 4
    }
}

/// Symbol counts of a block: literal/length (0..=285) and distance (0..=29).
struct Freq {
    lit: [u32; 286],
    dist: [u32; 30],
}

impl Default for Freq {
    fn default() -> Freq {
        Freq {
            lit: [0; 286],
            dist: [0; 30],
        }
    }
}

/// Bit k of the result: `data[p + k]` equals `data[p + k - DIST]`, for k in 0..16 (SSE2 on
/// x86-64, `wide`'s portable code elsewhere: the same bits).
#[inline(always)]
fn equal_mask(data: &[u8], p: usize) -> u32 {
    let w = &data[p - DIST..p + 16];
    let cur = u8x16::new(w[DIST..].try_into().expect("16 bytes"));
    let prev = u8x16::new(w[..16].try_into().expect("16 bytes"));
    cur.simd_eq(prev).to_bitmask()
}

/// The tokens of `data[start..end]` (matches may look back before `start`, never past `end`)
/// into `tokens`, the last one with `len` 0; counts their symbols into `freq`.
fn tokens(data: &[u8], start: usize, end: usize, tokens: &mut Vec<Token>, freq: &mut Freq) {
    tokens.clear();
    let (mut p, mut lit_from) = (start, start);
    // The first DIST bytes of the stream have nothing to match.
    if p < DIST {
        p = DIST.min(end);
    }
    while p + 16 <= end {
        // Bit k of m: bytes k..k + 4 repeat (k ≤ 12: the 16 bytes hold such a run).
        let eq = equal_mask(data, p);
        let m = eq & (eq >> 1) & (eq >> 2) & (eq >> 3) & 0x1fff;
        if m == 0 {
            p += 13;
            continue;
        }
        p += m.trailing_zeros() as usize;
        // A match of 4 bytes at least: extend it 16 bytes at a time.
        let max = (end - p).min(MAX_MATCH);
        let mut len = 4;
        while len < max {
            if p + len + 16 <= end {
                let eq = equal_mask(data, p + len);
                if eq == 0xffff {
                    len += 16;
                    continue;
                }
                len += (!eq).trailing_zeros() as usize;
                break;
            }
            if data[p + len] != data[p + len - DIST] {
                break;
            }
            len += 1;
        }
        let len = len.min(max);
        for &b in &data[lit_from..p] {
            freq.lit[b as usize] += 1;
        }
        freq.lit[LEN_CODE[len - 3] as usize] += 1;
        tokens.push(Token {
            literals: (p - lit_from) as u32,
            len: len as u32,
        });
        p += len;
        lit_from = p;
    }
    for &b in &data[lit_from..end] {
        freq.lit[b as usize] += 1;
    }
    tokens.push(Token {
        literals: (end - lit_from) as u32,
        len: 0,
    });
    if tokens.len() > 1 {
        freq.dist[DIST - 1] += tokens.len() as u32 - 1;
    }
}

/// Length symbol (257..=285) of match length 3 + l, for l in 0..=255.
static LEN_CODE: [u16; 256] = len_codes();

const fn len_codes() -> [u16; 256] {
    let mut t = [0u16; 256];
    let mut l = 0;
    while l < 256 {
        t[l] = len_symbol(l as u32).0 as u16;
        l += 1;
    }
    t
}

/// Length symbol, extra bits and their value of match length 3 + l (RFC 1951 §3.2.5).
const fn len_symbol(l: u32) -> (u32, u32, u32) {
    if l < 8 {
        return (257 + l, 0, 0);
    }
    if l == 255 {
        return (285, 0, 0);
    }
    let nb = 31 - l.leading_zeros() - 2;
    (257 + 4 * nb + 4 + ((l >> nb) & 3), nb, l & ((1 << nb) - 1))
}

/// A bit writer, least significant bit first (RFC 1951 §3.1.1), into a buffer known to be
/// large enough ([`bound`]).
struct Bits<'a> {
    out: &'a mut [u8],
    at: usize,
    buf: u64,
    n: u32,
}

impl Bits<'_> {
    /// Appends the `n` low bits of `bits` (`n` ≤ 32, the rest of `bits` zero).
    #[inline(always)]
    fn put(&mut self, bits: u32, n: u32) {
        self.buf |= (bits as u64) << self.n;
        self.n += n;
        if self.n >= 32 {
            self.out[self.at..self.at + 4].copy_from_slice(&(self.buf as u32).to_le_bytes());
            self.at += 4;
            self.buf >>= 32;
            self.n -= 32;
        }
    }

    /// Writes the last partial byte; returns the length written.
    fn finish(mut self) -> usize {
        while self.n > 0 {
            self.out[self.at] = self.buf as u8;
            self.at += 1;
            self.buf >>= 8;
            self.n = self.n.saturating_sub(8);
        }
        self.at
    }
}

/// Order of the code-length code's lengths in a block header (RFC 1951 §3.2.7).
const CL_ORDER: [usize; 19] = [
    16, 17, 18, 0, 8, 7, 9, 6, 10, 5, 11, 4, 12, 3, 13, 2, 14, 1, 15,
];

/// One dynamic-Huffman block: `data` coded as `tokens` say, with codes from `freq`.
fn block(bits: &mut Bits, data: &[u8], tokens: &[Token], freq: &Freq, last: bool) {
    let mut lit_freq = freq.lit;
    lit_freq[256] += 1;
    let mut dist_freq = freq.dist;
    // Two distance codes at least, so that the distance code is complete.
    dist_freq[0] = dist_freq[0].max(1);
    dist_freq[1] = dist_freq[1].max(1);
    let mut lit_len = [0u8; 286];
    let mut dist_len = [0u8; 30];
    code_lengths(&lit_freq, 15, &mut lit_len);
    code_lengths(&dist_freq, 15, &mut dist_len);
    let hlit = 257
        + lit_len[257..]
            .iter()
            .rposition(|&l| l > 0)
            .map_or(0, |p| p + 1);
    let hdist = 1 + dist_len[1..]
        .iter()
        .rposition(|&l| l > 0)
        .map_or(0, |p| p + 1);
    // The lengths, runs of zeros as symbols 17 (3..=10) and 18 (11..=138).
    let mut lens = [0u8; 316];
    lens[..hlit].copy_from_slice(&lit_len[..hlit]);
    lens[hlit..hlit + hdist].copy_from_slice(&dist_len[..hdist]);
    let lens = &lens[..hlit + hdist];
    let mut cl_syms = [(0u8, 0u8); 316];
    let (mut ns, mut i) = (0, 0);
    while i < lens.len() {
        let run = if lens[i] == 0 {
            lens[i..].iter().take(138).take_while(|&&l| l == 0).count()
        } else {
            0
        };
        let (sym, used) = match run {
            11.. => ((18, (run - 11) as u8), run),
            3.. => ((17, (run - 3) as u8), run),
            _ => ((lens[i], 0), 1),
        };
        cl_syms[ns] = sym;
        ns += 1;
        i += used;
    }
    let cl_syms = &cl_syms[..ns];
    let mut cl_freq = [0u32; 19];
    for &(s, _) in cl_syms {
        cl_freq[s as usize] += 1;
    }
    // Two symbols at least: the lengths hold 256's and a distance code's, but both may be
    // the same length.
    if cl_freq.iter().filter(|&&f| f > 0).count() < 2 {
        cl_freq[usize::from(cl_freq[0] > 0)] += 1;
    }
    let mut cl_len = [0u8; 19];
    code_lengths(&cl_freq, 7, &mut cl_len);
    let mut cl_code = [0u16; 19];
    codes(&cl_len, &mut cl_code);
    let hclen = 19
        - CL_ORDER
            .iter()
            .rev()
            .take_while(|&&s| cl_len[s] == 0)
            .count();
    let hclen = hclen.max(4);
    // Each literal/length symbol's code and length in one word: code | length << 16.
    let mut lit_code = [0u16; 286];
    codes(&lit_len, &mut lit_code);
    let mut dist_code = [0u16; 30];
    codes(&dist_len, &mut dist_code);
    let mut lit = [0u32; 286];
    for s in 0..286 {
        lit[s] = lit_code[s] as u32 | (lit_len[s] as u32) << 16;
    }
    let dist = dist_code[DIST - 1] as u32 | (dist_len[DIST - 1] as u32) << 16;

    bits.put(u32::from(last) | (2 << 1), 3);
    bits.put((hlit - 257) as u32, 5);
    bits.put((hdist - 1) as u32, 5);
    bits.put((hclen - 4) as u32, 4);
    for &s in &CL_ORDER[..hclen] {
        bits.put(cl_len[s] as u32, 3);
    }
    for &(s, extra) in cl_syms {
        bits.put(cl_code[s as usize] as u32, cl_len[s as usize] as u32);
        match s {
            17 => bits.put(extra as u32, 3),
            18 => bits.put(extra as u32, 7),
            _ => {}
        }
    }
    let put = |bits: &mut Bits, c: u32| bits.put(c & 0xffff, c >> 16);
    let mut p = 0;
    for t in tokens {
        let literals = &data[p..p + t.literals as usize];
        // Two literals at once: two codes of 15 bits at most fit one put.
        let mut pairs = literals.chunks_exact(2);
        for pair in &mut pairs {
            let (a, b) = (lit[pair[0] as usize], lit[pair[1] as usize]);
            bits.put(
                (a & 0xffff) | (b & 0xffff) << (a >> 16),
                (a >> 16) + (b >> 16),
            );
        }
        for &b in pairs.remainder() {
            put(bits, lit[b as usize]);
        }
        p += t.literals as usize;
        if t.len > 0 {
            let (sym, nb, extra) = len_symbol(t.len - 3);
            put(bits, lit[sym as usize]);
            bits.put(extra, nb);
            put(bits, dist);
            p += t.len as usize;
        }
    }
    debug_assert_eq!(p, data.len());
    put(bits, lit[256]);
}

/// Huffman code lengths of at most `limit` bits for the symbols of `freq` (those counted
/// once at least): a complete code when two symbols or more are counted, length 1 for a
/// single one. Where the optimal code is longer than `limit`, the counts are halved (a
/// count stays 1 at least) and the code built again.
fn code_lengths(freq: &[u32], limit: u8, lens: &mut [u8]) {
    let n = freq.len();
    debug_assert!(n <= 286 && lens.len() == n);
    lens.fill(0);
    let mut f = [0u32; 286];
    f[..n].copy_from_slice(freq);
    loop {
        // Leaves by (count, symbol): the order, and so the code, depends on the counts only.
        let mut leaves = [(0u32, 0u16); 286];
        let mut m = 0;
        for (s, &c) in f[..n].iter().enumerate() {
            if c > 0 {
                leaves[m] = (c, s as u16);
                m += 1;
            }
        }
        let leaves = &mut leaves[..m];
        match m {
            0 => return,
            1 => {
                lens[leaves[0].1 as usize] = 1;
                return;
            }
            _ => {}
        }
        leaves.sort_unstable();
        // Two queues: the leaves in order, and the internal nodes, made in increasing weight.
        let mut weight = [0u32; 2 * 286];
        let mut parent = [0u16; 2 * 286];
        for (w, l) in weight.iter_mut().zip(leaves.iter()) {
            *w = l.0;
        }
        let (mut leaf, mut node) = (0, m);
        for next in m..2 * m - 1 {
            let mut take = || {
                if leaf < m && (node >= next || weight[leaf] <= weight[node]) {
                    leaf += 1;
                    leaf - 1
                } else {
                    node += 1;
                    node - 1
                }
            };
            let (a, b) = (take(), take());
            weight[next] = weight[a] + weight[b];
            parent[a] = next as u16;
            parent[b] = next as u16;
        }
        // Depths from the root (node 2m - 2) down: a parent is made after its children.
        let mut depth = [0u8; 2 * 286];
        let mut deepest = 0;
        for i in (0..2 * m - 2).rev() {
            depth[i] = depth[parent[i] as usize] + 1;
            deepest = deepest.max(depth[i]);
        }
        if deepest <= limit {
            for (i, l) in leaves.iter().enumerate() {
                lens[l.1 as usize] = depth[i];
            }
            return;
        }
        for c in f[..n].iter_mut().filter(|c| **c > 0) {
            *c = (*c >> 1).max(1);
        }
    }
}

/// The canonical code of each symbol of `lens` (RFC 1951 §3.2.2), bit-reversed: deflate packs
/// Huffman codes from their most significant bit into a stream written from the least.
fn codes(lens: &[u8], codes: &mut [u16]) {
    let mut count = [0u16; 16];
    for &l in lens {
        count[l as usize] += 1;
    }
    count[0] = 0;
    let mut next = [0u16; 16];
    let mut code = 0u16;
    for b in 1..16 {
        code = (code + count[b - 1]) << 1;
        next[b] = code;
    }
    for (c, &l) in codes.iter_mut().zip(lens) {
        *c = 0;
        if l > 0 {
            *c = next[l as usize].reverse_bits() >> (16 - l);
            next[l as usize] += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::xorshift;
    use super::*;

    fn inflate(z: &[u8], n: usize) -> Vec<u8> {
        let mut out = vec![0u8; n];
        let (got, code) = zlib_rs::decompress_slice(&mut out, z, zlib_rs::InflateConfig::default());
        assert_eq!(code, zlib_rs::ReturnCode::Ok, "zlib-rs inflates it");
        let got = got.to_vec();
        let miniz = miniz_oxide::inflate::decompress_to_vec_zlib(z).expect("miniz inflates it");
        assert_eq!(got, miniz, "zlib-rs and miniz agree");
        got
    }

    #[test]
    fn streams_inflate_to_their_input() {
        let mut next = xorshift(0x2545_f491_4f6c_dd1d);
        let mut noise = || next() as u8;
        let noisy: Vec<u8> = (0..300_000).map(|_| noise()).collect();
        // Runs (longer than a match), two-byte patterns, noise between, a skewed alphabet
        // (long codes, limited to 15 bits), across block boundaries.
        let mut mixed = Vec::new();
        for i in 0..400_000u32 {
            mixed.push(match (i / 1000) % 5 {
                0 => 128,
                1 => [7, 200][i as usize % 2],
                2 => noisy[i as usize % noisy.len()],
                3 => (i.trailing_zeros() as u8).wrapping_mul(3),
                _ => noisy[i as usize % 977] & 3,
            });
        }
        // Counts doubling per symbol: the optimal code is deeper than 15 bits.
        let mut fib = Vec::new();
        for s in 0..24u8 {
            fib.extend(std::iter::repeat_n(s, 1 << (s / 2)));
            fib.push(255 - s);
        }
        let mut d = Deflater::default();
        let mut z = vec![0xee; 7];
        for data in [
            vec![],
            vec![9],
            vec![1, 2],
            vec![0; 5],
            vec![0; 1 << 20],
            noisy.clone(),
            mixed,
            fib,
            noisy[..BLOCK_IN + 3].to_vec(),
        ] {
            // One buffer for all, shorter inputs after longer ones: it is not cleared.
            let len = d.zlib(&data, &mut z);
            assert!(len <= bound(data.len()));
            assert_eq!(
                inflate(&z[..len], data.len() + 1),
                data,
                "{} bytes",
                data.len()
            );
        }
        let len = d.zlib(&vec![128; 1 << 20], &mut z);
        assert!(len < 5000, "a run codes as matches: {len} bytes");
        let len = d.zlib(&noisy, &mut z);
        assert!(len < noisy.len() + 2000, "noise stays near its size: {len}");
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        /// Any mix of runs, two-byte patterns and noise, of any length (across the 16-byte
        /// scan, the 13-literal skip and block ends), inflates back to itself.
        #[test]
        fn any_segments_inflate_to_their_input(
            segs in proptest::collection::vec((0u8..4, proptest::prelude::any::<[u8; 2]>(), 0usize..3000), 0..80),
            seed in proptest::prelude::any::<u64>(),
        ) {
            let mut next = xorshift(seed | 1);
            let mut data = Vec::new();
            for (kind, pair, len) in segs {
                for i in 0..len {
                    let x = next();
                    data.push(match kind {
                        0 => pair[0],
                        1 => pair[i % 2],
                        2 => x as u8,
                        _ => if x.is_multiple_of(5) { x as u8 } else { pair[0] },
                    });
                }
            }
            let mut d = Deflater::default();
            let mut z = Vec::new();
            let len = d.zlib(&data, &mut z);
            proptest::prop_assert!(len <= bound(data.len()));
            proptest::prop_assert_eq!(inflate(&z[..len], data.len() + 1), data);
        }
    }

    #[test]
    fn code_lengths_are_complete_and_limited() {
        let mut freq = [0u32; 286];
        for (s, f) in freq.iter_mut().enumerate().take(40) {
            *f = 1 << (s / 2).min(30);
        }
        for limit in [7u8, 15] {
            let mut lens = [0u8; 286];
            code_lengths(&freq, limit, &mut lens);
            assert!(lens.iter().all(|&l| l <= limit));
            let kraft: f64 = lens
                .iter()
                .filter(|&&l| l > 0)
                .map(|&l| 0.5f64.powi(l as i32))
                .sum();
            assert_eq!(kraft, 1.0, "complete at limit {limit}");
        }
    }
}
