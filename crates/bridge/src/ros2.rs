//! rmw_zenoh's conventions for a ROS 2 publisher (facts from `ros2/rmw_zenoh`'s `docs/design.md`):
//!
//! - the data key expression `<domain_id>/<fully_qualified_name>/<type_name>/<type_hash>`, the topic
//!   name without its leading `/`, the type as DDS names it (`diagnostic_msgs::msg::dds_::DiagnosticArray_`)
//!   and its REP-2016 type hash (`RIHS01_<sha256 hex>`);
//! - a CDR payload ([`crate::cdr`]);
//! - an attachment on every `put`: the sequence number (`int64`, little-endian), the source timestamp
//!   (`int64` ns since the Unix epoch, little-endian), the GID's length (one byte, 16) and the 16-byte
//!   publisher GID;
//! - liveliness tokens for graph discovery, one for the node and one for the publisher:
//!   `@ros2_lv/<domain_id>/<session_id>/<node_id>/<node_id>/NN/<enclave>/<namespace>/<node_name>` and
//!   `@ros2_lv/<domain_id>/<session_id>/<node_id>/<entity_id>/MP/<enclave>/<namespace>/<node_name>/<topic>/<type_name>/<type_hash>/<qos>`,
//!   names mangled (`/` → `%`, an empty one is `%`), the QoS as `reliability:durability:history,depth`
//!   followed by deadline, lifespan and liveliness fields (empty: the default).

/// The topic robodiag publishes its statuses on.
pub const DIAGNOSTICS_TOPIC: &str = "/diagnostics";
/// `diagnostic_msgs/msg/DiagnosticArray` as DDS (and so rmw_zenoh) names it.
pub const DIAGNOSTIC_ARRAY_DDS_TYPE: &str = "diagnostic_msgs::msg::dds_::DiagnosticArray_";
/// The REP-2016 type hash of `diagnostic_msgs/msg/DiagnosticArray` (ROS 2 Jazzy and later), as
/// `rosbags`' `Typestore.hash_rihs01` computes it from the message definitions (it gives
/// `std_msgs/msg/String` the hash of rmw_zenoh's design document; the interop test checks this one
/// against it).
pub const DIAGNOSTIC_ARRAY_TYPE_HASH: &str =
    "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e";
/// The node name of the bridge's liveliness token.
pub const NODE_NAME: &str = "robodiag_bridge";
/// The publisher QoS in rmw_zenoh's compact form: reliable (1), volatile (2), keep last (1) of depth 10;
/// deadline, lifespan and liveliness at their defaults.
pub const QOS: &str = "1:2:1,10:,:,:,,";

/// `/` → `%`, and `%` for an empty name (rmw_zenoh's mangling).
pub fn mangle(name: &str) -> String {
    if name.is_empty() {
        "%".to_owned()
    } else {
        name.replace('/', "%")
    }
}

/// The data key expression of `topic` (a fully qualified name, leading `/`).
pub fn topic_key(domain_id: u32, topic: &str, dds_type: &str, type_hash: &str) -> String {
    format!(
        "{domain_id}/{}/{dds_type}/{type_hash}",
        topic.trim_start_matches('/')
    )
}

/// The liveliness token of the bridge's node.
pub fn node_token(domain_id: u32, session_id: &str, node_id: u32, namespace: &str) -> String {
    format!(
        "@ros2_lv/{domain_id}/{session_id}/{node_id}/{node_id}/NN/%/{}/{NODE_NAME}",
        mangle(namespace)
    )
}

/// The liveliness token of a message publisher of the bridge's node.
pub fn publisher_token(
    domain_id: u32,
    session_id: &str,
    node_id: u32,
    entity_id: u32,
    namespace: &str,
    topic: &str,
) -> String {
    entity_token(
        "MP",
        [domain_id, node_id, entity_id],
        session_id,
        namespace,
        topic,
        DIAGNOSTIC_ARRAY_DDS_TYPE,
        DIAGNOSTIC_ARRAY_TYPE_HASH,
    )
}

