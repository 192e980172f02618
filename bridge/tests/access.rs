//! The access contract of docs/ACCESS.md, held against a running `laptrace serve` over real
//! HTTP: every route of its tables × every credential, bound to loopback and bound beyond
//! it, then the host allowlist, the WebSocket origin check and message cap, the security
//! headers, and names with hidden characters.
//!
//! Beyond loopback the bridge runs in a network namespace the test makes (a veth pair, as
//! root), and the test talks only to the namespace's address; where namespaces are not
//! allowed it binds this machine's first non-loopback address instead and says so.

mod common;

use std::process::Command;
use std::time::Duration;

use common::{addr_of, parse_response, request_head, temp_dir, Bridge, HttpResponse};
use futures_util::{SinkExt, StreamExt};
use serde_json::{json, Value};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message as WsMessage;

const COLUMNS: [&str; 6] = [
    "none",
    "lab cookie",
    "lab bearer",
    "right share",
    "other share",
    "revoked share",
];

/// One row of a table: `METHOD PATH` and the six expected statuses.
#[derive(Debug, Clone)]
struct Row {
    method: String,
    path: String,
    expected: [u16; 6],
    line: usize,
}

/// The table under the heading `heading` in docs/ACCESS.md.
fn table(heading: &str) -> Vec<Row> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/ACCESS.md");
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut lines = text.lines().enumerate();
    lines
        .by_ref()
        .find(|(_, l)| l.trim() == heading)
        .unwrap_or_else(|| panic!("{path}: no heading {heading:?}"));
    let mut rows = Vec::new();
    let mut started = false;
    for (n, line) in lines {
        let line = line.trim();
        if !line.starts_with('|') {
            if started {
                break;
            }
            continue;
        }
        started = true;
        let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        if cells[0] == "route" {
            assert_eq!(&cells[1..], COLUMNS, "{path}:{}: the columns", n + 1);
            continue;
        }
        if cells[0].starts_with("---") {
            continue;
        }
        let route = cells[0].trim_matches('`');
        let (method, path_template) = route
            .split_once(' ')
            .unwrap_or_else(|| panic!("{path}:{}: route {route:?} is not `METHOD PATH`", n + 1));
        assert_eq!(
            cells.len(),
            7,
            "{path}:{}: six cells after the route",
            n + 1
        );
        let expected: Vec<u16> = cells[1..]
            .iter()
            .map(|c| {
                c.parse()
                    .unwrap_or_else(|_| panic!("{path}:{}: {c:?} is not a status", n + 1))
            })
            .collect();
        rows.push(Row {
            method: method.to_owned(),
            path: path_template.to_owned(),
            expected: expected.try_into().unwrap(),
            line: n + 1,
        });
    }
    assert!(
        rows.len() > 20,
        "{path}: {heading} has only {} rows",
        rows.len()
    );
    rows
}

/// One HTTP/1.1 request to `addr` (`host:port`); a `101` answer returns after its head.
async fn send(
    addr: &str,
    method: &str,
    path: &str,
    headers: &[(&str, String)],
    body: &[u8],
) -> HttpResponse {
    let mut stream = tokio::time::timeout(Duration::from_secs(5), TcpStream::connect(addr))
        .await
        .unwrap_or_else(|_| panic!("connecting to {addr} timed out"))
        .unwrap_or_else(|e| panic!("connecting to {addr}: {e}"));
    // `Connection: Upgrade` of a WebSocket upgrade replaces the usual `close`.
    let request = request_head(addr, method, path, headers, body);
    stream.write_all(request.as_bytes()).await.unwrap();
    stream.write_all(body).await.unwrap();
    let mut bytes = Vec::new();
    let mut buf = [0u8; 16 * 1024];
    let deadline = tokio::time::Instant::now() + Duration::from_secs(60);
    loop {
        let n = match tokio::time::timeout_at(deadline, stream.read(&mut buf)).await {
            Ok(Ok(n)) => n,
            Ok(Err(_)) => 0,
            Err(_) => panic!("{method} {path}: no answer within 60 s"),
        };
        if n == 0 {
            break;
        }
        bytes.extend_from_slice(&buf[..n]);
        // A kept-alive answer (a refused upgrade) ends where its Content-Length says.
        if let Some(split) = bytes.windows(4).position(|w| w == b"\r\n\r\n") {
            let head = String::from_utf8_lossy(&bytes[..split]).to_ascii_lowercase();
            let length = head
                .lines()
                .find_map(|l| l.strip_prefix("content-length:"))
                .and_then(|v| v.trim().parse::<usize>().ok());
            if head.starts_with("http/1.1 101")
                || length.is_some_and(|n| bytes.len() >= split + 4 + n)
            {
                break;
            }
        }
    }
    parse_response(&bytes, &format!("{method} {path}: "))
}

