use super::decode::unpack;
use super::*;

fn block(texts: &[String]) -> Vec<Message<'_>> {
    texts
        .iter()
        .enumerate()
        .map(|(i, t)| Message {
            sequence: 3 + 5 * i as u32,
            log_time: 1_000_000 * i as u64,
            publish_time: 1_000_000 * i as u64,
            data: t.as_bytes(),
        })
        .collect()
}

fn round_trip(texts: &[String]) -> Vec<u8> {
    let messages = block(texts);
    let packed = pack(&messages).expect("same-shaped messages pack");
    let back = unpack(&packed).expect("a packed block unpacks");
    assert_eq!(back.len(), messages.len());
    for (m, u) in messages.iter().zip(&back) {
        assert_eq!(u.data, m.data, "{}", String::from_utf8_lossy(&u.data));
        assert_eq!(
            (u.sequence, u.log_time, u.publish_time),
            (m.sequence, m.log_time, m.publish_time)
        );
    }
    packed
}

/// Messages the way the writer encodes them: serde_json of f64s and
/// integers, strings with escapes and digits, nested arrays.
fn messages(n: usize, f: impl Fn(usize) -> serde_json::Value) -> Vec<String> {
    (0..n)
        .map(|i| serde_json::to_string(&f(i)).unwrap())
        .collect()
}

#[test]
fn every_bit_of_awkward_numbers_survives() {
    let specials = [
        0.0,
        -0.0,
        f64::MIN_POSITIVE,
        5e-324,
        -5e-324,
        f64::MAX,
        f64::MIN,
        1e-7,
        123456789.0,
        0.1 + 0.2,
        -1.4000000000000001,
    ];
    let texts = messages(64, |i| {
        let x = specials[i % specials.len()];
        let t = i as f64 * 1e-3;
        serde_json::json!({
            "t": t, "name": "a\"b\\c 1.5e3 -2", "n": i as u64 * 7,
            "big": u64::MAX - i as u64, "neg": -(i as i64) - 3,
            "x": [x, -x, (t * 7.0).sin(), t * 1e300], "flag": true,
        })
    });
    round_trip(&texts);
}

#[test]
fn smooth_histories_pack_to_a_fraction_of_their_doubles() {
    let n = 4000;
    let texts = messages(n, |i| {
        let t = i as f64 * 1e-3;
        let a = (2.0 * t).sin() * (-0.3 * t).exp();
        let b = 0.01 * (13.0 * t).cos();
        serde_json::json!({"t": t, "a": a, "b": b, "sum": a + b, "diff": b - a, "copy": a})
    });
    let packed = round_trip(&texts);
    let compressed = zstd_len(&packed);
    let raw = n * 6 * 8;
    // a damped sine at 1 ms: the order-8 extrapolation leaves ≈ 2 of its 8
    // bytes, and the sum, difference and copy cost nothing
    assert!(compressed * 3 < raw, "{compressed} of {raw} bytes");
    let cols = columns(&block(&texts)).unwrap();
    assert!(matches!(choose(&cols, 3 + 3), Predictor::Sum(4, 5)));
    assert!(matches!(choose(&cols, 3 + 4), Predictor::Difference(5, 4)));
    assert!(
        matches!(choose(&cols, 3), Predictor::Poly(1..)),
        "t steps evenly"
    );
}

fn zstd_len(bytes: &[u8]) -> usize {
    zstd::bulk::compress(bytes, 3).unwrap().len()
}

#[test]
fn blocks_of_different_shapes_or_foreign_number_text_do_not_pack() {
    let a = messages(3, |i| serde_json::json!({"x": [i as f64 + 0.5]}));
    let mut b = a.clone();
    b[2] = r#"{"x":[1.5,2.5]}"#.to_string();
    assert!(pack(&block(&b)).is_none(), "an array changes length");
    let mut c = a.clone();
    c[1] = r#"{"y":[1.5]}"#.to_string();
    assert!(pack(&block(&c)).is_none(), "a key changes");
    for foreign in ["1.50", "1E3", "1.5e+3", "-0", "01"] {
        let mut d = a.clone();
        d[1] = format!(r#"{{"x":[{foreign}]}}"#);
        assert!(pack(&block(&d)).is_none(), "{foreign} would not print back");
    }
    let mut e = a.clone();
    e[1] = r#"{"x":[2]}"#.to_string();
    assert!(
        pack(&block(&e)).is_none(),
        "a float column holds an integer"
    );
    assert!(pack(&[]).is_none());
}

#[test]
fn polynomial_weights_extrapolate_polynomials_exactly() {
    // order m reproduces any polynomial of degree < m at integer steps
    for m in 1..=MAX_ORDER as usize {
        let w = poly_weights(m);
        let p = |x: f64| {
            (0..m)
                .map(|d| (x).powi(d as i32) * (d as f64 + 1.0))
                .sum::<f64>()
        };
        let predicted: f64 = (1..=m).map(|j| w[j - 1] as f64 * p(10.0 - j as f64)).sum();
        assert!((predicted - p(10.0)).abs() <= 1e-9 * p(10.0), "order {m}");
    }
    assert_eq!(&poly_weights(3)[..3], &[3, -3, 1]);
}

#[test]
fn keys_and_zigzag_are_their_own_inverses() {
    for x in [0.0f64, -0.0, 1.5, -1.5, f64::MAX, -5e-324] {
        assert_eq!(float_key(float_key(x.to_bits())), x.to_bits());
    }
    assert!((float_key((-1.0f64).to_bits()) as i64) < (float_key(1.0f64.to_bits()) as i64));
    for r in [0u64, 1, u64::MAX, 1 << 63, 12345] {
        assert_eq!(unzigzag(zigzag(r)), r);
    }
}

#[test]
fn damaged_blocks_are_errors() {
    let texts = messages(50, |i| serde_json::json!({"t": i as f64 * 0.5, "k": i}));
    let packed = pack(&block(&texts)).unwrap();
    for cut in 0..packed.len() {
        assert!(unpack(&packed[..cut]).is_err(), "cut at {cut}");
    }
    let mut rows = packed.clone();
    rows[4] = 0xFF; // 255 messages: the planes no longer match
    assert!(unpack(&rows).is_err());
}

/// The window-at-a-time residuals and costs are the row-by-row
/// prediction's, bit for bit, at every order and for columns shorter than
/// the order.
#[test]
fn fast_float_predictions_are_the_decoders() {
    let mut x = 0.3f64;
    let words: Vec<u64> = (0..40)
        .map(|i| {
            x = (x * 3.7 + i as f64 * 1e-3).sin() * 1e3;
            float_key(x.to_bits())
        })
        .collect();
    for len in [0, 1, 5, 8, 9, 40] {
        let w = &words[..len];
        for k in 0..=MAX_ORDER {
            let mut fast = vec![0; len];
            float_residuals(w, k, &mut fast);
            let slow: Vec<u64> = (0..len)
                .map(|i| zigzag(w[i].wrapping_sub(poly_predict(Kind::Float, w, i, k))))
                .collect();
            assert_eq!(fast, slow, "length {len}, order {k}");
        }
        let costs = float_costs(w);
        for k in 0..=MAX_ORDER {
            let slow: u64 = (0..len)
                .step_by(COST_STRIDE)
                .map(|i| residual_bytes(w[i], poly_predict(Kind::Float, w, i, k)))
                .sum();
            assert_eq!(costs[k as usize], slow, "length {len}, order {k}");
        }
    }
}
