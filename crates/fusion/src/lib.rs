//! Dempster–Shafer evidence fusion for robodiag: mass functions over a frame of up to 64 hypotheses,
//! combination rules, discounting and decision rules.