/// What the test made on one bridge: two recorded sessions and their share links.
struct World {
    addr: String,
    beyond: bool,
    lab_token: String,
    a: String,
    b: String,
    trainee_a: String,
    share_a: String,
    share_b: String,
    revoked_a: String,
    never_issued: String,
}

impl World {
    fn bearer(&self) -> Vec<(&'static str, String)> {
        vec![("Authorization", format!("Bearer {}", self.lab_token))]
    }

    /// A fresh sign-in's cookie (on loopback there is none to get: a made-up one).
    async fn cookie(&self) -> String {
        let answer = send(
            &self.addr,
            "POST",
            "/api/login",
            &[("Content-Type", "application/json".into())],
            json!({ "token": self.lab_token }).to_string().as_bytes(),
        )
        .await;
        assert_eq!(answer.status, 204, "sign-in: {}", answer.text());
        match answer.header("set-cookie") {
            Some(set) => {
                assert!(
                    set.contains("HttpOnly")
                        && set.contains("SameSite=Strict")
                        && set.contains("Path=/")
                        && set.contains("Max-Age="),
                    "{set}"
                );
                set.split(';').next().unwrap().to_owned()
            }
            None => {
                assert!(!self.beyond, "beyond loopback a sign-in sets a cookie");
                "laptrace_lab=made-up".to_owned()
            }
        }
    }

    /// Records a short session (the simulator streams) and stops it; its id.
    async fn record(&self, trainee: &str) -> String {
        let start = send(
            &self.addr,
            "POST",
            "/api/sessions",
            &[
                self.bearer().remove(0),
                ("Content-Type", "application/json".into()),
            ],
            json!({ "trainee": trainee, "task": "peg transfer", "notes": "private note" })
                .to_string()
                .as_bytes(),
        )
        .await;
        assert_eq!(start.status, 201, "start: {}", start.text());
        let id = serde_json::from_slice::<Value>(&start.body).unwrap()["id"]
            .as_str()
            .unwrap()
            .to_owned();
        tokio::time::sleep(Duration::from_millis(1500)).await;
        let stop = send(
            &self.addr,
            "POST",
            &format!("/api/sessions/{id}/stop"),
            &self.bearer(),
            b"",
        )
        .await;
        assert_eq!(stop.status, 200, "stop: {}", stop.text());
        id
    }

    async fn share(&self, id: &str) -> String {
        let made = send(
            &self.addr,
            "POST",
            &format!("/api/sessions/{id}/shares"),
            &self.bearer(),
            b"",
        )
        .await;
        assert_eq!(made.status, 201, "share: {}", made.text());
        let v: Value = serde_json::from_slice(&made.body).unwrap();
        let token = v["token"].as_str().unwrap().to_owned();
        assert_eq!(v["url"], format!("/s/{token}"));
        assert_eq!(v["prefix"], token[..6]);
        token
    }

