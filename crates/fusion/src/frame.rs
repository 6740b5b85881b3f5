//! Frames of discernment and focal sets.
//!
//! A [`Frame`] names up to [`MAX_HYPOTHESES`] mutually exclusive hypotheses; a [`FocalSet`] is a subset
//! of a frame as a `u64` bit set (bit `i` is hypothesis `i`).
//!
//! ```
//! use robodiag_fusion::{FocalSet, Frame};
//!
//! let frame = Frame::new(["A", "B", "C"])?;
//! let ac = frame.parse_set("A,C")?;
//! assert_eq!(ac, FocalSet::singleton(0).union(FocalSet::singleton(2)));
//! assert_eq!(frame.parse_set("*")?, frame.theta());
//! assert_eq!(frame.format_set(ac), "A,C");
//! # Ok::<(), robodiag_fusion::FrameError>(())
//! ```

use std::fmt;

/// The largest number of hypotheses a frame can hold (one bit of a `u64` each).
pub const MAX_HYPOTHESES: usize = 64;

/// A subset of a frame of discernment, as a bit set: bit `i` set means hypothesis `i` is in the set.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct FocalSet(pub u64);

impl FocalSet {
    /// The empty set ∅ (never a focal element of a valid mass function).
    pub const EMPTY: FocalSet = FocalSet(0);

    /// The set `{i}`. `i` must be below [`MAX_HYPOTHESES`] (debug-asserted; wraps otherwise).
    #[must_use]
    pub const fn singleton(i: usize) -> FocalSet {
        debug_assert!(i < MAX_HYPOTHESES);
        FocalSet(1u64 << (i % MAX_HYPOTHESES))
    }

    /// Θ, the whole frame of `frame_len` hypotheses (`frame_len` ≤ 64).
    #[must_use]
    pub const fn theta(frame_len: usize) -> FocalSet {
        debug_assert!(frame_len <= MAX_HYPOTHESES);
        if frame_len >= MAX_HYPOTHESES {
            FocalSet(u64::MAX)
        } else {
            FocalSet((1u64 << frame_len) - 1)
        }
    }

    /// The raw bits.
    #[must_use]
    pub const fn bits(self) -> u64 {
        self.0
    }

    /// `|A|`, the number of hypotheses in the set.
    #[must_use]
    pub const fn len(self) -> u32 {
        self.0.count_ones()
    }

    /// Whether this is ∅.
    #[must_use]
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Whether the set holds exactly one hypothesis.
    #[must_use]
    pub const fn is_singleton(self) -> bool {
        self.0.is_power_of_two()
    }

    /// `A ∩ B`.
    #[must_use]
    pub const fn intersection(self, other: FocalSet) -> FocalSet {
        FocalSet(self.0 & other.0)
    }

    /// `A ∪ B`.
    #[must_use]
    pub const fn union(self, other: FocalSet) -> FocalSet {
        FocalSet(self.0 | other.0)
    }

    /// Whether `self ⊆ other`.
    #[must_use]
    pub const fn is_subset_of(self, other: FocalSet) -> bool {
        self.0 & !other.0 == 0
    }

    /// Whether hypothesis `i` is in the set.
    #[must_use]
    pub const fn contains(self, i: usize) -> bool {
        i < MAX_HYPOTHESES && self.0 >> i & 1 == 1
    }

    /// The hypotheses in the set, in increasing order.
    pub fn iter(self) -> impl Iterator<Item = usize> {
        let mut bits = self.0;
        std::iter::from_fn(move || {
            if bits == 0 {
                None
            } else {
                let i = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                Some(i)
            }
        })
    }

    /// Jaccard index `|A ∩ B| / |A ∪ B|` (the entry of Jousselme's matrix); 1 for ∅ against ∅.
    #[must_use]
    pub fn jaccard(self, other: FocalSet) -> f64 {
        let union = self.union(other).len();
        if union == 0 {
            1.0
        } else {
            f64::from(self.intersection(other).len()) / f64::from(union)
        }
    }
}

impl fmt::Debug for FocalSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("{")?;
        for (k, i) in self.iter().enumerate() {
            if k > 0 {
                f.write_str(",")?;
            }
            write!(f, "{i}")?;
        }
        f.write_str("}")
    }
}

