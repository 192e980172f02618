//! Who may reach what (`docs/ACCESS.md` is the table, and `tests/access.rs` reads it):
//! the lab's sign-in (a session cookie, or the lab token as a bearer token for scripts), the
//! `Host` allowlist that defeats DNS rebinding, the `Origin` check of WebSocket upgrades and
//! writes, and the security headers of every answer.
//!
//! The model is a notebook server's on a shared network: beyond loopback every route needs
//! the lab's credential except the page and its files, a share link's page, report and API,
//! the sign-in itself and a health check that says nothing. On loopback the machine's own
//! users are trusted as today, and only the host and origin checks apply.

use std::net::IpAddr;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use axum::http::{header, HeaderMap, HeaderValue};

use crate::store::ids::{base64, RngError, Token};

/// The session cookie's name.
pub const COOKIE: &str = "laptrace_lab";

/// How long a sign-in lasts: a working day.
pub const SIGN_IN_TTL: Duration = Duration::from_secs(12 * 3600);

/// Sign-ins kept at once; past it the oldest is forgotten (its browser signs in again).
const MAX_SIGN_INS: usize = 256;

/// The lab's credential beyond loopback: its token, and the browsers signed in with it.
#[derive(Debug)]
pub struct Lab {
    token: Token,
    /// Random session ids and when each expires; looked through whole, each compared in
    /// constant time, so the answer's timing says nothing about any id.
    sign_ins: Mutex<Vec<(Token, Instant)>>,
    ttl: Duration,
    secure_cookie: bool,
}

impl Lab {
    /// The lab of `token`; `secure_cookie` marks the cookie `Secure` (behind a TLS proxy).
    pub fn new(token: Token, ttl: Duration, secure_cookie: bool) -> Self {
        Self {
            token,
            sign_ins: Mutex::new(Vec::new()),
            ttl,
            secure_cookie,
        }
    }

    /// Whether `given` is the lab token (constant time).
    pub fn is_token(&self, given: &str) -> bool {
        self.token.matches(given.trim())
    }

    /// A new sign-in: its `Set-Cookie` value.
    pub fn sign_in(&self) -> Result<String, RngError> {
        let id = Token::random()?;
        let now = Instant::now();
        let cookie = self.cookie(id.as_str(), self.ttl.as_secs());
        let mut sign_ins = self.sign_ins.lock().unwrap_or_else(|e| e.into_inner());
        sign_ins.retain(|(_, expires)| *expires > now);
        if sign_ins.len() >= MAX_SIGN_INS {
            sign_ins.remove(0);
        }
        sign_ins.push((id, now + self.ttl));
        Ok(cookie)
    }

    /// Forgets the sign-in `headers` carry; the `Set-Cookie` value that clears the cookie.
    pub fn sign_out(&self, headers: &HeaderMap) -> String {
        if let Some(id) = cookie_value(headers, COOKIE) {
            let mut sign_ins = self.sign_ins.lock().unwrap_or_else(|e| e.into_inner());
            sign_ins.retain(|(known, _)| !known.matches(&id));
        }
        self.cookie("", 0)
    }

    fn cookie(&self, value: &str, max_age_s: u64) -> String {
        let secure = if self.secure_cookie { "; Secure" } else { "" };
        format!("{COOKIE}={value}; HttpOnly; SameSite=Strict; Path=/; Max-Age={max_age_s}{secure}")
    }

    /// Whether the request carries the lab's credential: `Authorization: Bearer <lab token>`
    /// or a live sign-in cookie.
    pub fn admits(&self, headers: &HeaderMap) -> bool {
        let bearer = headers
            .get_all(header::AUTHORIZATION)
            .iter()
            .filter_map(|v| v.to_str().ok())
            .filter_map(|v| v.strip_prefix("Bearer "))
            .any(|t| self.is_token(t));
        bearer || cookie_value(headers, COOKIE).is_some_and(|id| self.signed_in(&id))
    }

    fn signed_in(&self, id: &str) -> bool {
        let now = Instant::now();
        let mut sign_ins = self.sign_ins.lock().unwrap_or_else(|e| e.into_inner());
        sign_ins.retain(|(_, expires)| *expires > now);
        // Every entry is compared, found or not.
        sign_ins
            .iter()
            .fold(false, |found, (known, _)| known.matches(id) | found)
    }
}

/// The value of cookie `name` among the request's `Cookie` headers (RFC 6265 §5.4).
fn cookie_value(headers: &HeaderMap, name: &str) -> Option<String> {
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|pair| pair.trim().split_once('='))
        .find(|(n, _)| *n == name)
        .map(|(_, v)| v.trim().to_owned())
}

/// The host names this bridge answers for: loopback names, the machine's name, its addresses
/// (the one it is bound to, or any of its own when bound to every address) and the names the
/// lab configured (`allow-host`). A page that DNS-rebinds its own name to this machine sends
/// its own name as `Host`, so it is refused.
#[derive(Debug, Clone)]
pub struct Hosts {
    names: Vec<String>,
    bound: IpAddr,
}

