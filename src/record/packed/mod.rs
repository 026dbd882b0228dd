//! The packed message encoding (`elevib-packed`): a lossless columnar form
//! of a block of same-shaped JSON messages, for archives.
//!
//! A per-step channel is thousands of messages that differ only in their
//! numbers. A block stores the text around the numbers once, and each
//! number position as a column: every value is predicted from values
//! already decoded (its own column's last few steps by polynomial
//! extrapolation, or the sum, difference or copy of an earlier column of
//! the same message), and only the difference from the prediction is kept,
//! as eight byte planes that the chunk's zstd then compresses. Smooth
//! histories leave few significant bits, so the planes of the high bytes
//! are mostly zeros. The exact layout is in `schemas/README.md`.
//!
//! Lossless means the messages unpack to the very bytes they were packed
//! from: every number is checked at packing to print back to its own text,
//! and a block whose messages do not share one shape is not packed at all
//! ([`pack`] returns `None` and the writer keeps those messages as JSON).
//! [`template`] makes the same blocks from a writer's numbers, without
//! printing them.
//!
//! This module holds the format's parts and the encoder; [`decode`] the
//! decoder.

/// The channel message encoding of packed blocks.
pub const PACKED_ENCODING: &str = "elevib-packed";
/// At most this many messages go into one block (bounds the writer's and
/// the reader's memory on long runs).
pub(crate) const BLOCK_MESSAGES: usize = 8192;
const MAGIC: &[u8; 4] = b"EVP1";
/// Pair searches (a column as the sum or difference of two earlier ones)
/// only in messages of at most this many numbers: the search is quadratic.
const PAIR_SEARCH_LIMIT: usize = 128;
/// Highest polynomial order tried for float columns (integers: 2).
const MAX_ORDER: u8 = 8;
/// A block's text around the numbers may be at most this many times its
/// planes' bytes per message: bounds what a damaged block can expand to.
const MAX_TEXT_PER_PLANE_BYTE: usize = 64;

/// One message of a block, as it goes in.
#[derive(Debug, Clone, Copy)]
pub struct Message<'a> {
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: &'a [u8],
}

impl<'a> From<&'a Unpacked> for Message<'a> {
    fn from(m: &'a Unpacked) -> Self {
        Message {
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
            data: &m.data,
        }
    }
}

impl<'a> From<&'a crate::record::recording::MessageRecord> for Message<'a> {
    fn from(m: &'a crate::record::recording::MessageRecord) -> Self {
        Message {
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
            data: &m.data,
        }
    }
}

/// One message of a block, as it comes out.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Unpacked {
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: Vec<u8>,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("packed block does not decode: {0}")]
pub struct UnpackError(String);

fn fail<T>(why: impl Into<String>) -> Result<T, UnpackError> {
    Err(UnpackError(why.into()))
}

/// How a column's 64-bit words map to values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
enum Kind {
    /// A JSON number with a fraction or exponent: an f64, stored as its
    /// order-preserving key (`float_key`).
    Float = 0,
    /// A JSON integer that fits an i64.
    Int = 1,
    /// A JSON integer above i64::MAX.
    Uint = 2,
    /// Sequence, log time or publish time of the MCAP message header.
    Header = 3,
}

impl Kind {
    fn from_code(code: u8) -> Option<Kind> {
        [Kind::Float, Kind::Int, Kind::Uint, Kind::Header]
            .into_iter()
            .find(|k| *k as u8 == code)
    }
}

/// How a column's values are predicted from what is already decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Predictor {
    /// Extrapolation through the last `k` values of the column (0: none).
    Poly(u8),
    /// The value of an earlier column in the same message.
    Same(usize),
    /// The sum of two earlier columns, in f64.
    Sum(usize, usize),
    /// The difference of two earlier columns, in f64.
    Difference(usize, usize),
}

const SAME: u8 = 16;
const SUM: u8 = 17;
const DIFFERENCE: u8 = 18;

impl Predictor {
    fn code(self) -> (u8, u32, u32) {
        match self {
            Predictor::Poly(k) => (k, 0, 0),
            Predictor::Same(a) => (SAME, a as u32, 0),
            Predictor::Sum(a, b) => (SUM, a as u32, b as u32),
            Predictor::Difference(a, b) => (DIFFERENCE, a as u32, b as u32),
        }
    }
}

