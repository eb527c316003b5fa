//! Unit tests of the topology: the builder, the retry, services of a private prefix.

use super::*;
use std::time::Duration;

#[test]
fn builder_defaults_are_the_project_topology() {
    quiet_iceoryx_logs();
    let b = Topology::builder().run_id("1-a").create().unwrap();
    assert_eq!(b, Topology::new("1-a"));
    assert_eq!(
        b.config().unwrap().global.prefix,
        config().unwrap().global.prefix
    );
    assert_eq!(b.service_name("tick").unwrap().as_str(), "puma/1-a/tick");
    assert_eq!(b.node_name(Role::Plant), "puma-plant/1-a");
    assert!(!Topology::builder().create().unwrap().run_id().is_empty());
}

#[test]
fn builder_sets_prefix_and_namespace() {
    quiet_iceoryx_logs();
    let t = Topology::builder()
        .prefix(b"pumabench_")
        .namespace("pumabench/ipc")
        .run_id("7")
        .create()
        .unwrap();
    assert_eq!(t.run_id(), "7");
    assert_eq!(
        t.config().unwrap().global.prefix,
        config_with_prefix(b"pumabench_").unwrap().global.prefix
    );
    assert_ne!(
        t.config().unwrap().global.prefix,
        config().unwrap().global.prefix
    );
    assert_eq!(
        t.service_name("ping").unwrap().as_str(),
        "pumabench/ipc/7/ping"
    );
    assert!(Topology::builder().prefix(b"a/b").create().is_err());
    assert!(config_with_prefix(b"").is_err());
}

#[test]
fn retry_returns_the_last_error_of_any_type() {
    let mut n = 0;
    let r: Result<(), &str> = retry(Duration::from_millis(5), || {
        n += 1;
        Err("no")
    });
    assert_eq!(r, Err("no"));
    assert!(n >= 2);
    let mut k = 0;
    let r = retry(Duration::from_secs(1), || {
        k += 1;
        if k < 3 {
            Err(std::fmt::Error)
        } else {
            Ok(k)
        }
    });
    assert_eq!(r, Ok(3));
}

#[test]
fn services_of_a_private_prefix_are_created_and_opened() {
    quiet_iceoryx_logs();
    let t = Topology::builder()
        .prefix(b"pumatest_")
        .namespace("pumatest/topology")
        .run_id(&Topology::fresh_run_id())
        .create()
        .unwrap();
    let _ = scan_dead_nodes_with(&t.config().unwrap());
    let node = t.named_node("pumatest-creator").unwrap();
    let spec = PubSubSpec {
        max_publishers: 1,
        max_subscribers: 1,
        max_nodes: 2,
        history_size: 0,
        subscriber_max_buffer_size: 4,
        subscriber_max_borrowed_samples: 1,
        safe_overflow: true,
    };
    let events = EventSpec {
        max_notifiers: 1,
        max_listeners: 1,
        max_nodes: 2,
        event_id_max_value: None,
    };
    assert!(t
        .pubsub_service::<u64, Ipc>(&node, "data", &spec, Access::Open)
        .is_err());
    let created = t
        .pubsub_service::<u64, Ipc>(&node, "data", &spec, Access::Create)
        .unwrap();
    let wake = t
        .event_service(&node, "wake", &events, Access::Create)
        .unwrap();
    assert!(t
        .pubsub_service::<u64, Ipc>(&node, "data", &spec, Access::Create)
        .is_err());
    let other = t.named_node("pumatest-opener").unwrap();
    let opened = t
        .pubsub_service::<u64, Ipc>(&other, "data", &spec, Access::Open)
        .unwrap();
    let too_many = PubSubSpec {
        max_publishers: 2,
        ..spec
    };
    assert!(t
        .pubsub_service::<u64, Ipc>(&other, "data", &too_many, Access::Open)
        .is_err());
    let woken = t
        .event_service(&other, "wake", &events, Access::Open)
        .unwrap();

    let publisher = Topology::publisher(&created).unwrap();
    let subscriber = Topology::subscriber(&opened, 4).unwrap();
    let notifier = Topology::notifier(&wake).unwrap();
    let listener = Topology::listener(&woken).unwrap();
    publisher.send_copy(42u64).unwrap();
    notifier.notify().unwrap();
    let mut got = 0;
    listener
        .timed_wait(|_| got += 1, Duration::from_secs(1))
        .unwrap();
    assert_eq!(got, 1);
    let mut samples = Vec::new();
    assert!(drain(&subscriber, |v| samples.push(v)));
    assert_eq!(samples, [42]);
}
