//! The bias writes a controller asks for after a window: a fixed-capacity list, no allocation.

use crate::davis346::bias::BiasAddress;

/// Most writes one controller call can return (the fast-and-slow controller needs 5: RefrBp and
/// the four slow biases; a start-up set needs at most the 6 controlled biases).
pub const MAX_WRITES: usize = 8;

/// Up to [`MAX_WRITES`] `(bias, word)` pairs, in the order they should be sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BiasWrites {
    writes: [(BiasAddress, u16); MAX_WRITES],
    len: usize,
}

impl BiasWrites {
    /// No writes.
    pub const fn new() -> Self {
        Self {
            writes: [(BiasAddress::RefrBp, 0); MAX_WRITES],
            len: 0,
        }
    }

    /// Appends a write, replacing an earlier write to the same bias (only the last word for a
    /// bias matters). Returns `false` when the list is full and the write was not stored.
    pub fn push(&mut self, bias: BiasAddress, word: u16) -> bool {
        if let Some(w) = self.writes[..self.len].iter_mut().find(|w| w.0 == bias) {
            w.1 = word;
            return true;
        }
        match self.writes.get_mut(self.len) {
            Some(slot) => {
                *slot = (bias, word);
                self.len += 1;
                true
            }
            None => false,
        }
    }

    /// The writes, in order.
    #[inline]
    pub fn as_slice(&self) -> &[(BiasAddress, u16)] {
        &self.writes[..self.len]
    }

    /// Number of writes.
    #[inline]
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when there is nothing to write.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The word written to `bias`, if any.
    pub fn word(&self, bias: BiasAddress) -> Option<u16> {
        self.as_slice().iter().find(|w| w.0 == bias).map(|w| w.1)
    }
}

impl Default for BiasWrites {
    fn default() -> Self {
        Self::new()
    }
}

impl<'a> IntoIterator for &'a BiasWrites {
    type Item = &'a (BiasAddress, u16);
    type IntoIter = core::slice::Iter<'a, (BiasAddress, u16)>;
    fn into_iter(self) -> Self::IntoIter {
        self.as_slice().iter()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_capacity_and_last_word_wins() {
        let mut w = BiasWrites::new();
        assert!(w.is_empty());
        assert!(w.push(BiasAddress::RefrBp, 1));
        assert!(w.push(BiasAddress::RefrBp, 2));
        assert_eq!(w.len(), 1);
        assert_eq!(w.word(BiasAddress::RefrBp), Some(2));
        let others = [
            BiasAddress::PrBp,
            BiasAddress::PrSFBp,
            BiasAddress::OnBn,
            BiasAddress::OffBn,
            BiasAddress::DiffBn,
            BiasAddress::PixInvBn,
            BiasAddress::LocalBufBn,
        ];
        for b in others {
            assert!(w.push(b, 3));
        }
        assert_eq!(w.len(), MAX_WRITES);
        assert!(!w.push(BiasAddress::AEPdBn, 4), "full");
        assert!(w.push(BiasAddress::PrBp, 5), "replacing needs no room");
        assert_eq!(w.word(BiasAddress::AEPdBn), None);
        assert_eq!(w.into_iter().count(), MAX_WRITES);
    }
}
