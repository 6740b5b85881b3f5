//! Variational mode decomposition (work in progress).
