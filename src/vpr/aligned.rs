//! Zero-initialised, 64-byte-aligned growable buffers of plain numbers (f32, f64, u8).
//!
//! The database and the matcher's query scratch live in these so that every row starts on a cache
//! line and SIMD loads never split lines.

use std::marker::PhantomData;

/// One cache line: the allocation unit of [`AlignedBuf`].
#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct Line([u8; 64]);

const LINE: usize = 64;

mod sealed {
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
    impl Sealed for u8 {}
}

/// Element types that are valid for every bit pattern, including all zeros, and have no padding.
pub trait Plain: sealed::Sealed + Copy + Default + 'static {}
impl Plain for f32 {}
impl Plain for f64 {}
impl Plain for u8 {}

/// A growable buffer of `T` whose first element is 64-byte aligned; new elements are zero.
#[derive(Clone)]
pub struct AlignedBuf<T: Plain> {
    lines: Vec<Line>,
    len: usize,
    _element: PhantomData<T>,
}

impl<T: Plain> std::fmt::Debug for AlignedBuf<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AlignedBuf")
            .field("len", &self.len)
            .finish()
    }
}

impl<T: Plain> Default for AlignedBuf<T> {
    fn default() -> Self {
        Self::zeroed(0)
    }
}

impl<T: Plain> AlignedBuf<T> {
    fn lines_for(len: usize) -> usize {
        (len * size_of::<T>()).div_ceil(LINE)
    }

    /// A buffer of `len` zeros.
    pub fn zeroed(len: usize) -> Self {
        Self {
            lines: vec![Line([0; LINE]); Self::lines_for(len)],
            len,
            _element: PhantomData,
        }
    }

    /// Grows (with zeros) or shrinks to `len` elements.
    pub fn resize(&mut self, len: usize) {
        self.lines.resize(Self::lines_for(len), Line([0; LINE]));
        // Elements past the old length inside the last kept line may hold stale values.
        let old = self.len.min(len);
        self.len = len;
        self.as_mut_slice()[old..].fill(T::default());
    }

    /// Reserves room for `additional` more elements.
    pub fn reserve(&mut self, additional: usize) {
        let need = Self::lines_for(self.len + additional);
        self.lines.reserve(need.saturating_sub(self.lines.len()));
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The elements.
    pub fn as_slice(&self) -> &[T] {
        // SAFETY: `lines` holds at least `len * size_of::<T>()` initialised bytes, aligned to 64
        // (≥ align_of::<T>()), and every bit pattern is a valid `T` (`Plain`).
        unsafe { std::slice::from_raw_parts(self.lines.as_ptr().cast::<T>(), self.len) }
    }

    /// The elements, mutably.
    pub fn as_mut_slice(&mut self) -> &mut [T] {
        // SAFETY: as in `as_slice`; the borrow of `self` is exclusive.
        unsafe { std::slice::from_raw_parts_mut(self.lines.as_mut_ptr().cast::<T>(), self.len) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aligned_and_zeroed_after_resize() {
        let mut b = AlignedBuf::<f32>::zeroed(5);
        assert_eq!(b.as_slice().as_ptr() as usize % 64, 0);
        b.as_mut_slice().fill(3.0);
        b.resize(2);
        b.resize(40);
        assert_eq!(&b.as_slice()[..2], &[3.0, 3.0]);
        assert!(b.as_slice()[2..].iter().all(|&v| v == 0.0));
        assert_eq!(b.len(), 40);
    }
}
