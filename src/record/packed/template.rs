//! Messages taken apart while they are serialized: the text around their
//! numbers, and the numbers as a block's column words, without printing
//! the numbers and parsing them back (which is what [`pack`](super::pack)
//! does with a message's JSON, and most of its cost).
//!
//! A channel's first message is checked once against its own JSON text
//! (`Template::new`): the template holds only if `pack` reads the same
//! pieces of text, kinds and words from that text. Every later message of
//! the same shape (`Template::fit`) then goes into a block as its words
//! alone, and `pack_rows` makes the block `pack` would make of those
//! messages' JSON, byte for byte: the text of a message is fixed by its
//! shape and its numbers, and every number prints back as serde_json
//! printed it (floats always with a `.` or an exponent, so their kind is
//! `Float` as `pack` would read it; a unit test holds that).

use super::{Columns, Kind, Message, Unpacked, columns, encode, float_key, write_number};
use serde::Serialize;
use std::io;
use std::sync::Arc;

/// Stands for a number in a skeleton: a byte serde_json never writes (its
/// output is UTF-8).
const CUT: u8 = 0xFF;

/// A message taken apart: its JSON text with each number replaced by
/// [`CUT`], and the numbers' kinds and words in text order.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub(crate) struct Taken {
    skeleton: Vec<u8>,
    kinds: Vec<Kind>,
    words: Vec<u64>,
}

/// serde_json's compact formatter, except that numbers are recorded instead
/// of written.
struct Apart<'a> {
    kinds: &'a mut Vec<Kind>,
    words: &'a mut Vec<u64>,
    /// A number `pack` would read differently from its type (f32, 128-bit).
    foreign: &'a mut bool,
}

impl Apart<'_> {
    fn number<W: ?Sized + io::Write>(
        &mut self,
        w: &mut W,
        kind: Kind,
        word: u64,
    ) -> io::Result<()> {
        self.kinds.push(kind);
        self.words.push(word);
        w.write_all(&[CUT])
    }

    fn integer<W: ?Sized + io::Write>(&mut self, w: &mut W, v: i64) -> io::Result<()> {
        self.number(w, Kind::Int, v as u64)
    }
}

impl serde_json::ser::Formatter for Apart<'_> {
    fn write_i8<W: ?Sized + io::Write>(&mut self, w: &mut W, v: i8) -> io::Result<()> {
        self.integer(w, v.into())
    }
    fn write_i16<W: ?Sized + io::Write>(&mut self, w: &mut W, v: i16) -> io::Result<()> {
        self.integer(w, v.into())
    }
    fn write_i32<W: ?Sized + io::Write>(&mut self, w: &mut W, v: i32) -> io::Result<()> {
        self.integer(w, v.into())
    }
    fn write_i64<W: ?Sized + io::Write>(&mut self, w: &mut W, v: i64) -> io::Result<()> {
        self.integer(w, v)
    }
    fn write_u8<W: ?Sized + io::Write>(&mut self, w: &mut W, v: u8) -> io::Result<()> {
        self.integer(w, v.into())
    }
    fn write_u16<W: ?Sized + io::Write>(&mut self, w: &mut W, v: u16) -> io::Result<()> {
        self.integer(w, v.into())
    }
    fn write_u32<W: ?Sized + io::Write>(&mut self, w: &mut W, v: u32) -> io::Result<()> {
        self.integer(w, v.into())
    }
    fn write_u64<W: ?Sized + io::Write>(&mut self, w: &mut W, v: u64) -> io::Result<()> {
        // `pack` reads an integer as i64 where it fits
        let kind = if i64::try_from(v).is_ok() {
            Kind::Int
        } else {
            Kind::Uint
        };
        self.number(w, kind, v)
    }
    fn write_i128<W: ?Sized + io::Write>(&mut self, _: &mut W, _: i128) -> io::Result<()> {
        *self.foreign = true;
        Ok(())
    }
    fn write_u128<W: ?Sized + io::Write>(&mut self, w: &mut W, _: u128) -> io::Result<()> {
        self.write_i128(w, 0)
    }
    fn write_f32<W: ?Sized + io::Write>(&mut self, w: &mut W, _: f32) -> io::Result<()> {
        self.write_i128(w, 0)
    }
    fn write_f64<W: ?Sized + io::Write>(&mut self, w: &mut W, v: f64) -> io::Result<()> {
        // serde_json calls this for finite values only (`null` otherwise)
        self.number(w, Kind::Float, float_key(v.to_bits()))
    }
}

