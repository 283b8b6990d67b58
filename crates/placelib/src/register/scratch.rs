//! Per-thread scratch buffers of the fast engines, reused across registrations so that a library's
//! recognition allocates them once per rayon thread.

use rustfft::num_complex::Complex;

type Buffers = std::cell::RefCell<(Vec<Complex<f32>>, Vec<f32>)>;

thread_local! {
    /// The spectrum product and correlation of the first bound.
    static FIRST: Buffers = const { std::cell::RefCell::new((Vec::new(), Vec::new())) };
    /// Those of MB's quintic correction (the first bound's are in use meanwhile).
    static SECOND: Buffers = const { std::cell::RefCell::new((Vec::new(), Vec::new())) };
}

fn with<T>(
    key: &'static std::thread::LocalKey<Buffers>,
    f: impl FnOnce(&mut Vec<Complex<f32>>, &mut Vec<f32>) -> T,
) -> T {
    key.with(|b| {
        let mut b = b.borrow_mut();
        let (spec, corr) = &mut *b;
        f(spec, corr)
    })
}

/// Runs `f` with this thread's spectrum and correlation buffers for a pair's first bound.
pub(crate) fn with_first<T>(f: impl FnOnce(&mut Vec<Complex<f32>>, &mut Vec<f32>) -> T) -> T {
    with(&FIRST, f)
}

/// Runs `f` with this thread's buffers for a second correlation while the first's are in use.
pub(crate) fn with_second<T>(f: impl FnOnce(&mut Vec<Complex<f32>>, &mut Vec<f32>) -> T) -> T {
    with(&SECOND, f)
}
