//! Random names from the OS RNG, and the checks that make them the only way user input ever
//! becomes part of a path or a query: session ids, share tokens and the lab token.

use std::fmt;

/// Bytes of a session id (hex: twice as many characters).
pub const SESSION_ID_BYTES: usize = 16;

/// Bytes of a share token or the lab token (base64url: 43 characters, 256 bits).
pub const TOKEN_BYTES: usize = 32;

/// Characters of a token: 32 bytes in unpadded base64url.
pub const TOKEN_CHARS: usize = 43;

/// Characters of a share token the lab's list shows.
pub const SHARE_PREFIX_CHARS: usize = 6;

/// The OS RNG failed: nothing random can be made, so nothing is started.
#[derive(Debug, thiserror::Error)]
#[error("the operating system's random number generator failed ({0}); cannot make ids or tokens")]
pub struct RngError(getrandom::Error);

fn random<const N: usize>() -> Result<[u8; N], RngError> {
    let mut bytes = [0u8; N];
    getrandom::fill(&mut bytes).map_err(RngError)?;
    Ok(bytes)
}

/// A session id: 16 random bytes as 32 lowercase hex characters.
#[derive(Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SessionId(String);

impl SessionId {
    /// A fresh random id.
    pub fn random() -> Result<Self, RngError> {
        let bytes = random::<SESSION_ID_BYTES>()?;
        Ok(Self(bytes.iter().map(|b| format!("{b:02x}")).collect()))
    }

    /// `s` if it is exactly 32 lowercase hex characters, else `None`.
    pub fn parse(s: &str) -> Option<Self> {
        let ok = s.len() == 2 * SESSION_ID_BYTES
            && s.bytes()
                .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b));
        ok.then(|| Self(s.to_owned()))
    }

    /// The id as text.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for SessionId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl fmt::Debug for SessionId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "SessionId({})", self.0)
    }
}

/// A share token or the lab token: 32 random bytes, unpadded base64url (43 characters).
#[derive(Clone, PartialEq, Eq, Hash)]
pub struct Token(String);

impl Token {
    /// A fresh random token.
    pub fn random() -> Result<Self, RngError> {
        Ok(Self(base64url(&random::<TOKEN_BYTES>()?)))
    }

    /// `s` if it has exactly the shape of a token, else `None`.
    pub fn parse(s: &str) -> Option<Self> {
        let ok = s.len() == TOKEN_CHARS
            && s.bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
        ok.then(|| Self(s.to_owned()))
    }

    /// The token as text.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The token's SHA-256 (FIPS 180-4): what the library stores of a share token. A token
    /// has 256 random bits, so no slow password hash is needed: guessing a preimage of its
    /// hash is as hopeless as guessing the token, however fast each guess is.
    pub fn sha256(&self) -> [u8; 32] {
        use sha2::Digest as _;
        sha2::Sha256::digest(self.0.as_bytes()).into()
    }

    /// The first characters, by which the lab tells its share links apart (36 of the 256
    /// bits: what is left is still far beyond guessing).
    pub fn prefix(&self) -> &str {
        &self.0[..SHARE_PREFIX_CHARS]
    }

    /// Compares in time independent of where the first difference is (for the lab token).
    pub fn matches(&self, candidate: &str) -> bool {
        let (a, b) = (self.0.as_bytes(), candidate.as_bytes());
        a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
    }
}

impl fmt::Debug for Token {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Never in logs in full.
        write!(f, "Token({}…)", &self.0[..4.min(self.0.len())])
    }
}

/// RFC 4648 §5 base64url without padding.
fn base64url(bytes: &[u8]) -> String {
    base64_with(
        bytes,
        b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_",
        false,
    )
}

/// RFC 4648 §4 base64 with padding (a CSP hash's encoding).
pub(crate) fn base64(bytes: &[u8]) -> String {
    base64_with(
        bytes,
        b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/",
        true,
    )
}

/// RFC 4648 base64 of `bytes` in `alphabet`, `=`-padded to whole quanta when `pad`.
fn base64_with(bytes: &[u8], alphabet: &[u8; 64], pad: bool) -> String {
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let n = chunk
            .iter()
            .enumerate()
            .fold(0u32, |n, (i, &b)| n | u32::from(b) << (16 - 8 * i));
        for i in 0..4 {
            if i <= chunk.len() {
                out.push(alphabet[(n >> (18 - 6 * i) & 63) as usize] as char);
            } else if pad {
                out.push('=');
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64url_matches_rfc_4648_vectors() {
        // RFC 4648 §10, padding removed.
        for (input, expected) in [
            ("", ""),
            ("f", "Zg"),
            ("fo", "Zm8"),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg"),
            ("fooba", "Zm9vYmE"),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64url(input.as_bytes()), expected);
        }
        assert_eq!(base64url(&[0xfb, 0xff]), "-_8");
    }

    #[test]
    fn random_names_have_the_promised_shape() {
        let id = SessionId::random().unwrap();
        assert_eq!(SessionId::parse(id.as_str()), Some(id.clone()));
        let token = Token::random().unwrap();
        assert_eq!(token.as_str().len(), TOKEN_CHARS);
        assert!(Token::parse(token.as_str()).is_some());
        assert_ne!(Token::random().unwrap(), token);
        assert!(token.matches(token.as_str()));
        assert!(!token.matches(&token.as_str()[1..]));
        assert_eq!(token.prefix(), &token.as_str()[..6]);
    }

    #[test]
    fn sha256_matches_fips_180_vectors() {
        // FIPS 180-4 examples (NIST CSRC "SHA256.pdf"): "abc".
        let hex = |b: [u8; 32]| b.iter().map(|b| format!("{b:02x}")).collect::<String>();
        let abc = Token("abc".into());
        assert_eq!(
            hex(abc.sha256()),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }

    #[test]
    fn anything_else_is_refused() {
        for bad in [
            "",
            "../../etc/passwd",
            "0123456789ABCDEF0123456789abcdef",
            "0123456789abcdef0123456789abcde",
            "0123456789abcdef0123456789abcdef0",
            "..%2F..%2Fetc",
        ] {
            assert!(SessionId::parse(bad).is_none(), "{bad}");
        }
        assert!(Token::parse(&"a".repeat(42)).is_none());
        assert!(Token::parse(&format!("{}/", "a".repeat(42))).is_none());
        assert!(Token::parse(&format!("{}.", "a".repeat(42))).is_none());
    }
}
