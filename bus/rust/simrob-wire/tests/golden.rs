//! The Rust wire format against tests/data/wire_golden.json, the vectors the Python tests check too.

use std::collections::BTreeMap;

use serde_json::Value as Json;
use simrob_wire::codec::{decode_value, digest, encode_value, Envelope, NdArray, Value};
use simrob_wire::messages::{fold, genesis, Done, Grant};
use simrob_wire::r250::{stream_seed, R250};
use simrob_wire::detmath;

fn golden() -> Json {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../tests/data/wire_golden.json");
    serde_json::from_str(&std::fs::read_to_string(path).expect("golden file")).expect("golden JSON")
}

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect()
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// Python's float.hex() -> f64 ("0x1.8p+0", "-0x0.0p+0", "inf", "nan").
fn hexfloat(s: &str) -> f64 {
    let (negative, body) = match s.strip_prefix('-') {
        Some(rest) => (true, rest),
        None => (false, s),
    };
    let value = match body {
        "inf" => f64::INFINITY,
        "nan" => f64::NAN,
        _ => {
            let body = body.strip_prefix("0x").expect("hex float");
            let (mantissa, exponent) = body.split_once('p').expect("exponent");
            let (int_part, frac) = mantissa.split_once('.').unwrap_or((mantissa, ""));
            let digits = format!("{int_part}{frac}");
            let m = u64::from_str_radix(&digits, 16).unwrap() as f64; // at most 53 bits: exact
            let e: i32 = exponent.parse().unwrap();
            let scaled = m / (2f64).powi(4 * frac.len() as i32); // exact: a power of two
            let mut out = scaled;
            let mut e = e;
            while e > 0 { let step = e.min(1000); out *= 2f64.powi(step); e -= step; }
            while e < 0 { let step = (-e).min(1000); out *= 2f64.powi(-step); e += step; }
            out
        }
    };
    if negative { -value } else { value }
}

