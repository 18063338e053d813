//! The web view's server: what it refuses (other origins and hosts, garbage, oversized
//! messages, too many pages) and what it passes to the node.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use tungstenite::protocol::Role;
use tungstenite::{Message, WebSocket};

use super::*;
use crate::node::tests::world;
use crate::node::{MockClock, Node, NodeOptions};

fn config() -> WebConfig {
    WebConfig {
        enabled: true,
        address: "127.0.0.1:0".into(),
        ..Default::default()
    }
}

/// Sends a request head and returns the status line and the whole answer.
fn request(addr: SocketAddr, head: &str) -> (String, String, TcpStream) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    s.write_all(head.as_bytes()).unwrap();
    let mut buf = Vec::new();
    let mut byte = [0u8; 1];
    // Up to the end of the head for a 101; to the end for the rest (Connection: close).
    while let Ok(1) = s.read(&mut byte) {
        buf.push(byte[0]);
        if buf.ends_with(b"\r\n\r\n") && buf.starts_with(b"HTTP/1.1 101") {
            break;
        }
    }
    let text = String::from_utf8_lossy(&buf).to_string();
    let status = text.lines().next().unwrap_or_default().to_string();
    (status, text, s)
}

fn upgrade_head(addr: SocketAddr, host: &str, origin: Option<&str>) -> String {
    let _ = addr;
    let origin = origin
        .map(|o| format!("Origin: {o}\r\n"))
        .unwrap_or_default();
    format!(
        "GET /ws HTTP/1.1\r\nHost: {host}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n{origin}\r\n"
    )
}

/// A WebSocket client of `server`, from its own page's origin, past the hello.
fn client(addr: SocketAddr) -> WebSocket<TcpStream> {
    let host = format!("127.0.0.1:{}", addr.port());
    let (status, _, s) = request(
        addr,
        &upgrade_head(addr, &host, Some(&format!("http://{host}"))),
    );
    assert!(status.starts_with("HTTP/1.1 101"), "{status}");
    let mut ws = WebSocket::from_raw_socket(s, Role::Client, None);
    let hello = ws.read().unwrap();
    assert!(
        hello.to_text().unwrap().contains("\"kind\":\"hello\""),
        "{hello}"
    );
    ws
}

/// The next text message of `kind` (skipping frames and other texts).
fn next_text(ws: &mut WebSocket<TcpStream>, kind: &str) -> serde_json::Value {
    let until = Instant::now() + Duration::from_secs(10);
    while Instant::now() < until {
        if let Message::Text(t) = ws.read().unwrap() {
            let v: serde_json::Value = serde_json::from_str(t.as_str()).unwrap();
            if v["kind"] == kind {
                return v;
            }
        }
    }
    panic!("no {kind} message");
}

#[test]
fn web_accept_key_is_rfc_6455s_example() {
    assert_eq!(
        accept_key("dGhlIHNhbXBsZSBub25jZQ=="),
        "s3pPLMBiTxaQ9kYGzzhZRbK+xOo="
    );
}

#[test]
fn web_page_is_served_and_embeds_everything() {
    let server = WebServer::start(&config(), &Hello::default()).unwrap();
    let host = format!("127.0.0.1:{}", server.addr().port());
    let (status, text, _) = request(
        server.addr(),
        &format!("GET / HTTP/1.1\r\nHost: {host}\r\n\r\n"),
    );
    assert_eq!(status, "HTTP/1.1 200 OK");
    assert!(text.contains("<canvas"));
    // No CDN: nothing is loaded from another origin.
    assert!(
        !PAGE.contains("src=\"http"),
        "the page loads a script from elsewhere"
    );
    assert!(
        !PAGE.contains("href=\"http"),
        "the page loads a style from elsewhere"
    );
    let (status, _, _) = request(
        server.addr(),
        &format!("GET /nothing HTTP/1.1\r\nHost: {host}\r\n\r\n"),
    );
    assert_eq!(status, "HTTP/1.1 404 Not Found");
}

