//! Join tokens: HMAC-SHA256 of the match id under the server's secret.
//!
//! The game's backend, which shares the secret, mints a token per match; the server checks
//! it in constant time. Nobody without a token joins; once admitted, the server assigns the
//! player's slot and stamps every relayed input with it.

use hmac::{Hmac, Mac};
use sha2::Sha256;
use springlock_net::Token;

/// Tells tokens of this protocol apart from other uses of the same secret.
const CONTEXT: &[u8] = b"springlock-join-v1\0";

fn mac(secret: &[u8], match_id: &str) -> Hmac<Sha256> {
    // HMAC takes keys of any length, so this cannot fail.
    let mut mac = Hmac::<Sha256>::new_from_slice(secret).expect("any key length");
    mac.update(CONTEXT);
    mac.update(match_id.as_bytes());
    mac
}

/// The token admitting players to `match_id`.
pub fn mint(secret: &[u8], match_id: &str) -> Token {
    Token(mac(secret, match_id).finalize().into_bytes().into())
}

/// Whether `token` admits to `match_id`, compared in constant time.
pub fn verify(secret: &[u8], match_id: &str, token: &Token) -> bool {
    mac(secret, match_id).verify_slice(&token.0).is_ok()
}

/// A token as 64 hex digits, for command lines and configuration.
pub fn to_hex(token: &Token) -> String {
    token.0.iter().map(|b| format!("{b:02x}")).collect()
}

/// A token from 64 hex digits.
pub fn from_hex(text: &str) -> Option<Token> {
    let text = text.trim();
    if text.len() != 64 || !text.is_ascii() {
        return None;
    }
    let mut out = [0u8; 32];
    for (i, b) in out.iter_mut().enumerate() {
        *b = u8::from_str_radix(&text[2 * i..2 * i + 2], 16).ok()?;
    }
    Some(Token(out))
}
