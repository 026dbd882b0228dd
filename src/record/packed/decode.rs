//! Unpacking a packed block back into its messages: every field bounded by
//! what is left of the block, every column's predictor checked against the
//! columns before it, so a damaged block is an error and never a panic.

use super::{
    DIFFERENCE, Kind, MAGIC, MAX_ORDER, MAX_TEXT_PER_PLANE_BYTE, Predictor, SAME, SUM, UnpackError,
    Unpacked, fail, predicted, unzigzag, write_number,
};

/// Reads a block's fields, each bounded by what is left of the block.
struct Cursor<'a> {
    data: &'a [u8],
    at: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], UnpackError> {
        let left = self.data.len() - self.at;
        if n > left {
            return fail(format!(
                "{what} needs {n} bytes at byte {}, the block has {left} left",
                self.at
            ));
        }
        self.at += n;
        Ok(&self.data[self.at - n..self.at])
    }

    fn u32(&mut self, what: &str) -> Result<u32, UnpackError> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
}

/// A column's kind and predictor as stored, checked against the columns
/// before it.
fn read_column(
    cur: &mut Cursor,
    c: usize,
    kinds: &[Kind],
) -> Result<(Kind, Predictor), UnpackError> {
    let head = cur.take(10, "a column's kind and predictor")?;
    let Some(kind) = Kind::from_code(head[0]) else {
        return fail(format!("column {c} has unknown kind {}", head[0]));
    };
    if (c < 3) != (kind == Kind::Header) {
        return fail(format!("column {c} has kind {kind:?} in the wrong place"));
    }
    let a = u32::from_le_bytes([head[2], head[3], head[4], head[5]]) as usize;
    let b = u32::from_le_bytes([head[6], head[7], head[8], head[9]]) as usize;
    let float_before = |x: usize| x < c && kinds.get(x) == Some(&Kind::Float);
    let predictor = match head[1] {
        k if k <= MAX_ORDER && (kind == Kind::Float || k <= 2) => Predictor::Poly(k),
        SAME if kind == Kind::Float && float_before(a) => Predictor::Same(a),
        SUM if kind == Kind::Float && float_before(a) && float_before(b) => Predictor::Sum(a, b),
        DIFFERENCE if kind == Kind::Float && float_before(a) && float_before(b) => {
            Predictor::Difference(a, b)
        }
        code => {
            return fail(format!(
                "column {c} has an invalid predictor ({code}, {a}, {b})"
            ));
        }
    };
    Ok((kind, predictor))
}

/// Unpack a block into its messages. A damaged block is an error, never a
/// panic, and it cannot expand beyond a fixed multiple of its own size.
pub fn unpack(data: &[u8]) -> Result<Vec<Unpacked>, UnpackError> {
    let mut cur = Cursor { data, at: 0 };
    if cur.take(4, "the magic")? != MAGIC {
        return fail("it does not start with EVP1");
    }
    let rows = cur.u32("the message count")? as usize;
    let numbers = cur.u32("the number count")? as usize;
    // every number needs a piece length (4 bytes) and a column (10 + 8·rows)
    if numbers > data.len() / 14 || rows == 0 {
        return fail(format!(
            "{rows} messages of {numbers} numbers do not fit {} bytes",
            data.len()
        ));
    }
    let lengths: Vec<usize> = (0..=numbers)
        .map(|_| cur.u32("a text piece's length").map(|n| n as usize))
        .collect::<Result<_, _>>()?;
    let mut pieces = Vec::with_capacity(lengths.len());
    for &n in &lengths {
        pieces.push(cur.take(n, "a text piece")?);
    }
    let columns = numbers + 3;
    let mut kinds = Vec::with_capacity(columns);
    let mut predictors = Vec::with_capacity(columns);
    for c in 0..columns {
        let (kind, p) = read_column(&mut cur, c, &kinds)?;
        kinds.push(kind);
        predictors.push(p);
    }
    let planes_len = data.len() - cur.at;
    if rows.checked_mul(8 * columns) != Some(planes_len) {
        return fail(format!(
            "{planes_len} bytes of planes for {rows} messages of {columns} columns (8 bytes each)"
        ));
    }
    let text_len: usize = lengths.iter().sum();
    if text_len > MAX_TEXT_PER_PLANE_BYTE * 8 * columns {
        return fail(format!(
            "{text_len} bytes of text around {numbers} numbers is more than a block holds"
        ));
    }
    let planes = cur.take(planes_len, "the planes")?;
    let mut words: Vec<Vec<u64>> = Vec::with_capacity(columns);
    for c in 0..columns {
        let mut col = Vec::with_capacity(rows);
        for i in 0..rows {
            let mut z = [0u8; 8];
            for (b, byte) in z.iter_mut().enumerate() {
                *byte = planes[(b * columns + c) * rows + i];
            }
            let p = predicted(&words, &col, kinds[c], i, predictors[c]);
            col.push(p.wrapping_add(unzigzag(u64::from_le_bytes(z))));
        }
        words.push(col);
    }
    messages(&pieces, &kinds, &words)
}

fn messages(
    pieces: &[&[u8]],
    kinds: &[Kind],
    words: &[Vec<u64>],
) -> Result<Vec<Unpacked>, UnpackError> {
    let text_len: usize = pieces.iter().map(|p| p.len()).sum();
    let headers = words[0].iter().zip(&words[1]).zip(&words[2]);
    let mut out = Vec::with_capacity(words[0].len());
    for (i, ((&sequence, &log_time), &publish_time)) in headers.enumerate() {
        let Ok(sequence) = u32::try_from(sequence) else {
            return fail(format!("message {i}'s sequence {sequence} is beyond u32"));
        };
        let mut data = Vec::with_capacity(text_len + 24 * (kinds.len() - 3));
        data.extend_from_slice(pieces[0]);
        for c in 3..kinds.len() {
            write_number(kinds[c], words[c][i], &mut data)
                .map_err(|e| UnpackError(format!("message {i}, number {}: {}", c - 3, e.0)))?;
            data.extend_from_slice(pieces[c - 2]);
        }
        out.push(Unpacked {
            sequence,
            log_time,
            publish_time,
            data,
        });
    }
    Ok(out)
}