/// Take a message apart, or `None` if it does not serialize or holds a
/// number of a type `pack` would read as another.
pub(crate) fn take_apart<T: Serialize>(message: &T, capacity: usize) -> Option<Taken> {
    let mut taken = Taken {
        skeleton: Vec::with_capacity(capacity),
        ..Taken::default()
    };
    let mut foreign = false;
    let apart = Apart {
        kinds: &mut taken.kinds,
        words: &mut taken.words,
        foreign: &mut foreign,
    };
    let mut ser = serde_json::Serializer::with_formatter(&mut taken.skeleton, apart);
    message.serialize(&mut ser).ok()?;
    (!foreign).then_some(taken)
}

/// The shape of a channel's messages, checked against a message's JSON.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Template {
    skeleton: Vec<u8>,
    kinds: Vec<Kind>,
}

impl Template {
    /// The template of a message taken apart, given the message's JSON
    /// text: `None` unless `pack` reads the same text around the numbers,
    /// the same kinds and the same words from that text.
    pub fn new(taken: Taken, json: &[u8]) -> Option<Template> {
        let message = Message {
            sequence: 0,
            log_time: 0,
            publish_time: 0,
            data: json,
        };
        let read = columns(&[message])?;
        let pieces = taken.skeleton.split(|&b| b == CUT);
        let same = read.pieces.iter().copied().eq(pieces)
            && read.kinds[3..] == taken.kinds[..]
            && read.words[3..]
                .iter()
                .map(|w| w[0])
                .eq(taken.words.iter().copied());
        same.then_some(Template {
            skeleton: taken.skeleton,
            kinds: taken.kinds,
        })
    }

    /// Bytes of the text around the numbers, and one for each number.
    pub(crate) fn text_len(&self) -> usize {
        self.skeleton.len()
    }

    /// The numbers of a message taken apart, if it has this shape (its
    /// text is then the template's pieces with its numbers printed between
    /// them).
    pub fn fit(self: &Arc<Self>, taken: Taken) -> Option<Fitted> {
        (taken.skeleton == self.skeleton && taken.kinds == self.kinds).then(|| Fitted {
            template: self.clone(),
            words: taken.words,
        })
    }

    /// The JSON text of a message of this shape from its words.
    fn render(&self, words: &[u64]) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.skeleton.len() + 24 * words.len());
        let mut numbers = self.kinds.iter().zip(words);
        for &b in &self.skeleton {
            if b != CUT {
                out.push(b);
            } else if let Some((&kind, &word)) = numbers.next() {
                // a word of a float column came from a finite f64
                let _ = write_number(kind, word, &mut out);
            }
        }
        out
    }
}

/// A message's numbers as they fit a template (made only by
/// `Template::fit`, so there is a word for each of its numbers).
#[derive(Debug, Clone)]
pub struct Fitted {
    template: Arc<Template>,
    words: Vec<u64>,
}

/// A message of a templated channel: its header and its numbers.
#[derive(Debug, Clone)]
pub struct Row {
    pub numbers: Fitted,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
}

impl Row {
    /// The message as JSON.
    pub fn unpacked(&self) -> Unpacked {
        Unpacked {
            sequence: self.sequence,
            log_time: self.log_time,
            publish_time: self.publish_time,
            data: self.numbers.template.render(&self.numbers.words),
        }
    }
}

/// The block `pack` makes of the rows' JSON messages, or `None` where it
/// makes none (no rows, or more than u32::MAX of them) and where the rows
/// are not of one template (pack their JSON instead).
pub(crate) fn pack_rows(rows: &[&Row]) -> Option<Vec<u8>> {
    let first = rows.first()?;
    let template = &first.numbers.template;
    if rows.len() > u32::MAX as usize
        || !rows
            .iter()
            .all(|r| Arc::ptr_eq(&r.numbers.template, template))
    {
        return None;
    }
    let mut kinds = vec![Kind::Header; 3];
    kinds.extend_from_slice(&template.kinds);
    let mut words: Vec<Vec<u64>> = (0..kinds.len())
        .map(|_| Vec::with_capacity(rows.len()))
        .collect();
    for r in rows {
        words[0].push(u64::from(r.sequence));
        words[1].push(r.log_time);
        words[2].push(r.publish_time);
        for (column, &w) in words[3..].iter_mut().zip(&r.numbers.words) {
            column.push(w);
        }
    }
    Some(encode(&Columns {
        pieces: template.skeleton.split(|&b| b == CUT).collect(),
        kinds,
        words,
    }))
}

#[cfg(test)]
mod tests {
    use super::super::decode::unpack;
    use super::super::{Unpacked, pack};
    use super::*;
    use serde_json::json;

