//! One module per command of the `robodiag` binary.

pub mod daemon;
pub mod dsp;
pub mod export;
pub mod features;
pub mod fuse;
pub mod import;
pub mod listen;
pub mod model;
pub mod plot;
pub mod publish;
pub mod replay;
pub mod report;
pub mod simulate;

/// The `--channel-map PIPELINE=SENSOR` values of a command (repeatable; `;` separates several in one
/// value) as one map.
///
/// # Errors
///
/// A malformed entry, or a pipeline channel renamed twice.
pub fn channel_map(values: &[String]) -> anyhow::Result<robodiag::channels::ChannelMap> {
    let mut map = robodiag::channels::ChannelMap::default();
    for v in values {
        let part: robodiag::channels::ChannelMap = v
            .parse()
            .map_err(|e| anyhow::anyhow!("--channel-map: {e}"))?;
        for (p, s) in part.pairs() {
            map.insert(p.clone(), s.clone())
                .map_err(|e| anyhow::anyhow!("--channel-map: {e}"))?;
        }
    }
    Ok(map)
}