/// The f64's bits as an integer that orders like the value (sign-magnitude
/// to two's complement); it is its own inverse.
fn float_key(bits: u64) -> u64 {
    bits ^ ((((bits as i64) >> 63) as u64) >> 1)
}

/// A prediction's key; a non-finite prediction is 0.
fn finite_key(p: f64) -> u64 {
    float_key(if p.is_finite() { p } else { 0.0 }.to_bits())
}

fn zigzag(r: u64) -> u64 {
    (r << 1) ^ (((r as i64) >> 63) as u64)
}

fn unzigzag(z: u64) -> u64 {
    (z >> 1) ^ (z & 1).wrapping_neg()
}

/// The signed binomial weights of order-`m` extrapolation:
/// x[i] ≈ Σ_j w_j x[i−j], w_j = (−1)^(j+1) C(m, j).
const fn poly_weights(m: usize) -> [i64; MAX_ORDER as usize] {
    let mut w = [0i64; MAX_ORDER as usize];
    let mut c = 1i64;
    let mut j = 1;
    while j <= m {
        c = c * (m + 1 - j) as i64 / j as i64;
        w[j - 1] = if j % 2 == 1 { c } else { -c };
        j += 1;
    }
    w
}

const WEIGHTS: [[i64; MAX_ORDER as usize]; MAX_ORDER as usize + 1] = {
    let mut t = [[0i64; MAX_ORDER as usize]; MAX_ORDER as usize + 1];
    let mut m = 0;
    while m <= MAX_ORDER as usize {
        t[m] = poly_weights(m);
        m += 1;
    }
    t
};

/// The predicted word of row `i` of a column from its earlier rows. Float
/// predictions are plain f64 multiplies and adds in a fixed order (the same
/// on every IEEE machine); a non-finite one is replaced by 0.
fn poly_predict(kind: Kind, words: &[u64], i: usize, k: u8) -> u64 {
    let m = (k as usize).min(i);
    let w = &WEIGHTS[m];
    if kind == Kind::Float {
        let mut p = 0.0f64;
        for j in 1..=m {
            p += w[j - 1] as f64 * f64::from_bits(float_key(words[i - j]));
        }
        finite_key(p)
    } else {
        (1..=m).fold(0u64, |p, j| {
            p.wrapping_add((w[j - 1] as u64).wrapping_mul(words[i - j]))
        })
    }
}

fn pair_predict(op: u8, a: u64, b: u64) -> u64 {
    let (x, y) = (f64::from_bits(float_key(a)), f64::from_bits(float_key(b)));
    let p = if op == SUM { x + y } else { x - y };
    finite_key(p)
}

/// Byte ranges of the numbers in compact JSON text (outside strings).
fn number_spans(text: &[u8]) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut i = 0;
    let mut in_string = false;
    while i < text.len() {
        let c = text[i];
        if in_string {
            match c {
                b'\\' => i += 1,
                b'"' => in_string = false,
                _ => {}
            }
            i += 1;
        } else if c == b'"' {
            in_string = true;
            i += 1;
        } else if c == b'-' || c.is_ascii_digit() {
            let start = i;
            while i < text.len() && is_number_byte(text[i]) {
                i += 1;
            }
            spans.push((start, i));
        } else {
            i += 1;
        }
    }
    spans
}

/// A number's kind and word, if the number prints back to exactly `text`.
fn parse_number(text: &[u8], scratch: &mut Vec<u8>) -> Option<(Kind, u64)> {
    let s = std::str::from_utf8(text).ok()?;
    let (kind, word) = if text.iter().any(|c| matches!(c, b'.' | b'e' | b'E')) {
        let x: f64 = s.parse().ok()?;
        (Kind::Float, float_key(x.to_bits()))
    } else if let Ok(v) = s.parse::<i64>() {
        (Kind::Int, v as u64)
    } else {
        (Kind::Uint, s.parse::<u64>().ok()?)
    };
    scratch.clear();
    write_number(kind, word, scratch).ok()?;
    (scratch.as_slice() == text).then_some((kind, word))
}