impl Hosts {
    /// The allowlist of a bridge bound to `bound`, with the configured `names`.
    pub fn new(bound: IpAddr, configured: &[String], machine_name: &str) -> Self {
        let mut names: Vec<String> = configured.iter().map(|n| normalise(n)).collect();
        let machine = normalise(machine_name);
        if !machine.is_empty() {
            names.push(format!("{machine}.local"));
            names.push(machine);
        }
        Self { names, bound }
    }

    /// Whether a `Host` header value (`name`, `name:port`, `[v6]:port`) is one of ours.
    pub fn allows(&self, host: &str) -> bool {
        let name = host_name_of(host);
        if name.is_empty() {
            return false;
        }
        if let Ok(ip) = name.parse::<IpAddr>() {
            return ip.is_loopback()
                || ip == self.bound
                || (self.bound.is_unspecified() && is_own_address(ip));
        }
        name == "localhost" || name.ends_with(".localhost") || self.names.contains(&name)
    }

    /// The names configured or found, for the refusal's sentence.
    pub fn names(&self) -> &[String] {
        &self.names
    }
}

fn normalise(name: &str) -> String {
    name.trim().trim_end_matches('.').to_ascii_lowercase()
}

/// The name part of a `Host` value, lower case, without a port or a final dot.
pub fn host_name_of(host: &str) -> String {
    let name = if let Some(rest) = host.strip_prefix('[') {
        rest.split(']').next().unwrap_or("")
    } else {
        host.rsplit_once(':').map_or(host, |(name, _port)| name)
    };
    normalise(name)
}

/// Whether `ip` is an address of this machine: only then can a socket be bound to it.
fn is_own_address(ip: IpAddr) -> bool {
    !ip.is_unspecified() && !ip.is_multicast() && std::net::UdpSocket::bind((ip, 0)).is_ok()
}

/// Whether the request's `Origin` (when it has one) is this bridge itself: its host and port
/// are the request's `Host`. Browsers always send it on WebSocket upgrades and writes, so a
/// page of another site is refused; scripts without one are judged by their credential.
///
/// Under `Referrer-Policy: no-referrer` (which every page here is served with) a browser
/// names the origin of a form's POST `null` (Fetch, "append a request `Origin` header").
/// Such a request is this bridge's own when the browser's `Sec-Fetch-Site` (a header no
/// page can set: W3C "Fetch Metadata Request Headers", §2.4) says `same-origin`; a
/// sandboxed frame of another site says `cross-site`.
pub fn origin_is_own(headers: &HeaderMap) -> Result<(), String> {
    let Some(origin) = headers.get(header::ORIGIN) else {
        return Ok(());
    };
    let origin = origin.to_str().unwrap_or("");
    let same_origin_fetch = headers
        .get("sec-fetch-site")
        .is_some_and(|v| v.as_bytes() == b"same-origin");
    if origin == "null" && same_origin_fetch {
        return Ok(());
    }
    let host = headers
        .get(header::HOST)
        .and_then(|h| h.to_str().ok())
        .unwrap_or("-");
    let origin_host = origin
        .strip_prefix("http://")
        .or_else(|| origin.strip_prefix("https://"))
        .unwrap_or("");
    if !origin_host.is_empty() && origin_host.eq_ignore_ascii_case(host) {
        Ok(())
    } else {
        Err(format!(
            "a request from another site ({origin}) is refused; use the page this bridge serves at http://{host}/"
        ))
    }
}

/// The `Content-Security-Policy` of every answer: scripts only from this bridge (the page's
/// one inline module script by its hash), WebAssembly compiled (`'wasm-unsafe-eval'`, CSP
/// Level 3), no framing, no plugins, no `<base>`, forms only to this bridge. Styles may be
/// inline: the page and the report carry their own stylesheet and SVG style attributes.
pub fn content_security_policy(index_html: &[u8]) -> String {
    let scripts: String = inline_scripts(index_html)
        .iter()
        .map(|body| {
            use sha2::Digest as _;
            format!(" 'sha256-{}'", base64(&sha2::Sha256::digest(body)))
        })
        .collect();
    format!(
        "default-src 'self'; script-src 'self' 'wasm-unsafe-eval'{scripts}; style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'"
    )
}

/// The bodies of the `<script>` elements without `src` (what a CSP hash covers: the text
/// between the tags, CSP Level 3 §8.4).
fn inline_scripts(html: &[u8]) -> Vec<&[u8]> {
    let mut out = Vec::new();
    let mut rest = html;
    while let Some(start) = find(rest, b"<script") {
        let after = &rest[start..];
        let Some(open_end) = find(after, b">") else {
            break;
        };
        let tag = &after[..open_end];
        let body = &after[open_end + 1..];
        let Some(close) = find(body, b"</script>") else {
            break;
        };
        if find(tag, b"src=").is_none() {
            out.push(&body[..close]);
        }
        rest = &body[close..];
    }
    out
}