#[test]
fn web_another_host_name_is_refused_against_dns_rebinding() {
    let server = WebServer::start(&config(), &Hello::default()).unwrap();
    let port = server.addr().port();
    for host in [
        format!("evil.example:{port}"),
        "127.0.0.1:1".into(),
        String::new(),
    ] {
        let (status, _, _) = request(
            server.addr(),
            &format!("GET / HTTP/1.1\r\nHost: {host}\r\n\r\n"),
        );
        assert_eq!(status, "HTTP/1.1 403 Forbidden", "Host {host:?}");
    }
    let (status, _, _) = request(
        server.addr(),
        &format!("GET / HTTP/1.1\r\nHost: localhost:{port}\r\n\r\n"),
    );
    assert_eq!(status, "HTTP/1.1 200 OK");
}

#[test]
fn web_socket_from_another_origin_is_refused() {
    let server = WebServer::start(&config(), &Hello::default()).unwrap();
    let addr = server.addr();
    let host = format!("127.0.0.1:{}", addr.port());
    for origin in [
        None,
        Some("http://evil.example".to_string()),
        Some(format!("https://{host}")),
        Some(format!("http://localhost:{}", addr.port())),
        Some("null".into()),
    ] {
        let (status, _, _) = request(addr, &upgrade_head(addr, &host, origin.as_deref()));
        assert_eq!(status, "HTTP/1.1 403 Forbidden", "Origin {origin:?}");
    }
    assert_eq!(server.clients(), 0);
    drop(client(addr));
}