fn same_float(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

fn build(typed: &Json) -> Value {
    let (kind, body) = typed.as_object().unwrap().iter().next().unwrap();
    match kind.as_str() {
        "nil" => Value::Nil,
        "bool" => Value::Bool(body.as_bool().unwrap()),
        "int" => Value::Int(body.as_i64().map(i128::from).or(body.as_u64().map(i128::from)).unwrap()),
        "float" => Value::Float(hexfloat(body.as_str().unwrap())),
        "str" => Value::str(body.as_str().unwrap()),
        "bin" => Value::Bin(unhex(body.as_str().unwrap())),
        "array" => Value::Array(body.as_array().unwrap().iter().map(build).collect()),
        "map" => Value::map(body.as_array().unwrap().iter().map(|pair| (pair[0].as_str().unwrap().to_string(), build(&pair[1])))),
        "ndarray" => Value::NdArray(NdArray {
            dtype: body["dtype"].as_str().unwrap().into(),
            shape: body["shape"].as_array().unwrap().iter().map(|d| d.as_u64().unwrap()).collect(),
            data: unhex(body["data"].as_str().unwrap()),
        }),
        other => panic!("unknown kind {other}"),
    }
}

#[test]
fn values_encode_to_the_canonical_bytes_and_back() {
    for case in golden()["values"].as_array().unwrap() {
        let name = case["name"].as_str().unwrap();
        let value = build(&case["value"]);
        let expected = case["hex"].as_str().unwrap();
        assert_eq!(hex(&encode_value(&value).unwrap()), expected, "{name}");
        let decoded = decode_value(&unhex(expected)).unwrap();
        assert_eq!(hex(&encode_value(&decoded).unwrap()), expected, "{name}: decode then encode");
    }
}

#[test]
fn envelopes_encode_and_decode() {
    for case in golden()["envelopes"].as_array().unwrap() {
        let envelope = Envelope { tick: case["tick"].as_u64().unwrap(), owner: case["owner"].as_str().unwrap().into(),
                                  seq: case["seq"].as_u64().unwrap(), v: build(&case["v"]) };
        let expected = case["hex"].as_str().unwrap();
        assert_eq!(hex(&envelope.encode().unwrap()), expected);
        let back = Envelope::decode(&unhex(expected)).unwrap();
        assert_eq!((back.tick, back.owner.as_str(), back.seq), (envelope.tick, envelope.owner.as_str(), envelope.seq));
    }
}

#[test]
fn malformed_envelopes_are_refused() {
    let good = Envelope { tick: 1, owner: "alpha".into(), seq: 1, v: Value::Nil }.encode().unwrap();
    assert!(Envelope::decode(&good).is_ok());
    assert!(Envelope::decode(&good[..good.len() - 1]).is_err(), "truncated");
    let mut trailing = good.clone();
    trailing.push(0xc0);
    assert!(Envelope::decode(&trailing).is_err(), "trailing bytes");
    let zero_seq = encode_value(&Value::map([("tick", Value::int(1)), ("owner", Value::str("a")),
                                             ("seq", Value::int(0)), ("v", Value::Nil)])).unwrap();
    assert!(Envelope::decode(&zero_seq).is_err(), "seq 0");
    let extra_field = encode_value(&Value::map([("tick", Value::int(1)), ("owner", Value::str("a")),
                                                ("seq", Value::int(1)), ("v", Value::Nil), ("w", Value::Nil)])).unwrap();
    assert!(Envelope::decode(&extra_field).is_err(), "a fifth field");
    assert!(decode_value(&[0xc1]).is_err(), "reserved byte");
    assert!(decode_value(&[0xd4, 0x02, 0x00]).is_err(), "unknown extension type");
}

#[test]
fn messages_decode_and_encode_back_to_the_same_bytes() {
    for case in golden()["messages"].as_array().unwrap() {
        let data = unhex(case["hex"].as_str().unwrap());
        let name = case["name"].as_str().unwrap();
        let again = if name.starts_with("grant") { Grant::decode(&data).unwrap().encode() } else { Done::decode(&data).unwrap().encode() };
        assert_eq!(hex(&again), hex(&data), "{name}");
    }
}

#[test]
fn fingerprint_chain() {
    let g = golden();
    let fp = &g["fingerprint"];
    assert_eq!(hex(&genesis()), fp["genesis"].as_str().unwrap());
    let digests: BTreeMap<String, Vec<u8>> = fp["digests"].as_object().unwrap().iter()
        .map(|(k, v)| (k.clone(), unhex(v.as_str().unwrap()))).collect();
    let after = fold(&genesis(), fp["tick"].as_u64().unwrap(), &digests);
    assert_eq!(hex(&after), fp["after"].as_str().unwrap());
    assert_eq!(hex(&fold(&after, 1, &BTreeMap::new())), fp["after_empty_tick_1"].as_str().unwrap());
}

#[test]
fn r250_streams() {
    for case in golden()["r250"].as_array().unwrap() {
        let run_seed = case["run_seed"].as_u64().unwrap() as i128;
        let role = case["role"].as_str().unwrap();
        assert_eq!(stream_seed(run_seed, role), case["stream_seed"].as_u64().unwrap(), "{role}");
        let mut rng = R250::stream_for(run_seed, role);
        let words: Vec<u64> = (0..8).map(|_| rng.next_word() as u64).collect();
        let expected: Vec<u64> = case["words"].as_array().unwrap().iter().map(|w| w.as_u64().unwrap()).collect();
        assert_eq!(words, expected, "{role}: words");
        for u in case["uniforms"].as_array().unwrap() {
            assert!(same_float(rng.uniform(), hexfloat(u.as_str().unwrap())), "{role}: uniform");
        }
        for z in case["normals"].as_array().unwrap() {
            assert!(same_float(rng.normal(0.0, 1.0), hexfloat(z.as_str().unwrap())), "{role}: normal");
        }
        assert!(same_float(rng.normal(10.0, 2.0), hexfloat(case["normal_10_2"].as_str().unwrap())));
        let ints: Vec<u64> = (0..5).map(|_| rng.integer(100)).collect();
        let expected: Vec<u64> = case["integers_100"].as_array().unwrap().iter().map(|w| w.as_u64().unwrap()).collect();
        assert_eq!(ints, expected, "{role}: integers");
        let first: Vec<u64> = rng.ring()[..4].iter().map(|&w| w as u64).collect();
        let expected: Vec<u64> = case["state_ring_first"].as_array().unwrap().iter().map(|w| w.as_u64().unwrap()).collect();
        assert_eq!(first, expected, "{role}: state ring");
        match case["state_spare"].as_str() {
            None => assert!(rng.spare().is_none()),
            Some(s) => assert!(same_float(rng.spare().unwrap(), hexfloat(s))),
        }
        let mut resumed = R250::new(0);
        resumed.restore(&decode_value(&encode_value(&rng.state()).unwrap()).unwrap()).unwrap();
        assert_eq!(resumed.normal(0.0, 1.0).to_bits(), rng.normal(0.0, 1.0).to_bits(), "{role}: restored stream");
        assert_eq!(resumed.next_word(), rng.next_word());
    }
}

fn sha256_f64(values: impl Iterator<Item = f64>) -> String {
    let bytes: Vec<u8> = values.flat_map(|v| v.to_le_bytes()).collect();
    hex(&digest(&bytes))
}

#[test]
fn r250_million_words_and_normals() {
    let g = golden();
    let bulk = &g["r250_bulk"];
    let seed = bulk["seed"].as_u64().unwrap();
    let count = bulk["count"].as_u64().unwrap() as usize;
    let mut rng = R250::new(seed);
    let words: Vec<u8> = (0..count).flat_map(|_| rng.next_word().to_le_bytes()).collect();
    assert_eq!(hex(&digest(&words)), bulk["words_sha256"].as_str().unwrap());
    let mut rng = R250::new(seed);
    assert_eq!(sha256_f64((0..count).map(|_| rng.normal(0.0, 1.0))), bulk["normals_sha256"].as_str().unwrap());
}

fn unary(name: &str) -> fn(f64) -> f64 {
    match name {
        "exp" => detmath::exp,
        "log" => detmath::log,
        "sin" => detmath::sin,
        "cos" => detmath::cos,
        "wrap_angle" => detmath::wrap_angle,
        other => panic!("{other}"),
    }
}

#[test]
fn detmath_special_arguments() {
    let g = golden();
    for (name, case) in g["detmath"]["unary"].as_object().unwrap() {
        let f = unary(name);
        for (x, y) in case["x"].as_array().unwrap().iter().zip(case["y"].as_array().unwrap()) {
            let x = hexfloat(x.as_str().unwrap());
            assert!(same_float(f(x), hexfloat(y.as_str().unwrap())), "{name}({x:e}) = {:e}, want {y}", f(x));
        }
    }
    let case = &g["detmath"]["atan2"];
    for ((y, x), z) in case["y"].as_array().unwrap().iter().zip(case["x"].as_array().unwrap()).zip(case["z"].as_array().unwrap()) {
        let (y, x) = (hexfloat(y.as_str().unwrap()), hexfloat(x.as_str().unwrap()));
        assert!(same_float(detmath::atan2(y, x), hexfloat(z.as_str().unwrap())), "atan2({y:e}, {x:e})");
    }
}

fn bulk_args(seed: u64, low: f64, high: f64, count: usize) -> impl Iterator<Item = f64> {
    let mut rng = R250::new(seed);
    (0..count).map(move |_| low + (high - low) * rng.uniform())
}

#[test]
fn detmath_million_arguments() {
    let g = golden();
    for (name, case) in g["detmath"]["bulk"].as_object().unwrap() {
        let count = case["count"].as_u64().unwrap() as usize;
        let (low, high) = (hexfloat(case["low"].as_str().unwrap()), hexfloat(case["high"].as_str().unwrap()));
        let got = if name == "atan2" {
            let ys = bulk_args(case["seed_y"].as_u64().unwrap(), low, high, count);
            let xs = bulk_args(case["seed_x"].as_u64().unwrap(), low, high, count);
            sha256_f64(ys.zip(xs).map(|(y, x)| detmath::atan2(y, x)))
        } else {
            let f = unary(name);
            sha256_f64(bulk_args(case["seed"].as_u64().unwrap(), low, high, count).map(f))
        };
        assert_eq!(got, case["sha256"].as_str().unwrap(), "{name} over {count} arguments");
    }
}
