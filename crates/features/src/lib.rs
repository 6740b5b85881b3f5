//! Features for robodiag: wavelet-packet energy entropy, permutation and multiscale permutation entropy, the
//! cloud model, time-domain statistics, bearing fault-band energies, and the pipeline specs that chain them.

pub mod bearing;