    /// The messages of a block, varied the way a writer's are (awkward
    /// floats, integers of every range, strings with digits and escapes).
    fn values(n: usize) -> Vec<serde_json::Value> {
        let specials = [
            0.0,
            -0.0,
            5e-324,
            f64::MAX,
            f64::MIN,
            1e-7,
            1e16,
            123.0,
            0.1 + 0.2,
        ];
        (0..n)
            .map(|i| {
                let x = specials[i % specials.len()];
                let t = i as f64 * 1e-3;
                json!({
                    "t": t, "name": "l1 \"2\" \\ 3.5e3", "x": [x, -x, (t * 7.0).sin()],
                    "n": i as u64, "big": u64::MAX - i as u64, "neg": -(i as i64) - 3,
                    "nested": {"deep": [[t * 1e300], [t, 2.5]]}, "flag": true, "none": null,
                })
            })
            .collect()
    }

    fn rows(values: &[serde_json::Value]) -> (Vec<Row>, Vec<Unpacked>) {
        let json0 = serde_json::to_vec(&values[0]).unwrap();
        let template = Arc::new(Template::new(take_apart(&values[0], 0).unwrap(), &json0).unwrap());
        let mut rows = Vec::new();
        let mut messages = Vec::new();
        for (i, v) in values.iter().enumerate() {
            let taken = take_apart(v, template.text_len()).unwrap();
            let numbers = template.fit(taken).expect("every message fits");
            let (sequence, log_time) = (2 * i as u32 + 1, 1_000_000 * i as u64);
            rows.push(Row {
                numbers,
                sequence,
                log_time,
                publish_time: log_time + 7,
            });
            messages.push(Unpacked {
                sequence,
                log_time,
                publish_time: log_time + 7,
                data: serde_json::to_vec(v).unwrap(),
            });
        }
        (rows, messages)
    }

    #[test]
    fn rows_render_and_pack_exactly_as_their_json() {
        let (rows, messages) = rows(&values(300));
        for (r, m) in rows.iter().zip(&messages) {
            assert_eq!(r.unpacked(), *m);
        }
        let from_json = pack(&messages.iter().map(Message::from).collect::<Vec<_>>()).unwrap();
        let from_rows = pack_rows(&rows.iter().collect::<Vec<_>>()).unwrap();
        assert_eq!(from_rows, from_json);
        assert_eq!(unpack(&from_rows).unwrap(), messages);
    }

    #[test]
    fn every_float_prints_with_a_point_or_an_exponent() {
        // what makes an f64 a `Float` column, as `pack` reads its text
        let mut bits = 0x9E37_79B9_7F4A_7C15u64;
        let check = |x: f64| {
            if x.is_finite() {
                let text = serde_json::to_string(&x).unwrap();
                assert!(text.contains(['.', 'e']), "{x:e} prints as {text}");
            }
        };
        for e in -330..310 {
            check(10f64.powi(e));
            check(-(10f64.powi(e)).floor());
        }
        for _ in 0..200_000 {
            bits ^= bits << 13;
            bits ^= bits >> 7;
            bits ^= bits << 17;
            check(f64::from_bits(bits));
            check((f64::from_bits(bits) % 1e18).trunc());
        }
    }

    #[test]
    fn what_a_template_does_not_hold_goes_as_json() {
        let v = values(2);
        let json0 = serde_json::to_vec(&v[0]).unwrap();
        let template = Arc::new(Template::new(take_apart(&v[0], 0).unwrap(), &json0).unwrap());
        // an array of another length, a NaN (null), another string
        let mut longer = v[1].clone();
        longer["x"] = json!([1.0, 2.0, 3.0, 4.0]);
        let nan = json!({"t": f64::NAN});
        let mut renamed = v[1].clone();
        renamed["name"] = json!("l2");
        for other in [&longer, &renamed] {
            assert!(template.fit(take_apart(other, 0).unwrap()).is_none());
        }
        let nan_json = serde_json::to_vec(&nan).unwrap();
        assert!(Template::new(take_apart(&nan, 0).unwrap(), &nan_json).is_some());
        assert!(template.fit(take_apart(&nan, 0).unwrap()).is_none());
        // serde_json writes a NaN or infinity as null
        let finite = [0.5f64, 1.0];
        let finite_json = serde_json::to_vec(&finite).unwrap();
        let floats =
            Arc::new(Template::new(take_apart(&finite, 0).unwrap(), &finite_json).unwrap());
        for x in [f64::NAN, f64::INFINITY] {
            assert!(floats.fit(take_apart(&[x, 1.0], 0).unwrap()).is_none());
        }
        // numbers `pack` would read as another type are not taken apart
        assert!(take_apart(&[1.5f32], 0).is_none());
        assert!(take_apart(&[1u128], 0).is_none());
        // a template against another message's text does not hold
        let json1 = serde_json::to_vec(&v[1]).unwrap();
        assert!(Template::new(take_apart(&v[0], 0).unwrap(), &json1).is_none());
    }