    async fn new(addr: String, beyond: bool, data_dir: &std::path::Path) -> Self {
        let lab_token = if beyond {
            std::fs::read_to_string(data_dir.join("lab-token"))
                .unwrap()
                .trim()
                .to_owned()
        } else {
            // There is no lab token on loopback; the lab columns send this one.
            "made-up-lab-token-made-up-lab-token-made-u".to_owned()
        };
        let mut world = Self {
            addr,
            beyond,
            lab_token,
            a: String::new(),
            b: String::new(),
            trainee_a: "Trainee A".into(),
            share_a: String::new(),
            share_b: String::new(),
            revoked_a: String::new(),
            never_issued: "N".repeat(43),
        };
        world.a = world.record("Trainee A").await;
        world.b = world.record("Trainee B").await;
        world.share_a = world.share(&world.a).await;
        world.share_b = world.share(&world.b).await;
        world.revoked_a = world.share(&world.a).await;
        let revoked = send(
            &world.addr,
            "DELETE",
            &format!("/api/shares/{}", world.revoked_a),
            &world.bearer(),
            b"",
        )
        .await;
        assert_eq!(revoked.status, 204, "revoke: {}", revoked.text());
        // The lab's list shows numbers and prefixes only, never a token.
        let list = send(
            &world.addr,
            "GET",
            &format!("/api/sessions/{}/shares", world.a),
            &world.bearer(),
            b"",
        )
        .await;
        assert_eq!(list.status, 200);
        let listed: Value = serde_json::from_slice(&list.body).unwrap();
        assert_eq!(listed.as_array().unwrap().len(), 1, "{listed}");
        assert_eq!(listed[0]["prefix"], world.share_a[..6]);
        assert!(listed[0]["id"].as_i64().unwrap() > 0);
        assert!(
            !list.text().contains(&world.share_a),
            "a listed token: {}",
            list.text()
        );
        // Both assessed before the table is walked (the first GET computes it).
        for id in [&world.a, &world.b] {
            let a = send(
                &world.addr,
                "GET",
                &format!("/api/sessions/{id}/assessment"),
                &world.bearer(),
                b"",
            )
            .await;
            assert_eq!(a.status, 200, "assessment: {}", a.text());
        }
        world
    }

