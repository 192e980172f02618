//! The bridge's limits against hostile or careless clients, on the real binary over real
//! sockets: a client that sends no headers (or sends them a byte at a time) is closed after
//! the header-read timeout; past the connection cap the next connection gets 503 with
//! `Retry-After`; past the viewer cap the next WebSocket upgrade gets the same; and the
//! bridge answers normally again once they are gone.

mod common;

use std::time::{Duration, Instant};

use common::{addr_of, connect_ws, get, parse_response, Bridge};
use laptrace_bridge::http::server::Limits;
use laptrace_bridge::http::MAX_VIEWERS;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

/// Reads until the server closes; how long that took.
async fn time_to_close(stream: &mut TcpStream, limit: Duration) -> Duration {
    let t0 = Instant::now();
    let mut buf = [0u8; 256];
    loop {
        match tokio::time::timeout(limit.saturating_sub(t0.elapsed()), stream.read(&mut buf)).await
        {
            Err(_) => panic!("still open after {limit:?}"),
            Ok(Ok(0) | Err(_)) => return t0.elapsed(),
            Ok(Ok(_)) => {}
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn silent_and_slow_clients_are_closed_after_the_header_timeout() {
    let bridge = Bridge::serve(&[]);
    let addr = addr_of(&bridge.url);
    let timeout = Limits::default().header_read_timeout;
    let limit = timeout + Duration::from_secs(5);

    let mut silent = TcpStream::connect(&addr).await.unwrap();
    let slow_task = {
        let addr = addr.clone();
        tokio::spawn(async move {
            // Slowloris: a header line now and then, never the blank line that ends them.
            let mut slow = TcpStream::connect(&addr).await.unwrap();
            slow.write_all(b"GET / HTTP/1.1\r\nHost: x\r\n")
                .await
                .unwrap();
            let t0 = Instant::now();
            for i in 0.. {
                tokio::time::sleep(Duration::from_secs(1)).await;
                if slow
                    .write_all(format!("X-Slow-{i}: 1\r\n").as_bytes())
                    .await
                    .is_err()
                {
                    return t0.elapsed();
                }
                let mut buf = [0u8; 256];
                if let Ok(Ok(0) | Err(_)) =
                    tokio::time::timeout(Duration::from_millis(1), slow.read(&mut buf)).await
                {
                    return t0.elapsed();
                }
                assert!(
                    t0.elapsed() < limit,
                    "a slow client still open after {limit:?}"
                );
            }
            unreachable!()
        })
    };
    // A kept-alive connection that goes quiet after its first answer.
    let mut kept = TcpStream::connect(&addr).await.unwrap();
    kept.write_all(format!("GET /api/health HTTP/1.1\r\nHost: {addr}\r\n\r\n").as_bytes())
        .await
        .unwrap();

    let (silent_closed, kept_closed) = tokio::join!(
        time_to_close(&mut silent, limit),
        time_to_close(&mut kept, limit)
    );
    let slow_closed = slow_task.await.unwrap();
    eprintln!(
        "closed after: silent {silent_closed:?}, kept-alive idle {kept_closed:?}, slowloris {slow_closed:?} (timeout {timeout:?})"
    );
    for closed in [silent_closed, kept_closed, slow_closed] {
        assert!(closed + Duration::from_secs(1) >= timeout, "{closed:?}");
    }
    // And the bridge still answers.
    assert_eq!(get(&bridge.url, "/api/health").await.status, 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn past_the_connection_cap_the_next_gets_503_with_retry_after() {
    let bridge = Bridge::serve(&[]);
    let addr = addr_of(&bridge.url);
    let cap = Limits::default().max_connections;
    let mut idle = Vec::with_capacity(cap);
    for _ in 0..cap {
        idle.push(TcpStream::connect(&addr).await.unwrap());
    }
    // Accepted in order: give the bridge a moment to take them all.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let mut next = TcpStream::connect(&addr).await.unwrap();
    next.write_all(format!("GET /api/health HTTP/1.1\r\nHost: {addr}\r\n\r\n").as_bytes())
        .await
        .unwrap();
    let mut answer = Vec::new();
    tokio::time::timeout(Duration::from_secs(5), next.read_to_end(&mut answer))
        .await
        .expect("an answer within 5 s")
        .unwrap();
    let refused = parse_response(&answer, "the connection past the cap");
    assert_eq!(refused.status, 503, "{}", refused.text());
    assert_eq!(refused.header("retry-after"), Some("5"));
    assert!(
        refused.text().contains("too many connections"),
        "{}",
        refused.text()
    );

    drop(idle);
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert_eq!(get(&bridge.url, "/api/health").await.status, 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn past_the_viewer_cap_the_next_websocket_gets_503() {
    let bridge = Bridge::serve(&["--simulate"]);
    let mut viewers = Vec::with_capacity(MAX_VIEWERS);
    for _ in 0..MAX_VIEWERS {
        viewers.push(connect_ws(&bridge.url).await);
    }
    let addr = addr_of(&bridge.url);
    let stream = TcpStream::connect(&addr).await.unwrap();
    match tokio_tungstenite::client_async(format!("ws://{addr}/ws"), stream).await {
        Ok(_) => panic!("a WebSocket past the cap of {MAX_VIEWERS} was accepted"),
        Err(tokio_tungstenite::tungstenite::Error::Http(response)) => {
            assert_eq!(response.status().as_u16(), 503);
            assert_eq!(
                response.headers().get("retry-after").map(|v| v.as_bytes()),
                Some(&b"5"[..])
            );
        }
        Err(e) => panic!("expected a 503, got {e}"),
    }
    let health = get(&bridge.url, "/api/health").await.json();
    assert_eq!(health["clients"], MAX_VIEWERS);
    viewers.pop();
    // The freed place is taken again.
    let mut again = None;
    for _ in 0..50 {
        let stream = TcpStream::connect(&addr).await.unwrap();
        if let Ok((ws, _)) =
            tokio_tungstenite::client_async(format!("ws://{addr}/ws"), stream).await
        {
            again = Some(ws);
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert!(again.is_some(), "no place freed after a viewer left");
}
