//! The request timeout and the concurrency limit, with a client that is slow
//! to send its body.

use std::time::Duration;

use reqwest::StatusCode;
use std::io::{Read, Write};
use std::net::TcpStream;

use crate::helpers::{eventually, settings, spawn_app_with};

/// Sends the headers of a POST and half of its body, and stops there.
/// (A blocking socket: tokio's io-util is not a feature of this crate, and
/// these writes are small.)
fn half_sent_request(addr: std::net::SocketAddr) -> TcpStream {
    let mut tcp = TcpStream::connect(addr).unwrap();
    let head = "POST /v1/act HTTP/1.1\r\nhost: test\r\ncontent-type: application/json\r\ncontent-length: 40\r\n\r\n";
    tcp.write_all(head.as_bytes()).unwrap();
    tcp.write_all(b"{\"state\": [0,").unwrap();
    tcp
}

#[tokio::test]
async fn a_request_over_the_timeout_is_408() {
    let app = spawn_app_with(bftq::server::Settings {
        request_timeout: Duration::from_secs(1),
        ..settings()
    })
    .await;
    let mut tcp = half_sent_request(app.addr);
    tcp.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let answer = tokio::task::spawn_blocking(move || {
        let mut answer = Vec::new();
        let _ = tcp.read_to_end(&mut answer);
        answer
    })
    .await
    .unwrap();
    let text = String::from_utf8_lossy(&answer);
    assert!(text.starts_with("HTTP/1.1 408"), "{text}");
    assert!(text.contains("\"code\":\"timeout\""), "{text}");
    app.stop().await;
}

#[tokio::test]
async fn requests_over_the_concurrency_limit_are_503() {
    let app = spawn_app_with(bftq::server::Settings {
        concurrency: 1,
        request_timeout: Duration::from_secs(30),
        ..settings()
    })
    .await;
    let slow = half_sent_request(app.addr);
    // Once the slow request holds the only slot, others are refused at once.
    let refused = eventually(Duration::from_secs(5), || async {
        app.get("/health").await.status == StatusCode::SERVICE_UNAVAILABLE
    })
    .await;
    assert!(refused, "a second request was not refused");
    app.get("/health")
        .await
        .assert_error(StatusCode::SERVICE_UNAVAILABLE, "overloaded");
    drop(slow);
    let freed = eventually(Duration::from_secs(5), || async {
        app.get("/health").await.status == StatusCode::OK
    })
    .await;
    assert!(freed, "the slot was not freed");
    app.stop().await;
}