fn write_number(kind: Kind, word: u64, out: &mut Vec<u8>) -> Result<(), UnpackError> {
    let written = match kind {
        Kind::Float => {
            let x = f64::from_bits(float_key(word));
            if !x.is_finite() {
                return fail("a number decodes to NaN or infinity");
            }
            serde_json::to_writer(&mut *out, &x)
        }
        Kind::Int => serde_json::to_writer(&mut *out, &(word as i64)),
        Kind::Uint | Kind::Header => serde_json::to_writer(&mut *out, &word),
    };
    written.map_err(|e| UnpackError(e.to_string()))
}

/// The columns of a block: header fields, then the numbers in text order.
struct Columns<'a> {
    pieces: Vec<&'a [u8]>,
    kinds: Vec<Kind>,
    words: Vec<Vec<u64>>,
}

fn columns<'a>(messages: &[Message<'a>]) -> Option<Columns<'a>> {
    let first = messages.first()?;
    let spans = number_spans(first.data);
    let pieces = text_pieces(first.data, &spans);
    let rows = messages.len();
    let mut kinds = vec![Kind::Header; 3];
    let mut words: Vec<Vec<u64>> = (0..3 + spans.len())
        .map(|_| Vec::with_capacity(rows))
        .collect();
    let mut scratch = Vec::new();
    let mut spans = Vec::with_capacity(spans.len());
    for m in messages {
        if !match_pieces(m.data, &pieces, &mut spans) {
            return None;
        }
        words[0].push(m.sequence as u64);
        words[1].push(m.log_time);
        words[2].push(m.publish_time);
        for (c, &(a, b)) in spans.iter().enumerate() {
            let (kind, word) = parse_number(&m.data[a..b], &mut scratch)?;
            if kinds.len() == 3 + c {
                kinds.push(kind);
            } else if kinds[3 + c] != kind {
                return None;
            }
            words[3 + c].push(word);
        }
    }
    Some(Columns {
        pieces,
        kinds,
        words,
    })
}

fn is_number_byte(c: u8) -> bool {
    matches!(c, b'0'..=b'9' | b'-' | b'+' | b'.' | b'e' | b'E')
}

/// Whether `text` is the pieces with a number between each two, and where
/// those numbers are: one pass of comparisons, no tokenizing (equal text
/// before a number puts it outside any string, as in the first message).
fn match_pieces(text: &[u8], pieces: &[&[u8]], spans: &mut Vec<(usize, usize)>) -> bool {
    spans.clear();
    let mut at = 0;
    for (k, piece) in pieces.iter().enumerate() {
        if !text[at..].starts_with(piece) {
            return false;
        }
        at += piece.len();
        if k + 1 == pieces.len() {
            return at == text.len();
        }
        if !matches!(text.get(at), Some(b'-' | b'0'..=b'9')) {
            return false;
        }
        let start = at;
        while at < text.len() && is_number_byte(text[at]) {
            at += 1;
        }
        spans.push((start, at));
    }
    false
}

fn text_pieces<'a>(text: &'a [u8], spans: &[(usize, usize)]) -> Vec<&'a [u8]> {
    let mut pieces = Vec::with_capacity(spans.len() + 1);
    let mut at = 0;
    for &(a, b) in spans {
        pieces.push(&text[at..a]);
        at = b;
    }
    pieces.push(&text[at..]);
    pieces
}

/// Rows a polynomial order is judged on: every fourth (a quarter of the
/// work, and the same choice on smooth and noisy columns alike).
const COST_STRIDE: usize = 4;

/// Bytes the planes need for a residual word.
fn residual_bytes(word: u64, prediction: u64) -> u64 {
    let z = zigzag(word.wrapping_sub(prediction));
    (64 - z.leading_zeros() as u64).div_ceil(8)
}

/// The column's words as the f64 values they key.
fn float_values(words: &[u64]) -> Vec<f64> {
    words
        .iter()
        .map(|&w| f64::from_bits(float_key(w)))
        .collect()
}

/// [`poly_predict`] of a float column from its values: the same products
/// and sums in the same order, without decoding each earlier word again.
fn float_predict(values: &[f64], i: usize, k: u8) -> u64 {
    let m = (k as usize).min(i);
    let mut p = 0.0f64;
    let w = &FLOAT_WEIGHTS[m];
    for j in 1..=m {
        p += w[j - 1] * values[i - j];
    }
    finite_key(p)
}

