//! The bridge on a real Zenoh session over 127.0.0.1 (multicast scouting off): `/diagnostics` with
//! rmw_zenoh's key, attachment and liveliness tokens, the fleet keys, and the state queryable.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use robodiag_bridge::Bridge;
use robodiag_bridge::cdr::DiagnosticArray;
use robodiag_bridge::config::BridgeConfig;
use robodiag_bridge::ros2;
use zenoh::Wait as _;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn listener_session(endpoint: &str) -> zenoh::Session {
    let cfg = BridgeConfig {
        connect: vec![],
        listen: vec![endpoint.to_owned()],
        ..BridgeConfig::default()
    };
    zenoh::open(robodiag_bridge::zenoh_config(&cfg).unwrap())
        .wait()
        .unwrap()
}

fn line(window: u64, class: &str, alarm: &str) -> String {
    format!(
        r#"{{"sensor":"joint3","window":{window},"t_end_ns":{},"class":"{class}","class_id":1,"belief":0.97,"plausibility":0.99,"uncertainty":0.01,"conflict":0.1,"rule":"improved","evidences":3,"masses":{{}},"alarm":"{alarm}"}}"#,
        window * 1000
    )
}

type Received = Arc<Mutex<Vec<(String, Vec<u8>, Option<Vec<u8>>)>>>;

/// Waits (bounded) until `pred` holds for what was received, nudging with `poke` meanwhile.
fn wait_for(
    got: &Received,
    mut poke: impl FnMut(),
    pred: impl Fn(&[(String, Vec<u8>, Option<Vec<u8>>)]) -> bool,
) {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        if pred(&got.lock().unwrap()) {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "watchdog: {} samples, none matched",
            got.lock().unwrap().len()
        );
        poke();
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn diagnostics_fleet_keys_tokens_and_the_state_query() {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let sub_session = listener_session(&endpoint);
    let got: Received = Arc::default();
    let sink = Arc::clone(&got);
    let _sub = sub_session
        .declare_subscriber("**")
        .callback(move |s| {
            sink.lock().unwrap().push((
                s.key_expr().to_string(),
                s.payload().to_bytes().into_owned(),
                s.attachment().map(|a| a.to_bytes().into_owned()),
            ));
        })
        .wait()
        .unwrap();
    let mut bridge = Bridge::open(BridgeConfig {
        connect: vec![endpoint.clone()],
        robot: "rover1".to_owned(),
        domain_id: 3,
        ..BridgeConfig::default()
    })
    .unwrap();
    let key = bridge.diagnostics_key().to_owned();
    assert_eq!(
        key,
        format!(
            "3/diagnostics/diagnostic_msgs::msg::dds_::DiagnosticArray_/{}",
            ros2::DIAGNOSTIC_ARRAY_TYPE_HASH
        )
    );
    // Until the subscription has reached the bridge, puts may go nowhere: publish until one arrives.
    wait_for(
        &got,
        || bridge.publish_diagnostics().unwrap(),
        |r| r.iter().any(|(k, ..)| *k == key),
    );
    bridge.on_verdict_line(&line(0, "normal", "ok")).unwrap();
    bridge
        .on_verdict_line(&line(1, "outer_0.014", "error"))
        .unwrap();
    wait_for(
        &got,
        || {},
        |r| {
            r.iter().any(|(k, p, _)| {
                *k == key
                    && DiagnosticArray::decode(p)
                        .is_ok_and(|a| a.status.len() == 1 && a.status[0].level == 2)
            })
        },
    );
    let r = got.lock().unwrap().clone();
    let (_, payload, attachment) = r
        .iter()
        .rev()
        .find(|(k, p, _)| *k == key && DiagnosticArray::decode(p).unwrap().status[0].level == 2)
        .unwrap();
    let a = DiagnosticArray::decode(payload).unwrap();
    assert_eq!(a.status[0].name, "robodiag: joint3");
    assert_eq!(a.status[0].hardware_id, "rover1/joint3");
    let attachment = attachment.as_ref().expect("an rmw_zenoh attachment");
    assert_eq!(attachment.len(), ros2::ATTACHMENT_LEN);
    assert_eq!(attachment[16], 16);
    // Sequence numbers increase by one per /diagnostics message.
    let seqs: Vec<i64> = r
        .iter()
        .filter(|(k, ..)| *k == key)
        .map(|(_, _, a)| i64::from_le_bytes(a.as_ref().unwrap()[..8].try_into().unwrap()))
        .collect();
    assert!(seqs.windows(2).all(|w| w[1] > w[0]), "{seqs:?}");
    // The fleet keys.
    let verdicts: Vec<_> = r
        .iter()
        .filter(|(k, ..)| k == "robodiag/rover1/joint3/verdict")
        .collect();
    assert_eq!(verdicts.len(), 2);
    let alarm = r
        .iter()
        .filter(|(k, ..)| k == "robodiag/rover1/joint3/alarm")
        .map(|(_, p, _)| serde_json::from_slice::<serde_json::Value>(p).unwrap())
        .find(|j| j["level"] == "error")
        .expect("an alarm change to error");
    assert_eq!(alarm["from"], "ok");
    assert_eq!(alarm["t_end_ns"], 1000);
    // The liveliness tokens a ROS 2 graph discovers.
    let tokens: Vec<String> = sub_session
        .liveliness()
        .get("@ros2_lv/3/**")
        .timeout(Duration::from_secs(10))
        .wait()
        .unwrap()
        .iter()
        .filter_map(|r| r.result().ok().map(|s| s.key_expr().to_string()))
        .collect();
    assert!(
        tokens.iter().any(|t| t.contains("/NN/%/%/robodiag_bridge")),
        "{tokens:?}"
    );
    assert!(
        tokens.iter().any(|t| t.contains("/MP/%/%/robodiag_bridge/%diagnostics/diagnostic_msgs::msg::dds_::DiagnosticArray_/RIHS01_")),
        "{tokens:?}"
    );
    // The state queryable.
    let replies: Vec<serde_json::Value> = sub_session
        .get("robodiag/rover1/state")
        .timeout(Duration::from_secs(10))
        .wait()
        .unwrap()
        .iter()
        .filter_map(|r| {
            r.result()
                .ok()
                .map(|s| serde_json::from_slice(&s.payload().to_bytes()).unwrap())
        })
        .collect();
    assert_eq!(replies.len(), 1, "{replies:?}");
    assert_eq!(replies[0]["sensors"]["joint3"]["level"], "error");
    assert_eq!(replies[0]["sensors"]["joint3"]["verdict"]["window"], 1);
    bridge.close().unwrap();
}
