//! Shared by the parser mutation tests of every crate (included with `#[path]`): mutations of valid
//! bytes, and the check that an error is one clear line.

/// Applies `ops` to `b`: `(op, at, v)` flips bit `v % 8`, truncates, inserts `v` or overwrites with `v`
/// at `at % len`.
pub fn mutate(mut b: Vec<u8>, ops: &[(u8, usize, u8)]) -> Vec<u8> {
    for &(op, at, v) in ops {
        if b.is_empty() {
            b.push(v);
            continue;
        }
        let i = at % b.len();
        match op % 4 {
            0 => b[i] ^= 1 << (v % 8),
            1 => b.truncate(i),
            2 => b.insert(i, v),
            _ => b[i] = v,
        }
    }
    b
}

/// Panics unless `message` is a non-empty single line that starts with `prefix`.
pub fn assert_one_line(message: &str, prefix: &str) {
    assert!(!message.trim().is_empty(), "empty error message");
    assert!(!message.contains('\n'), "error message of several lines: {message:?}");
    assert!(message.starts_with(prefix), "error message {message:?} does not start with {prefix:?}");
}
