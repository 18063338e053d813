//! The DDS participant every part of Fountain uses ([`ros2::context`]: the node's, and the
//! note publisher's of `fountain notes`) keeps to 127.0.0.1 with the default node file:
//! each UDP socket it opens is bound to 127.0.0.1, or, for the two multicast listeners, to
//! the RTPS group address, so a datagram that arrives on another interface never reaches
//! it. (Where it sends is checked against a real Fast DDS peer in
//! tests/peers/test_ros2_node.py.) Linux: the sockets are read from /proc. nextest runs
//! each test in its own process, so the process's UDP sockets are this test's.

use std::collections::HashSet;
use std::net::Ipv4Addr;

use fountain::config::NodeConfig;
use fountain::transport::ros2;

/// (address, port) of every IPv4 UDP socket this process holds, and how many IPv6 ones.
fn udp_sockets() -> (Vec<(Ipv4Addr, u16)>, usize) {
    let inodes: HashSet<String> = std::fs::read_dir("/proc/self/fd")
        .unwrap()
        .filter_map(|e| std::fs::read_link(e.ok()?.path()).ok())
        .filter_map(|l| {
            let l = l.to_string_lossy();
            Some(l.strip_prefix("socket:[")?.strip_suffix(']')?.to_owned())
        })
        .collect();
    let ours = |table: &str| -> Vec<(String, String)> {
        std::fs::read_to_string(format!("/proc/self/net/{table}"))
            .unwrap()
            .lines()
            .skip(1)
            .filter_map(|line| {
                let cols: Vec<&str> = line.split_whitespace().collect();
                let (addr, port) = cols[1].split_once(':')?;
                inodes
                    .contains(cols[9])
                    .then(|| (addr.to_owned(), port.to_owned()))
            })
            .collect()
    };
    let v4 = ours("udp")
        .into_iter()
        .map(|(addr, port)| {
            // The kernel prints the address as a native-endian 32-bit integer.
            let a = u32::from_str_radix(&addr, 16).unwrap().to_ne_bytes();
            (Ipv4Addr::from(a), u16::from_str_radix(&port, 16).unwrap())
        })
        .collect();
    (v4, ours("udp6").len())
}

#[test]
fn the_participant_binds_127_0_0_1_and_the_group_only() {
    assert_eq!(
        udp_sockets(),
        (vec![], 0),
        "no UDP socket before the participant"
    );
    let mut config = NodeConfig::default();
    config.ros2.domain_id = Some(231);
    let (context, domain, _) = ros2::context(&config).unwrap();
    assert_eq!(domain, 231);

    let (v4, v6) = udp_sockets();
    assert_eq!(v6, 0);
    let group = Ipv4Addr::new(239, 255, 0, 1);
    let unicast: Vec<_> = v4.iter().filter(|(a, _)| *a != group).collect();
    // Two listeners (discovery and user traffic) and the sender, at least.
    assert!(unicast.len() >= 3, "{v4:?}");
    assert!(unicast.iter().all(|(a, _)| a.is_loopback()), "{v4:?}");
    // The listeners use the domain's RTPS ports (7400 + 250·domain ...).
    let base = 7400 + 250 * 231;
    assert!(
        v4.iter()
            .filter(|(_, p)| (base..base + 250).contains(p))
            .count()
            >= 2,
        "{v4:?}"
    );
    drop(context);
}
