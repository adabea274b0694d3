//! A JSON object written straight into a byte buffer: the decision answers
//! of the server's act routes, which every act pays for.
//!
//! Keys are the field names of the answer types (plain ASCII, written
//! as they are); numbers are written as `serde_json` writes them (the same
//! float and integer formatting, `null` for a non-finite float) and strings
//! are escaped by `serde_json`. Each type written this way keeps its
//! `Serialize` implementation for everything else, and a test checks that
//! both give the same bytes.

/// A JSON object being written: fields in call order, `}` at
/// [`Object::end`].
#[derive(Debug)]
pub struct Object<'a> {
    out: &'a mut Vec<u8>,
    empty: bool,
}

impl<'a> Object<'a> {
    /// Starts an object at the end of `out`.
    pub fn new(out: &'a mut Vec<u8>) -> Self {
        out.push(b'{');
        Object { out, empty: true }
    }

    fn key(&mut self, key: &str) {
        debug_assert!(
            key.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_'),
            "{key:?} would need escaping"
        );
        if !self.empty {
            self.out.push(b',');
        }
        self.empty = false;
        self.out.push(b'"');
        self.out.extend_from_slice(key.as_bytes());
        self.out.extend_from_slice(b"\":");
    }

    /// A number, or `null` when not finite.
    pub fn f64(&mut self, key: &str, value: f64) {
        self.key(key);
        write_f64(self.out, value);
    }

    /// An array of numbers (`null` for the non-finite ones).
    pub fn f64s(&mut self, key: &str, values: &[f64]) {
        self.key(key);
        self.out.push(b'[');
        for (i, &v) in values.iter().enumerate() {
            if i > 0 {
                self.out.push(b',');
            }
            write_f64(self.out, v);
        }
        self.out.push(b']');
    }

    /// An unsigned integer.
    pub fn u64(&mut self, key: &str, value: u64) {
        self.key(key);
        self.out.extend_from_slice(itoa::Buffer::new().format(value).as_bytes());
    }

    /// `true` or `false`.
    pub fn bool(&mut self, key: &str, value: bool) {
        self.key(key);
        self.out.extend_from_slice(if value { b"true" } else { b"false" });
    }

    /// A string, escaped.
    pub fn str(&mut self, key: &str, value: &str) {
        self.key(key);
        // Writing into a Vec cannot fail, nor can serializing a str.
        let _ = serde_json::to_writer(&mut *self.out, value);
    }

    /// 32 lowercase hex digits, quoted: an episode id.
    pub fn hex128(&mut self, key: &str, value: u128) {
        const DIGITS: &[u8; 16] = b"0123456789abcdef";
        self.key(key);
        self.out.push(b'"');
        self.out
            .extend((0..32).rev().map(|i| DIGITS[((value >> (4 * i)) & 0xf) as usize]));
        self.out.push(b'"');
    }

    /// Closes the object.
    pub fn end(self) {
        self.out.push(b'}');
    }
}

fn write_f64(out: &mut Vec<u8>, v: f64) {
    if v.is_finite() {
        out.extend_from_slice(zmij::Buffer::new().format_finite(v).as_bytes());
    } else {
        out.extend_from_slice(b"null");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn written(f: impl FnOnce(&mut Object<'_>)) -> String {
        let mut out = Vec::new();
        let mut o = Object::new(&mut out);
        f(&mut o);
        o.end();
        String::from_utf8(out).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn values_are_written_as_serde_json_writes_them() {
        #[derive(serde::Serialize)]
        struct Fields {
            floats: [f64; 10],
            nan: f64,
            max: u64,
            yes: bool,
            name: &'static str,
        }
        let expected = Fields {
            floats: [
                0.0,
                -0.0,
                1.0,
                0.1,
                1e-7,
                1.5e300,
                -2.25,
                f64::MIN_POSITIVE,
                f64::NAN,
                f64::INFINITY,
            ],
            nan: f64::NAN,
            max: u64::MAX,
            yes: true,
            name: "a \"quoted\" \\ name\n\u{1}é",
        };
        let text = written(|o| {
            o.f64s("floats", &expected.floats);
            o.f64("nan", expected.nan);
            o.u64("max", expected.max);
            o.bool("yes", expected.yes);
            o.str("name", expected.name);
        });
        assert_eq!(text, serde_json::to_string(&expected).unwrap_or_default());
        assert_eq!(written(|_| {}), "{}");
    }

    #[test]
    fn ids_are_32_lowercase_hex_digits() {
        let text = written(|o| o.hex128("id", 0x0123_4567_89ab_cdef_0011_2233_4455_66ff));
        assert_eq!(text, r#"{"id":"0123456789abcdef00112233445566ff"}"#);
        assert_eq!(
            written(|o| o.hex128("id", 0)),
            format!(r#"{{"id":"{}"}}"#, "0".repeat(32))
        );
    }
}