#[test]
fn web_garbage_and_oversized_messages_are_rejected_and_counted() {
    let world = world();
    let sink = WebSink::create(&config(), &world).unwrap();
    let addr = sink.server().addr();
    let mut node = Node::new(world, MockClock::default(), NodeOptions::default());
    node.add_sink(Box::new(sink));
    let mut ws = client(addr);
    for bad in [
        "garbage",
        "{\"op\":\"launch\"}",
        "{\"op\":\"pump\",\"mode\":1,\"speed\":-3}",
        "{\"op\":\"pump\",\"mode\":1,\"speed\":1e39}",
        "{\"op\":\"pump\",\"mode\":7}",
        "{\"op\":\"iterations\",\"value\":0}",
        "{\"op\":\"iterations\",\"value\":-5}",
        "{\"op\":\"note\",\"pitch\":300,\"loudness\":1}",
        "{\"op\":\"note\",\"pitch\":60,\"loudness\":2}",
        "{\"op\":\"pause\",\"extra\":1}",
        // Malformed acknowledgements are refused as any command is.
        "{\"op\":\"ack\",\"received\":-1}",
        "{\"op\":\"ack\",\"received\":\"all\"}",
        "{\"op\":\"ack\"}",
    ] {
        ws.send(Message::text(bad)).unwrap();
        let r = next_text(&mut ws, "rejected");
        assert!(
            r["reason"].as_str().unwrap().starts_with("web"),
            "{bad}: {r}"
        );
    }
    ws.send(Message::binary(vec![1u8, 2, 3])).unwrap();
    next_text(&mut ws, "rejected");
    let until = Instant::now() + Duration::from_secs(10);
    while node.status().rejected_inputs < 14 && Instant::now() < until {
        node.poll_inputs();
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(node.status().rejected_inputs, 14);
    assert!(
        node.status()
            .rejected_by_reason
            .keys()
            .any(|k| k.starts_with("web/pump")),
        "{:?}",
        node.status().rejected_by_reason
    );
    // Larger than a command can be: refused and the connection closed.
    let _ = ws.send(Message::text("x".repeat(4 * MAX_MESSAGE_BYTES)));
    let until = Instant::now() + Duration::from_secs(10);
    while node.status().rejected_inputs < 15 && Instant::now() < until {
        node.poll_inputs();
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(node.status().rejected_inputs, 15);
    assert!(
        (0..100).any(|_| {
            std::thread::sleep(Duration::from_millis(20));
            ws.read().is_err()
        }),
        "an oversized message ends the connection"
    );
}

#[test]
fn web_controls_become_the_nodes_inputs_and_frames_reach_the_page() {
    let world = world();
    let n = world.len();
    let sink = WebSink::create(&config(), &world).unwrap();
    let addr = sink.server().addr();
    let mut node = Node::new(world, MockClock::default(), NodeOptions::default());
    node.add_sink(Box::new(sink));
    let mut ws = client(addr);
    node.step();
    let until = Instant::now() + Duration::from_secs(10);
    let frame = loop {
        assert!(Instant::now() < until, "no frame");
        if let Message::Binary(b) = ws.read().unwrap() {
            break b;
        }
    };
    assert_eq!(&frame[..4], FRAME_MAGIC);
    let count = u32::from_le_bytes(frame[4..8].try_into().unwrap()) as usize;
    assert_eq!(count, n);
    assert_eq!(frame.len(), FRAME_HEADER + PARTICLE_BYTES * n);
    ws.send(Message::text("{\"op\":\"pause\"}")).unwrap();
    ws.send(Message::text(
        "{\"op\":\"pump\",\"mode\":1,\"speed\":2.5,\"jitter\":0}",
    ))
    .unwrap();
    ws.send(Message::text("{\"op\":\"iterations\",\"value\":3}"))
        .unwrap();
    let until = Instant::now() + Duration::from_secs(10);
    while node.world().pump().speed != 2.5 && Instant::now() < until {
        node.poll_inputs();
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(node.status().paused);
    assert_eq!(node.status().pump_mode, PumpMode::Manual);
    assert_eq!(node.world().pump().speed, 2.5);
    assert_eq!(node.world().params().solver.iterations, 3);
    assert_eq!(node.status().rejected_inputs, 0);
    // The page learns that the node paused, though no step publishes.
    let until = Instant::now() + Duration::from_secs(10);
    loop {
        node.poll_inputs();
        let d = next_text(&mut ws, "diag");
        if d["paused"] == true && d["pump_mode"] == "manual" {
            break;
        }
        assert!(Instant::now() < until, "the page never saw the pause");
    }
}

#[test]
fn web_more_pages_than_max_clients_are_refused() {
    let server = WebServer::start(
        &WebConfig {
            max_clients: 1,
            ..config()
        },
        &Hello::default(),
    )
    .unwrap();
    let addr = server.addr();
    let first = client(addr);
    let host = format!("127.0.0.1:{}", addr.port());
    let (status, _, _) = request(
        addr,
        &upgrade_head(addr, &host, Some(&format!("http://{host}"))),
    );
    assert_eq!(status, "HTTP/1.1 503 Service Unavailable");
    drop(first);
    let until = Instant::now() + Duration::from_secs(10);
    while server.clients() > 0 && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(10));
    }
    drop(client(addr));
}

#[test]
fn web_a_huge_request_head_is_refused() {
    let server = WebServer::start(&config(), &Hello::default()).unwrap();
    let long = "a".repeat(2 * MAX_HEAD_BYTES);
    let mut s = TcpStream::connect(server.addr()).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let _ = s.write_all(format!("GET / HTTP/1.1\r\nX: {long}\r\n\r\n").as_bytes());
    let mut buf = [0u8; 64];
    let n = s.read(&mut buf).unwrap_or(0);
    assert!(
        String::from_utf8_lossy(&buf[..n]).starts_with("HTTP/1.1 431"),
        "{}",
        String::from_utf8_lossy(&buf[..n])
    );
}

#[test]
fn web_a_remote_address_needs_allow_remote() {
    let e = WebServer::start(
        &WebConfig {
            address: "0.0.0.0:0".into(),
            ..config()
        },
        &Hello::default(),
    )
    .err()
    .unwrap();
    assert!(matches!(e, WebError::Remote(_)), "{e}");
    assert!(e.to_string().contains("--web-allow-remote"));
    let e = WebServer::start(
        &WebConfig {
            address: "localhost".into(),
            ..config()
        },
        &Hello::default(),
    )
    .err()
    .unwrap();
    assert!(matches!(e, WebError::Address(_)), "{e}");
}

#[test]
fn web_commands_parse_as_the_ros_inputs() {
    assert_eq!(parse_command("{\"op\":\"step\"}"), Ok(Input::Step));
    assert_eq!(
        parse_command("{\"op\":\"note\",\"pitch\":-1,\"loudness\":0.5}"),
        Ok(Input::Note {
            pitch: None,
            loudness: 0.5,
            duration: 0.0
        })
    );
    assert_eq!(
        parse_command("{\"op\":\"pump\",\"mode\":0}"),
        Ok(Input::Music)
    );
    let long = format!(
        "{{\"op\":\"pause\",\"x\":\"{}\"}}",
        "a".repeat(MAX_MESSAGE_BYTES)
    );
    assert!(
        parse_command(&long)
            .unwrap_err()
            .reason
            .contains("oversized")
    );
    assert!(parse_command("").unwrap_err().reason.contains("malformed"));
    // An acknowledgement is the page's flow control: the client thread takes it, and it
    // is never an input for the node.
    assert_eq!(
        read_command("{\"op\":\"ack\",\"received\":7}"),
        Ok(Command::Ack { received: 7 })
    );
    assert!(read_command("{\"op\":\"ack\",\"received\":-7}").is_err());
    assert_eq!(read_command("{\"op\":\"step\"}"), Ok(Command::Step {}));
    assert!(
        parse_command("{\"op\":\"ack\",\"received\":7}")
            .unwrap_err()
            .reason
            .contains("flow control")
    );
}

#[test]
fn web_pages_that_never_read_never_block_a_step() {
    let world = world();
    let sink = WebSink::create(
        &WebConfig {
            rate_hz: 240.0,
            ..config()
        },
        &world,
    )
    .unwrap();
    let addr = sink.server().addr();
    let mut node = Node::new(world, MockClock::default(), NodeOptions::default());
    node.add_sink(Box::new(sink));
    // Three pages past their handshake that never read a byte: their sockets fill up.
    let host = format!("127.0.0.1:{}", addr.port());
    let stalled: Vec<_> = (0..3)
        .map(|_| {
            let (status, _, s) = request(
                addr,
                &upgrade_head(addr, &host, Some(&format!("http://{host}"))),
            );
            assert!(status.starts_with("HTTP/1.1 101"), "{status}");
            s
        })
        .collect();
    let start = Instant::now();
    for _ in 0..300 {
        node.step();
        node.poll_inputs();
    }
    // Each step copies a frame into the slot and goes on: 300 steps of 27 particles take
    // milliseconds, not the seconds a blocked write would.
    assert!(
        start.elapsed() < Duration::from_secs(20),
        "{:?}",
        start.elapsed()
    );
    assert_eq!(node.status().steps_taken, 300);
    // Far more than the sockets hold: 200 frames of 1 MB each, offered to the stalled
    // pages; each offer replaces the last, none waits.
    let server = WebServer::start(&config(), &Hello::default()).unwrap();
    let a = server.addr();
    let h = format!("127.0.0.1:{}", a.port());
    let more: Vec<_> = (0..3)
        .map(|_| request(a, &upgrade_head(a, &h, Some(&format!("http://{h}")))).2)
        .collect();
    let start = Instant::now();
    for _ in 0..200 {
        server.offer_frame(vec![0u8; 1 << 20]);
    }
    assert!(
        start.elapsed() < Duration::from_secs(5),
        "{:?}",
        start.elapsed()
    );
    drop(more);
    // And a page that reads still gets the newest frames.
    let mut ws = client(addr);
    node.step();
    let until = Instant::now() + Duration::from_secs(10);
    loop {
        assert!(Instant::now() < until, "no frame for the reading page");
        if let Message::Binary(b) = ws.read().unwrap() {
            // The newest at once (the slot's, step 300), then the next.
            let step = u64::from_le_bytes(b[8..16].try_into().unwrap());
            assert!(step >= 300, "an old frame: step {step}");
            if step == 301 {
                break;
            }
        }
    }
    drop(stalled);
}

/// The frames that reach `ws` within `quiet` of each other, by the id in their first
/// eight bytes.
fn frames_waiting(ws: &mut WebSocket<TcpStream>, quiet: Duration) -> Vec<u64> {
    ws.get_mut().set_read_timeout(Some(quiet)).unwrap();
    let mut ids = Vec::new();
    while let Ok(m) = ws.read() {
        if let Message::Binary(b) = m {
            ids.push(u64::from_le_bytes(b[..8].try_into().unwrap()));
        }
    }
    ids
}

/// Tells the server that `ws` has handled `received` messages, as the page does.
fn ack(ws: &mut WebSocket<TcpStream>, received: usize) {
    let text = format!("{{\"op\":\"ack\",\"received\":{received}}}");
    ws.send(Message::text(text)).unwrap();
}

/// Offers `n` numbered 1 KB frames, a millisecond apart, to `server`.
fn offer_numbered(server: &WebServer, n: u64) {
    for k in 0..n {
        let mut f = vec![0u8; 1024];
        f[..8].copy_from_slice(&k.to_le_bytes());
        server.offer_frame(f);
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Lets the server take what `page` sent, offers `n` numbered frames while the page
/// reads nothing, and returns what reached it: some frames, fewer than a window.
fn offered_then_waiting(server: &WebServer, page: &mut WebSocket<TcpStream>, n: u64) -> Vec<u64> {
    std::thread::sleep(Duration::from_millis(200));
    offer_numbered(server, n);
    let in_flight = frames_waiting(page, Duration::from_millis(500));
    assert!(
        !in_flight.is_empty() && in_flight.len() < WINDOW as usize,
        "{} frames in flight to a page that acknowledges, window {WINDOW}: {in_flight:?}",
        in_flight.len()
    );
    in_flight
}

#[test]
fn web_a_page_that_acknowledges_is_never_more_than_a_window_behind() {
    // A page whose main thread is busy (a software-drawn canvas, a microphone's pitch
    // tracking) takes messages more slowly than the sockets do. Here neither page reads
    // while 500 frames are offered; what reaches each afterwards is what was in flight.
    let plain_server = WebServer::start(&config(), &Hello::default()).unwrap();
    let mut plain = client(plain_server.addr());
    offer_numbered(&plain_server, 500);
    let backlog = frames_waiting(&mut plain, Duration::from_millis(500));
    // Without acknowledgements the sockets' buffers hold far more than a window: a page
    // would show frames this many behind.
    assert!(
        backlog.len() > 4 * WINDOW as usize,
        "only {} frames in flight to a page that does not acknowledge",
        backlog.len()
    );

    let server = WebServer::start(&config(), &Hello::default()).unwrap();
    let mut page = client(server.addr());
    // The hello was message 1.
    ack(&mut page, 1);
    let in_flight = offered_then_waiting(&server, &mut page, 500);
    assert_eq!(server.frames_sent() as usize, in_flight.len());
    // Acknowledged, the next frame is the newest offered, not the next of the backlog.
    ack(&mut page, 1 + in_flight.len());
    let next = frames_waiting(&mut page, Duration::from_millis(500));
    assert_eq!(next, [499], "after {in_flight:?}");
    // An acknowledgement of more than was sent is taken as all of it, no more: the
    // window still holds.
    ack(&mut page, 1_000_000);
    offered_then_waiting(&server, &mut page, 100);
}
