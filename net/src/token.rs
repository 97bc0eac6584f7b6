//! Join tokens: HMAC-SHA256 of the match id under the server's secret.
//!
//! The game's backend, which shares the secret with the relay, mints a token per match and
//! hands it to its players; the relay checks it in constant time. Both live here, in the client
//! crate, so that neither a backend nor a game has to link the server.

use hmac::{Hmac, Mac};
use serde::{Deserialize, Serialize};
use sha2::Sha256;

/// Tells tokens of this protocol apart from other uses of the same secret.
const CONTEXT: &[u8] = b"springlock-join-v1\0";

/// Proof of admission to a match.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Token(pub [u8; 32]);

/// Text that is not a token: anything but 64 hex digits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("a token is 64 hex digits")]
pub struct BadTokenText;

fn mac(secret: &[u8], match_id: &str) -> Hmac<Sha256> {
    // HMAC takes keys of any length, so this cannot fail.
    let mut mac = Hmac::<Sha256>::new_from_slice(secret).expect("any key length");
    mac.update(CONTEXT);
    mac.update(match_id.as_bytes());
    mac
}

impl Token {
    /// The token admitting players to `match_id`.
    pub fn mint(secret: &[u8], match_id: &str) -> Self {
        Self(mac(secret, match_id).finalize().into_bytes().into())
    }

    /// Whether this token admits to `match_id`, compared in constant time.
    pub fn admits(&self, secret: &[u8], match_id: &str) -> bool {
        mac(secret, match_id).verify_slice(&self.0).is_ok()
    }

    /// The token as 64 lower-case hex digits, for command lines and configuration.
    pub fn to_hex(&self) -> String {
        hex::encode(self.0)
    }
}

impl std::str::FromStr for Token {
    type Err = BadTokenText;

    /// Reads 64 hex digits (surrounding whitespace allowed).
    fn from_str(text: &str) -> Result<Self, BadTokenText> {
        let mut bytes = [0u8; 32];
        hex::decode_to_slice(text.trim(), &mut bytes).map_err(|_| BadTokenText)?;
        Ok(Self(bytes))
    }
}

impl std::fmt::Debug for Token {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Token(..)")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_token_admits_its_match_only_and_survives_hex() {
        let t = Token::mint(b"secret", "arena");
        assert!(t.admits(b"secret", "arena"));
        assert!(!t.admits(b"secret", "arena2"));
        assert!(!t.admits(b"other", "arena"));
        assert_eq!(t.to_hex().parse::<Token>(), Ok(t));
        assert_eq!(format!(" {}\n", t.to_hex()).parse::<Token>(), Ok(t));
    }

    #[test]
    fn text_that_is_not_64_hex_digits_is_refused() {
        let good = Token::mint(b"s", "m").to_hex();
        for bad in [
            String::new(),
            good[..63].to_owned(),
            format!("{good}0"),
            format!("+{}", &good[1..]),
            format!("g{}", &good[1..]),
            "é".repeat(32),
        ] {
            assert_eq!(bad.parse::<Token>(), Err(BadTokenText), "{bad:?}");
        }
    }
}