    /// Any JSON value the writer could serialize: finite floats, integers
    /// of both signs and widths, strings and keys with digits, quotes,
    /// escapes and non-ASCII text, nested arrays and objects.
    fn any_value() -> impl proptest::strategy::Strategy<Value = serde_json::Value> {
        use proptest::prelude::*;
        let leaf = prop_oneof![
            any::<f64>()
                .prop_filter("finite", |x| x.is_finite())
                .prop_map(|x| json!(x)),
            any::<i64>().prop_map(|x| json!(x)),
            any::<u64>().prop_map(|x| json!(x)),
            "[a-z0-9.eE+\\-\"\\\\\u{0}-\u{1f}é€]{0,6}".prop_map(|s| json!(s)),
            any::<bool>().prop_map(|b| json!(b)),
            Just(serde_json::Value::Null),
        ];
        leaf.prop_recursive(3, 32, 5, |inner| {
            prop_oneof![
                proptest::collection::vec(inner.clone(), 0..5).prop_map(serde_json::Value::Array),
                proptest::collection::btree_map("[a-z0-9\"]{0,3}", inner, 0..5)
                    .prop_map(|m| serde_json::Value::Object(m.into_iter().collect())),
            ]
        })
    }

    /// The value with every number replaced by another of the same type.
    fn renumbered(v: &serde_json::Value, seed: &mut u64) -> serde_json::Value {
        use serde_json::Value;
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let r = *seed >> 11;
        match v {
            Value::Number(n) if n.is_f64() => json!(n.as_f64().unwrap() * 0.75 + r as f64 * 1e-9),
            Value::Number(n) if n.is_i64() => {
                json!(n.as_i64().unwrap().wrapping_add(r as i64 % 1000))
            }
            Value::Number(n) => json!(n.as_u64().unwrap().wrapping_sub(r % 1000)),
            Value::Array(items) => {
                Value::Array(items.iter().map(|x| renumbered(x, seed)).collect())
            }
            Value::Object(m) => Value::Object(
                m.iter()
                    .map(|(k, x)| (k.clone(), renumbered(x, seed)))
                    .collect(),
            ),
            other => other.clone(),
        }
    }

    #[test]
    fn any_message_and_its_renumbered_twins_pack_as_their_json() {
        use proptest::test_runner::{Config, TestRunner};
        let mut runner = TestRunner::new(Config {
            cases: 2000,
            failure_persistence: None,
            ..Config::default()
        });
        let twins = std::sync::atomic::AtomicUsize::new(0);
        runner
            .run(&(any_value(), any::<u64>()), |(first, mut seed)| {
                let values: Vec<_> = std::iter::once(first.clone())
                    .chain((0..5).map(|_| renumbered(&first, &mut seed)))
                    .collect();
                let json0 = serde_json::to_vec(&first).unwrap();
                let taken0 = take_apart(&first, 0).unwrap();
                let has_numbers = !taken0.words.is_empty();
                let template = Arc::new(
                    Template::new(taken0, &json0).expect("any message is its own template"),
                );
                let mut rows = Vec::new();
                let mut messages = Vec::new();
                for (i, v) in values.iter().enumerate() {
                    let taken = take_apart(v, 0).unwrap();
                    let json = serde_json::to_vec(v).unwrap();
                    let Some(numbers) = template.fit(taken) else {
                        continue;
                    };
                    let row = Row {
                        numbers,
                        sequence: i as u32,
                        log_time: i as u64,
                        publish_time: i as u64,
                    };
                    assert_eq!(row.unpacked().data, json);
                    if i > 0 && has_numbers {
                        twins.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    }
                    messages.push(row.unpacked());
                    rows.push(row);
                }
                let from_json = pack(&messages.iter().map(Message::from).collect::<Vec<_>>());
                assert_eq!(pack_rows(&rows.iter().collect::<Vec<_>>()), from_json);
                Ok(())
            })
            .unwrap();
        // most messages with numbers have twins of their shape
        let twins = twins.into_inner();
        assert!(
            twins > 2000,
            "{twins} renumbered twins fitted their template"
        );
    }

    use proptest::prelude::any;

    #[test]
    fn rows_of_two_templates_do_not_pack_together() {
        let (mut a, _) = rows(&values(4));
        let (b, _) = rows(&values(4));
        a.push(b[0].clone());
        assert!(pack_rows(&a.iter().collect::<Vec<_>>()).is_none());
        assert!(pack_rows(&[]).is_none());
    }
}