/// The zigzagged residuals of a float column under `Poly(k)`: the rows
/// past the first `k` from a window of the last `k` values (no bounds
/// checks in the sum), the sums in [`float_predict`]'s order.
fn float_residuals(words: &[u64], k: u8, residuals: &mut [u64]) {
    let values = float_values(words);
    let k = k as usize;
    let head = k.min(words.len());
    for (i, r) in residuals[..head].iter_mut().enumerate() {
        *r = zigzag(words[i].wrapping_sub(float_predict(&values, i, k as u8)));
    }
    if head == words.len() {
        return;
    }
    let w = &FLOAT_WEIGHTS[k][..k];
    // row i's window is values[i − k..i]: the k-th window from row k on
    let windows = values.windows(k.max(1)).map(|x| &x[..k]);
    for ((window, &word), r) in windows.zip(&words[k..]).zip(&mut residuals[k..]) {
        let p = w
            .iter()
            .zip(window.iter().rev())
            .fold(0.0f64, |p, (a, x)| p + a * x);
        let prediction = finite_key(p);
        *r = zigzag(word.wrapping_sub(prediction));
    }
}

/// [`WEIGHTS`] as the f64 the float predictions multiply by (exact: they
/// are small integers).
const FLOAT_WEIGHTS: [[f64; MAX_ORDER as usize]; MAX_ORDER as usize + 1] = {
    let mut t = [[0.0f64; MAX_ORDER as usize]; MAX_ORDER as usize + 1];
    let mut m = 0;
    while m <= MAX_ORDER as usize {
        let mut j = 0;
        while j < MAX_ORDER as usize {
            t[m][j] = WEIGHTS[m][j] as f64;
            j += 1;
        }
        m += 1;
    }
    t
};

/// Bytes needed by the residuals of each polynomial order 0..=`top` (the
/// planes' nonzero bytes) on every `COST_STRIDE`-th row: the measure the
/// predictor is chosen by.
fn poly_costs(kind: Kind, words: &[u64], top: u8) -> Vec<u64> {
    if kind == Kind::Float && top == MAX_ORDER {
        return float_costs(words).to_vec();
    }
    let mut cost = vec![0u64; top as usize + 1];
    for i in (0..words.len()).step_by(COST_STRIDE) {
        for (k, total) in cost.iter_mut().enumerate() {
            *total += residual_bytes(words[i], poly_predict(kind, words, i, k as u8));
        }
    }
    cost
}

/// [`poly_costs`] of a float column at every order: each row's last
/// [`MAX_ORDER`] values read once for all nine predictions, the sums in
/// [`float_predict`]'s order (so the same bits).
fn float_costs(words: &[u64]) -> [u64; MAX_ORDER as usize + 1] {
    const ORDERS: usize = MAX_ORDER as usize + 1;
    let values = float_values(words);
    let mut cost = [0u64; ORDERS];
    for i in (0..words.len()).step_by(COST_STRIDE) {
        if i < MAX_ORDER as usize {
            for (k, total) in cost.iter_mut().enumerate() {
                *total += residual_bytes(words[i], float_predict(&values, i, k as u8));
            }
            continue;
        }
        let last: [f64; MAX_ORDER as usize] = std::array::from_fn(|j| values[i - 1 - j]);
        for (k, total) in cost.iter_mut().enumerate() {
            let w = &FLOAT_WEIGHTS[k];
            let mut p = 0.0f64;
            for j in 0..k {
                p += w[j] * last[j];
            }
            let prediction = finite_key(p);
            *total += residual_bytes(words[i], prediction);
        }
    }
    cost
}

/// The best predictor of column `c`: an exact copy (the first earlier float
/// column with the same words), sum or difference of earlier float columns
/// if there is one, else the cheapest polynomial.
fn choose(cols: &Columns, c: usize) -> Predictor {
    let words = &cols.words[c];
    let kind = cols.kinds[c];
    if kind == Kind::Float {
        if let Some(a) = (3..c).find(|&a| cols.kinds[a] == Kind::Float && cols.words[a] == *words) {
            return Predictor::Same(a);
        }
        if cols.words.len() <= 3 + PAIR_SEARCH_LIMIT
            && let Some(p) = exact_pair(cols, c)
        {
            return p;
        }
    }
    let top = if kind == Kind::Float { MAX_ORDER } else { 2 };
    let mut best = (u64::MAX, Predictor::Poly(0));
    for (k, cost) in poly_costs(kind, words, top).into_iter().enumerate() {
        if cost < best.0 {
            best = (cost, Predictor::Poly(k as u8));
        }
    }
    best.1
}