fn find(haystack: &[u8], needle: &[u8]) -> Option<usize> {
    haystack.windows(needle.len()).position(|w| w == needle)
}

/// The headers every answer gets besides the CSP: no MIME sniffing, no `Referer` (a share
/// page's token would leak in it to any link it follows), no framing for older browsers.
pub const FIXED_HEADERS: [(header::HeaderName, HeaderValue); 3] = [
    (
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    ),
    (
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    ),
    (header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY")),
];

#[cfg(test)]
mod tests {
    use super::*;

    fn headers(pairs: &[(&str, &str)]) -> HeaderMap {
        let mut map = HeaderMap::new();
        for (name, value) in pairs {
            map.append(
                header::HeaderName::from_bytes(name.as_bytes()).unwrap(),
                HeaderValue::from_str(value).unwrap(),
            );
        }
        map
    }

    #[test]
    fn host_allowlist() {
        let hosts = Hosts::new(
            "0.0.0.0".parse().unwrap(),
            &["LapTrace.Hospital.Example.".into()],
            "labpc",
        );
        for ok in [
            "127.0.0.1:8080",
            "localhost",
            "app.localhost:1",
            "[::1]:80",
            "laptrace.hospital.example",
            "laptrace.hospital.example.:443",
            "LABPC:8080",
            "labpc.local",
        ] {
            assert!(hosts.allows(ok), "{ok}");
        }
        for bad in [
            "evil.example",
            "evil.example:8080",
            "labpc.evil.example",
            "localhost.evil.example",
            "203.0.113.9:8080",
            "",
            ":8080",
        ] {
            assert!(!hosts.allows(bad), "{bad}");
        }
        let bound = Hosts::new("192.0.2.7".parse().unwrap(), &[], "");
        assert!(bound.allows("192.0.2.7:8080"));
        assert!(!bound.allows("192.0.2.8:8080"));
    }

    #[test]
    fn origins() {
        assert!(origin_is_own(&headers(&[("host", "a:1")])).is_ok());
        assert!(origin_is_own(&headers(&[("host", "a:1"), ("origin", "http://a:1")])).is_ok());
        assert!(origin_is_own(&headers(&[("host", "a"), ("origin", "https://a")])).is_ok());
        for bad in ["http://evil:1", "null", "http://a:2", "ftp://a:1", ""] {
            let err = origin_is_own(&headers(&[("host", "a:1"), ("origin", bad)])).unwrap_err();
            assert!(err.contains("another site"), "{err}");
        }
        // A form's POST under no-referrer: its own when the browser says same-origin.
        let null = |site: &str| {
            origin_is_own(&headers(&[
                ("host", "a:1"),
                ("origin", "null"),
                ("sec-fetch-site", site),
            ]))
        };
        assert!(null("same-origin").is_ok());
        for site in ["cross-site", "same-site", "none"] {
            assert!(null(site).is_err(), "{site}");
        }
    }

    #[test]
    fn cookie_and_bearer() {
        let token = Token::random().unwrap();
        let lab = Lab::new(token.clone(), SIGN_IN_TTL, false);
        assert!(!lab.admits(&headers(&[])));
        let bearer = format!("Bearer {}", token.as_str());
        assert!(lab.admits(&headers(&[("authorization", &bearer)])));
        assert!(!lab.admits(&headers(&[("authorization", "Bearer nope")])));
        let set = lab.sign_in().unwrap();
        assert!(
            set.contains("HttpOnly; SameSite=Strict; Path=/; Max-Age=43200"),
            "{set}"
        );
        assert!(!set.contains("Secure"));
        let pair = set.split(';').next().unwrap();
        let with = headers(&[("cookie", &format!("other=1; {pair}"))]);
        assert!(lab.admits(&with));
        assert!(!lab.admits(&headers(&[("cookie", &format!("{COOKIE}=x"))])));
        assert!(lab.sign_out(&with).contains("Max-Age=0"));
        assert!(!lab.admits(&with), "signed out");
        let short = Lab::new(token, Duration::ZERO, true);
        let set = short.sign_in().unwrap();
        assert!(set.ends_with("; Secure"));
        let pair = set.split(';').next().unwrap();
        assert!(!short.admits(&headers(&[("cookie", pair)])), "expired");
    }

    #[test]
    fn csp_hashes_the_inline_script() {
        // "alert(1)" → its SHA-256 in base64 (as `openssl dgst -sha256 -binary | base64`).
        let csp = content_security_policy(
            b"<script src=\"/x.js\"></script><script type=\"module\">alert(1)</script>",
        );
        assert!(
            csp.contains("'sha256-bhHHL3z2vDgxUt0W3dWQOrprscmda2Y5pLsLg4GF+pI='"),
            "{csp}"
        );
        assert_eq!(csp.matches("'sha256-").count(), 1);
        assert!(csp.contains("'wasm-unsafe-eval'") && csp.contains("frame-ancestors 'none'"));
        assert_eq!(base64(b"foob"), "Zm9vYg==");
        assert_eq!(base64(b"fooba"), "Zm9vYmE=");
    }
}