/// The liveliness token of a message subscription (`MS`) of the bridge's node, for a topic of any
/// type.
#[allow(clippy::too_many_arguments)]
pub fn subscriber_token(
    domain_id: u32,
    session_id: &str,
    node_id: u32,
    entity_id: u32,
    namespace: &str,
    topic: &str,
    dds_type: &str,
    type_hash: &str,
) -> String {
    entity_token(
        "MS",
        [domain_id, node_id, entity_id],
        session_id,
        namespace,
        topic,
        dds_type,
        type_hash,
    )
}

/// The liveliness token of one entity of the bridge's node: `kind` `MP` (publisher) or `MS`
/// (subscription), `ids` the domain, node and entity ids.
fn entity_token(
    kind: &str,
    ids: [u32; 3],
    session_id: &str,
    namespace: &str,
    topic: &str,
    dds_type: &str,
    type_hash: &str,
) -> String {
    let [domain_id, node_id, entity_id] = ids;
    format!(
        "@ros2_lv/{domain_id}/{session_id}/{node_id}/{entity_id}/{kind}/%/{}/{NODE_NAME}/{}/{dds_type}/{type_hash}/{QOS}",
        mangle(namespace),
        mangle(topic)
    )
}

/// `sensor_msgs/msg/Imu`'s REP-2016 type hash (ROS 2 Jazzy), as rosbags' `hash_rihs01` computes it
/// (the interop test checks it).
pub const IMU_TYPE_HASH: &str =
    "RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b";

/// Bytes of an rmw_zenoh attachment.
pub const ATTACHMENT_LEN: usize = 8 + 8 + 1 + 16;

/// The attachment of one `put`.
pub fn attachment(sequence: i64, source_timestamp_ns: i64, gid: &[u8; 16]) -> [u8; ATTACHMENT_LEN] {
    let mut a = [0u8; ATTACHMENT_LEN];
    a[..8].copy_from_slice(&sequence.to_le_bytes());
    a[8..16].copy_from_slice(&source_timestamp_ns.to_le_bytes());
    a[16] = 16;
    a[17..].copy_from_slice(gid);
    a
}

/// A publisher GID from the session id and the entity id: 16 bytes unique per session and entity (the
/// session id's bytes, folded, with the entity id mixed into the last four).
pub fn gid(session_id: &str, entity_id: u32) -> [u8; 16] {
    let mut g = [0u8; 16];
    for (i, b) in session_id.bytes().enumerate() {
        g[i % 16] ^= b.rotate_left((i / 16) as u32);
    }
    for (i, b) in entity_id.to_le_bytes().into_iter().enumerate() {
        g[12 + i] ^= b;
    }
    g
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_follow_the_design_document() {
        assert_eq!(
            topic_key(0, "/chatter", "std_msgs::msg::dds_::String_", "RIHS01_df66"),
            "0/chatter/std_msgs::msg::dds_::String_/RIHS01_df66"
        );
        assert_eq!(
            topic_key(0, "/robot1/chatter", "T", "H"),
            "0/robot1/chatter/T/H"
        );
        assert_eq!(
            node_token(2, "aac3", 0, ""),
            "@ros2_lv/2/aac3/0/0/NN/%/%/robodiag_bridge"
        );
        let t = publisher_token(2, "aac3", 0, 10, "", "/diagnostics");
        assert!(
            t.starts_with("@ros2_lv/2/aac3/0/10/MP/%/%/robodiag_bridge/%diagnostics/diagnostic_msgs::msg::dds_::DiagnosticArray_/RIHS01_"),
            "{t}"
        );
        assert!(t.ends_with("/1:2:1,10:,:,:,,"), "{t}");
        assert_eq!(mangle("/a/b"), "%a%b");
    }

    #[test]
    fn the_attachment_layout() {
        let g = gid("0123456789abcdef0123", 1);
        let a = attachment(7, -2, &g);
        assert_eq!(&a[..8], &7i64.to_le_bytes());
        assert_eq!(&a[8..16], &(-2i64).to_le_bytes());
        assert_eq!(a[16], 16);
        assert_eq!(&a[17..], &g);
        assert_ne!(gid("s", 1), gid("s", 2));
    }
}