fn exact_pair(cols: &Columns, c: usize) -> Option<Predictor> {
    let target = &cols.words[c];
    let floats: Vec<usize> = (3..c).filter(|&a| cols.kinds[a] == Kind::Float).collect();
    for (i, &a) in floats.iter().enumerate() {
        for &b in &floats[i + 1..] {
            for (op, x, y) in [(SUM, a, b), (DIFFERENCE, a, b), (DIFFERENCE, b, a)] {
                let (wx, wy) = (&cols.words[x], &cols.words[y]);
                if (0..target.len()).all(|r| pair_predict(op, wx[r], wy[r]) == target[r]) {
                    return Some(if op == SUM {
                        Predictor::Sum(x, y)
                    } else {
                        Predictor::Difference(x, y)
                    });
                }
            }
        }
    }
    None
}

/// The prediction of row `i` of a column from its own earlier rows (`own`)
/// and the columns before it (`earlier`).
fn predicted(earlier: &[Vec<u64>], own: &[u64], kind: Kind, i: usize, p: Predictor) -> u64 {
    match p {
        Predictor::Poly(k) => poly_predict(kind, own, i, k),
        Predictor::Same(a) => earlier[a][i],
        Predictor::Sum(a, b) => pair_predict(SUM, earlier[a][i], earlier[b][i]),
        Predictor::Difference(a, b) => pair_predict(DIFFERENCE, earlier[a][i], earlier[b][i]),
    }
}

/// Pack a block of messages of one channel, or `None` if they do not share
/// one shape (or a number would not print back to its own text).
pub fn pack(messages: &[Message]) -> Option<Vec<u8>> {
    if messages.is_empty() || messages.len() > u32::MAX as usize {
        return None;
    }
    Some(encode(&columns(messages)?))
}

/// A block of the given columns (header fields first).
fn encode(cols: &Columns) -> Vec<u8> {
    let rows = cols.words[0].len();
    let mut out = Vec::with_capacity(cols.words.len() * 8 * rows + 1024);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&(rows as u32).to_le_bytes());
    out.extend_from_slice(&((cols.pieces.len() - 1) as u32).to_le_bytes());
    for p in &cols.pieces {
        out.extend_from_slice(&(p.len() as u32).to_le_bytes());
    }
    for p in &cols.pieces {
        out.extend_from_slice(p);
    }
    let mut predictors = Vec::with_capacity(cols.words.len());
    for c in 0..cols.words.len() {
        let p = choose(cols, c);
        let (code, a, b) = p.code();
        out.push(cols.kinds[c] as u8);
        out.push(code);
        out.extend_from_slice(&a.to_le_bytes());
        out.extend_from_slice(&b.to_le_bytes());
        predictors.push(p);
    }
    // plane-major: byte b of every column's residuals, then byte b + 1, so
    // the mostly-zero high bytes of all columns lie together
    let columns = cols.words.len();
    let start = out.len();
    out.resize(start + 8 * columns * rows, 0);
    let planes = &mut out[start..];
    let mut residuals = vec![0u64; rows];
    for (c, &p) in predictors.iter().enumerate() {
        let (earlier, own) = (&cols.words[..c], &cols.words[c]);
        match (cols.kinds[c], p) {
            (Kind::Float, Predictor::Poly(k)) => float_residuals(own, k, &mut residuals),
            (kind, _) => {
                for (i, r) in residuals.iter_mut().enumerate() {
                    *r = zigzag(own[i].wrapping_sub(predicted(earlier, own, kind, i, p)));
                }
            }
        }
        for b in 0..8 {
            let plane = &mut planes[(b * columns + c) * rows..][..rows];
            for (byte, r) in plane.iter_mut().zip(&residuals) {
                *byte = (r >> (8 * b)) as u8;
            }
        }
    }
    out
}

pub mod decode;
pub mod template;

#[cfg(test)]
mod tests;