/// Errors building a [`Frame`] or parsing a set over it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// The frame has no hypotheses.
    #[error("a frame needs at least one hypothesis, got none")]
    Empty,
    /// The frame has more hypotheses than a `u64` bit set holds.
    #[error("a frame holds at most {max} hypotheses, got {got}")]
    TooLarge {
        /// [`MAX_HYPOTHESES`].
        max: usize,
        /// The number given.
        got: usize,
    },
    /// Two hypotheses have the same name.
    #[error("hypothesis name {name:?} appears twice in the frame (positions {first} and {second})")]
    DuplicateName {
        /// The repeated name.
        name: String,
        /// Its first position.
        first: usize,
        /// Its second position.
        second: usize,
    },
    /// A name is empty, is `*`, or contains a comma (the set syntax's separators).
    #[error(
        "hypothesis name {name:?} is not allowed: names must be non-empty, not \"*\", and contain no ','"
    )]
    BadName {
        /// The offending name.
        name: String,
    },
    /// A set names a hypothesis the frame does not have.
    #[error("unknown hypothesis {name:?} in focal set {set:?}; the frame is {frame:?}")]
    UnknownHypothesis {
        /// The unknown name.
        name: String,
        /// The whole set as written.
        set: String,
        /// The frame's names.
        frame: Vec<String>,
    },
    /// A set names the same hypothesis twice.
    #[error("hypothesis {name:?} appears twice in focal set {set:?}")]
    RepeatedInSet {
        /// The repeated name.
        name: String,
        /// The whole set as written.
        set: String,
    },
}

/// A frame of discernment: up to 64 named, mutually exclusive hypotheses.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    names: Vec<String>,
}

impl Frame {
    /// Builds a frame from hypothesis names (allocates).
    ///
    /// # Errors
    ///
    /// [`FrameError::Empty`], [`FrameError::TooLarge`] (more than 64), [`FrameError::DuplicateName`], or
    /// [`FrameError::BadName`] (empty, `*`, or containing a comma).
    pub fn new<I, S>(names: I) -> Result<Frame, FrameError>
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        let names: Vec<String> = names.into_iter().map(Into::into).collect();
        if names.is_empty() {
            return Err(FrameError::Empty);
        }
        if names.len() > MAX_HYPOTHESES {
            return Err(FrameError::TooLarge {
                max: MAX_HYPOTHESES,
                got: names.len(),
            });
        }
        for (i, name) in names.iter().enumerate() {
            let trimmed = name.trim();
            if trimmed.is_empty() || trimmed == "*" || name.contains(',') || trimmed != name {
                return Err(FrameError::BadName { name: name.clone() });
            }
            if let Some(first) = names[..i].iter().position(|n| n == name) {
                return Err(FrameError::DuplicateName {
                    name: name.clone(),
                    first,
                    second: i,
                });
            }
        }
        Ok(Frame { names })
    }

    /// The number of hypotheses.
    #[must_use]
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// Always `false`: a frame has at least one hypothesis.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// The hypothesis names, in bit order.
    #[must_use]
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The index of a hypothesis by name.
    #[must_use]
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// Θ of this frame.
    #[must_use]
    pub fn theta(&self) -> FocalSet {
        FocalSet::theta(self.len())
    }

    /// Parses a set written as hypothesis names joined by commas (`"A,C"`), or `*` for Θ. Whitespace
    /// around names is ignored.
    ///
    /// # Errors
    ///
    /// [`FrameError::UnknownHypothesis`] or [`FrameError::RepeatedInSet`].
    pub fn parse_set(&self, text: &str) -> Result<FocalSet, FrameError> {
        if text.trim() == "*" {
            return Ok(self.theta());
        }
        let mut set = FocalSet::EMPTY;
        for part in text.split(',') {
            let name = part.trim();
            let Some(i) = self.index_of(name) else {
                return Err(FrameError::UnknownHypothesis {
                    name: name.to_owned(),
                    set: text.to_owned(),
                    frame: self.names.clone(),
                });
            };
            if set.contains(i) {
                return Err(FrameError::RepeatedInSet {
                    name: name.to_owned(),
                    set: text.to_owned(),
                });
            }
            set = set.union(FocalSet::singleton(i));
        }
        Ok(set)
    }

    /// Writes a set the way [`Frame::parse_set`] reads it: `*` for Θ, else names joined by commas in
    /// frame order (allocates).
    #[must_use]
    pub fn format_set(&self, set: FocalSet) -> String {
        if set == self.theta() && self.len() > 1 {
            return "*".to_owned();
        }
        let mut out = String::new();
        for i in set.iter() {
            if !out.is_empty() {
                out.push(',');
            }
            match self.names.get(i) {
                Some(name) => out.push_str(name),
                None => out.push_str(&format!("#{i}")),
            }
        }
        out
    }
}