    /// The request of `row` in `column`: path, headers, body.
    async fn request(
        &self,
        row: &Row,
        column: usize,
    ) -> (String, Vec<(&'static str, String)>, Vec<u8>) {
        let share_route = row.path.contains("{token}");
        let token = match column {
            3 => &self.share_a,
            4 => &self.share_b,
            5 => &self.revoked_a,
            _ => &self.never_issued,
        };
        let path = row
            .path
            .replace("{token}", token)
            .replace("{id}", &self.a)
            .replace("{gone}", &"0".repeat(32))
            .replace("{share}", "987654321")
            .replace("{trainee}", &self.trainee_a.replace(' ', "%20"));
        let mut headers = Vec::new();
        match column {
            1 => headers.push(("Cookie", self.cookie().await)),
            2 => headers.extend(self.bearer()),
            3..=5 if !share_route => headers.push(("Authorization", format!("Bearer {token}"))),
            _ => {}
        }
        if row.path.starts_with("/ws") {
            headers.extend([
                ("Upgrade", "websocket".to_owned()),
                ("Connection", "Upgrade".to_owned()),
                ("Sec-WebSocket-Key", "dGhlIHNhbXBsZSBub25jZQ==".to_owned()),
                ("Sec-WebSocket-Version", "13".to_owned()),
            ]);
        }
        let body = match (row.method.as_str(), row.path.as_str()) {
            ("POST", "/api/sessions") => {
                headers.push(("Content-Type", "application/json".into()));
                br#"{"trainee": 5}"#.to_vec()
            }
            ("POST", "/api/login") => {
                headers.push(("Content-Type", "application/json".into()));
                json!({ "token": "W".repeat(43) }).to_string().into_bytes()
            }
            _ => Vec::new(),
        };
        (path, headers, body)
    }
}

/// Walks `rows` on `world`; returns (cells checked, cells wrong) and prints each wrong one.
async fn walk(world: &World, rows: &[Row]) -> (usize, Vec<String>) {
    let mut checked = 0;
    let mut wrong = Vec::new();
    for row in rows {
        for (column, &expected) in row.expected.iter().enumerate() {
            let (path, headers, body) = world.request(row, column).await;
            let answer = send(&world.addr, &row.method, &path, &headers, &body).await;
            checked += 1;
            let cell = format!(
                "docs/ACCESS.md:{} `{} {}` × {}",
                row.line, row.method, row.path, COLUMNS[column]
            );
            if answer.status != expected {
                wrong.push(format!(
                    "{cell}: expected {expected}, got {} ({})",
                    answer.status,
                    answer.text().chars().take(200).collect::<String>()
                ));
                continue;
            }
            // A share token's answer names no session but its own.
            if row.path.contains("{token}") && (200..300).contains(&answer.status) {
                let other = match column {
                    3 => &world.b,
                    4 => &world.a,
                    _ => continue,
                };
                let text = answer.text();
                if text.contains(other.as_str()) || text.contains("private note") {
                    wrong.push(format!(
                        "{cell}: the answer shows another session or the notes"
                    ));
                }
            }
            if row.path == "/api/health" {
                let details = answer.text().contains("data_dir");
                let lab = !world.beyond || matches!(column, 1 | 2);
                if details != lab {
                    wrong.push(format!(
                        "{cell}: health details {details}, lab {lab}: {}",
                        answer.text()
                    ));
                }
            }
            if (200..300).contains(&answer.status)
                && row.method == "GET"
                && answer.header("x-content-type-options") != Some("nosniff")
            {
                wrong.push(format!("{cell}: no nosniff"));
            }
        }
    }
    (checked, wrong)
}

/// A network namespace with a veth pair to it: `(namespace, host side address, its address)`.
struct Namespace {
    name: String,
    host_if: String,
}

impl Namespace {
    fn make() -> Result<(Self, String), String> {
        let pid = std::process::id();
        let name = format!("lt-access-{pid}");
        let host_if = format!("lta{}", pid % 100_000);
        let ns_if = format!("ltb{}", pid % 100_000);
        let subnet = pid % 250 + 1;
        let (host_ip, ns_ip) = (format!("10.213.{subnet}.1"), format!("10.213.{subnet}.2"));
        let run = |args: &[&str]| -> Result<(), String> {
            let out = Command::new("ip")
                .args(args)
                .output()
                .map_err(|e| format!("ip {}: {e}", args.join(" ")))?;
            if out.status.success() {
                Ok(())
            } else {
                Err(format!(
                    "ip {}: {}",
                    args.join(" "),
                    String::from_utf8_lossy(&out.stderr).trim()
                ))
            }
        };
        run(&["netns", "add", &name])?;
        let ns = Self {
            name: name.clone(),
            host_if: host_if.clone(),
        };
        run(&[
            "link", "add", &host_if, "type", "veth", "peer", "name", &ns_if,
        ])?;
        run(&["link", "set", &ns_if, "netns", &name])?;
        run(&["addr", "add", &format!("{host_ip}/30"), "dev", &host_if])?;
        run(&["link", "set", &host_if, "up"])?;
        run(&[
            "netns",
            "exec",
            &name,
            "ip",
            "addr",
            "add",
            &format!("{ns_ip}/30"),
            "dev",
            &ns_if,
        ])?;
        run(&["netns", "exec", &name, "ip", "link", "set", &ns_if, "up"])?;
        run(&["netns", "exec", &name, "ip", "link", "set", "lo", "up"])?;
        Ok((ns, ns_ip))
    }
}

impl Drop for Namespace {
    fn drop(&mut self) {
        let _ = Command::new("ip")
            .args(["link", "del", &self.host_if])
            .output();
        let _ = Command::new("ip")
            .args(["netns", "del", &self.name])
            .output();
    }
}

/// This machine's first non-loopback IPv4 address (`ip -4 -o addr`), for where namespaces
/// are not allowed.
fn first_non_loopback_address() -> Option<String> {
    let out = Command::new("ip")
        .args(["-4", "-o", "addr", "show", "up"])
        .output()
        .ok()?;
    String::from_utf8_lossy(&out.stdout).lines().find_map(|l| {
        let addr = l.split_whitespace().skip_while(|w| *w != "inet").nth(1)?;
        let ip = addr.split('/').next()?;
        (!ip.starts_with("127.")).then(|| ip.to_owned())
    })
}

fn report(mode: &str, checked: usize, wrong: &[String]) {
    println!(
        "route matrix, {mode}: {checked} cells checked, {} as documented, {} wrong",
        checked - wrong.len(),
        wrong.len()
    );
    assert!(
        wrong.is_empty(),
        "{mode}: cells that differ from docs/ACCESS.md:\n{}",
        wrong.join("\n")
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn route_matrix_on_loopback() {
    let dir = temp_dir("access-loopback");
    let data = dir.join("data");
    let bridge = Bridge::serve(&["--simulate", "--data-dir", data.to_str().unwrap()]);
    let addr = addr_of(&bridge.url);
    let world = World::new(addr, false, &data).await;
    let (checked, wrong) = walk(&world, &table("### Bound to loopback")).await;
    report("bound to loopback", checked, &wrong);
    // A name that is not this machine's is refused on loopback too (DNS rebinding).
    let rebound = send(
        &world.addr,
        "GET",
        "/api/sessions",
        &[("Host", "attacker.example:8080".into())],
        b"",
    )
    .await;
    assert_eq!(rebound.status, 421, "{}", rebound.text());
    assert!(
        rebound.text().contains("--allow-host"),
        "{}",
        rebound.text()
    );
    drop(bridge);
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn route_matrix_beyond_loopback() {
    let dir = temp_dir("access-beyond");
    let data = dir.join("data");
    let data_arg = data.to_str().unwrap().to_owned();
    let namespace = Namespace::make();
    let (bridge, _ns) = match namespace {
        Ok((ns, ip)) => {
            println!("beyond loopback: in network namespace {} at {ip}", ns.name);
            let wrapper = ["ip", "netns", "exec", ns.name.as_str()];
            let bridge = Bridge::serve_wrapped(
                &wrapper,
                &format!("{ip}:0"),
                &["--simulate", "--data-dir", &data_arg],
            );
            (bridge, Some(ns))
        }
        Err(why) => {
            let ip = first_non_loopback_address().unwrap_or_else(|| "0.0.0.0".into());
            println!("beyond loopback: no network namespace ({why}); binding {ip} on this machine instead");
            (
                Bridge::serve_on(&format!("{ip}:0"), &["--simulate", "--data-dir", &data_arg]),
                None,
            )
        }
    };
    let addr = addr_of(&bridge.url);
    assert!(!addr.starts_with("127."), "{addr}");
    let world = World::new(addr.clone(), true, &data).await;
    let (checked, wrong) = walk(&world, &table("### Bound beyond loopback")).await;
    report("bound beyond loopback", checked, &wrong);

    // The Host allowlist: the bound address passes, another name is refused.
    let rebound = send(
        &addr,
        "GET",
        "/",
        &[("Host", "attacker.example".into())],
        b"",
    )
    .await;
    assert_eq!(rebound.status, 421, "{}", rebound.text());
    // A signed-out cookie opens nothing.
    let cookie = world.cookie().await;
    let out = send(
        &addr,
        "POST",
        "/api/logout",
        &[("Cookie", cookie.clone())],
        b"",
    )
    .await;
    assert_eq!(out.status, 204);
    assert!(out.header("set-cookie").unwrap().contains("Max-Age=0"));
    let after = send(&addr, "GET", "/api/sessions", &[("Cookie", cookie)], b"").await;
    assert_eq!(after.status, 401, "{}", after.text());
    // The form signs in and sends the browser to the page.
    let form = send(
        &addr,
        "POST",
        "/api/login",
        &[("Content-Type", "application/x-www-form-urlencoded".into())],
        format!("token={}", world.lab_token).as_bytes(),
    )
    .await;
    assert_eq!(form.status, 303, "{}", form.text());
    assert_eq!(form.header("location"), Some("/"));
    assert!(form
        .header("set-cookie")
        .unwrap()
        .starts_with("laptrace_lab="));

    // WebSocket: the cookie opens it from the bridge's own page; another origin is refused.
    let cookie = world.cookie().await;
    let upgrade = |origin: String| {
        let mut h = vec![
            ("Cookie", cookie.clone()),
            ("Upgrade", "websocket".to_owned()),
            ("Connection", "Upgrade".to_owned()),
            ("Sec-WebSocket-Key", "dGhlIHNhbXBsZSBub25jZQ==".to_owned()),
            ("Sec-WebSocket-Version", "13".to_owned()),
        ];
        h.push(("Origin", origin));
        h
    };
    let own = send(&addr, "GET", "/ws", &upgrade(format!("http://{addr}")), b"").await;
    assert_eq!(own.status, 101);
    let foreign = send(
        &addr,
        "GET",
        "/ws",
        &upgrade("http://attacker.example".into()),
        b"",
    )
    .await;
    assert_eq!(foreign.status, 403, "{}", foreign.text());
    assert!(
        foreign.text().contains("another site"),
        "{}",
        foreign.text()
    );
    // A cross-site write is refused even with the cookie.
    let write = send(
        &addr,
        "POST",
        &format!("/api/sessions/{}/shares", world.a),
        &[
            ("Cookie", cookie.clone()),
            ("Origin", "http://attacker.example".into()),
        ],
        b"",
    )
    .await;
    assert_eq!(write.status, 403, "{}", write.text());

    // An inbound message over 4 KiB closes the socket; a small one is fine.
    let stream = TcpStream::connect(&addr).await.unwrap();
    let request = tokio_tungstenite::tungstenite::client::IntoClientRequest::into_client_request(
        format!("ws://{addr}/ws"),
    )
    .unwrap();
    let mut request = request;
    request
        .headers_mut()
        .insert("Cookie", cookie.parse().unwrap());
    let (mut ws, _) = tokio_tungstenite::client_async(request, stream)
        .await
        .unwrap();
    ws.send(WsMessage::Binary(vec![0u8; 1024].into()))
        .await
        .unwrap();
    // The bridge may close before it has read it all: a failed send is the expected end too.
    let _ = ws
        .send(WsMessage::Binary(vec![0u8; 64 * 1024].into()))
        .await;
    let closed = tokio::time::timeout(Duration::from_secs(10), async {
        loop {
            match ws.next().await {
                None | Some(Err(_)) => return true,
                Some(Ok(WsMessage::Close(_))) => return true,
                Some(Ok(_)) => {}
            }
        }
    })
    .await
    .unwrap_or(false);
    assert!(closed, "a 64 KiB message did not close the socket");

    // Security headers on the page and on a share link's report.
    for path in ["/".to_owned(), format!("/s/{}/report", world.share_a)] {
        let page = send(&addr, "GET", &path, &[], b"").await;
        assert_eq!(page.status, 200, "{path}");
        let csp = page
            .header("content-security-policy")
            .unwrap_or_else(|| panic!("{path}: no CSP"));
        assert!(
            csp.contains("'wasm-unsafe-eval'") && csp.contains("frame-ancestors 'none'"),
            "{csp}"
        );
        assert_eq!(
            page.header("referrer-policy"),
            Some("no-referrer"),
            "{path}"
        );
        assert_eq!(
            page.header("x-content-type-options"),
            Some("nosniff"),
            "{path}"
        );
    }

    // Names and notes with hidden characters are refused with the field named.
    for (field, value) in [
        ("trainee", "Ann\u{202e}txt.exe"),
        ("notes", "a\u{0007}b"),
        ("task", "x\u{2066}y"),
    ] {
        let mut body = json!({ "trainee": "t" });
        body[field] = json!(value);
        let mut headers = world.bearer();
        headers.push(("Content-Type", "application/json".into()));
        let refused = send(
            &addr,
            "POST",
            "/api/sessions",
            &headers,
            body.to_string().as_bytes(),
        )
        .await;
        assert_eq!(refused.status, 400, "{field}: {}", refused.text());
        assert!(refused.text().contains(field), "{}", refused.text());
    }
    drop(bridge);
    let _ = std::fs::remove_dir_all(&dir);
}
