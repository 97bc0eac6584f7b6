//! Join tokens: one per player or spectator, HMAC-SHA256 over the match id, the name, the
//! role and an expiry, under a secret the game's backend shares with the relay.
//!
//! The claims travel in clear beside the MAC, so the relay can say exactly what is wrong with
//! a token (forged, for another match, expired, for another player's slot). Minting and
//! checking live here, in the client crate, so neither a backend nor a game links the server.

use crate::MAX_NAME_LEN;
use hmac::{Hmac, Mac};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// Tells tokens of this protocol apart from other uses of the same secret.
const CONTEXT: &[u8] = b"springlock-player-token-v4\0";

/// Longest token text accepted: the hex of the largest token there can be.
const MAX_TEXT_LEN: usize = 2 * (3 * 10 + 1 + 2 * MAX_NAME_LEN + 33 + 32);

/// What a token admits its holder as.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Role {
    /// Takes a slot and sends inputs; its hash counts in the majority.
    #[default]
    Player,
    /// Watches: receives every frame and checks its own hashes, sends no input, and is never
    /// counted; told alone if it desyncs.
    Spectator,
}

/// Proof that a player (or spectator) may take part in a match, until a time.
///
/// Its claims are boxed: a token rides in every hello, and the hello is the largest of the
/// client's messages, whose enum a relay moves for every input (the wire form is the same).
#[derive(Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Token(Box<Claims>);

/// What a token says, and the MAC over it.
#[derive(Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
struct Claims {
    match_id: String,
    player: String,
    role: Role,
    /// Seconds since the Unix epoch after which the token admits nobody.
    expires: u64,
    /// The SHA-256 of the match settings the backend chose, if it binds them: the relay
    /// then admits the holder only with those settings.
    settings: Option<[u8; 32]>,
    mac: [u8; 32],
}

/// What is wrong with a token.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum TokenError {
    /// The MAC does not match the claims: forged, altered, or minted with another secret.
    #[error("the token was not minted with this server's secret")]
    Forged,
    /// A valid token for another match.
    #[error("the token is for another match")]
    OtherMatch,
    /// A valid token whose time is up.
    #[error("the token has expired")]
    Expired,
    /// Its match id or name is longer than [`MAX_NAME_LEN`]: not checked further, so a
    /// stranger's long fields cost no hashing.
    #[error("the token's match id or name is longer than {MAX_NAME_LEN} bytes")]
    TooLong,
}

/// Text that is not a token.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("not a springlock token (hex of at most {MAX_TEXT_LEN} digits)")]
pub struct BadTokenText;

/// The MAC over every claim, to finalize (minting) or verify (checking).
fn mac(secret: &[u8], claims: &Claims) -> Hmac<Sha256> {
    // HMAC takes keys of any length, so this cannot fail.
    let mut mac = Hmac::<Sha256>::new_from_slice(secret).expect("any key length");
    mac.update(CONTEXT);
    // Lengths first, so that no two claims share their bytes.
    for part in [claims.match_id.as_bytes(), claims.player.as_bytes()] {
        mac.update(&(part.len() as u64).to_le_bytes());
        mac.update(part);
    }
    mac.update(&[claims.role as u8]);
    mac.update(&claims.expires.to_le_bytes());
    match &claims.settings {
        Some(digest) => {
            mac.update(&[1]);
            mac.update(digest);
        }
        None => mac.update(&[0]),
    }
    mac
}

/// The digest a token binds settings by.
pub fn settings_digest(settings: &[u8]) -> [u8; 32] {
    Sha256::digest(settings).into()
}

/// Seconds since the Unix epoch (0 before it).
fn unix_seconds(t: SystemTime) -> u64 {
    t.duration_since(UNIX_EPOCH).map_or(0, |d| d.as_secs())
}

/// The expiry `ttl` from now by the system clock; past what the clock can hold, never.
fn seconds_from_now(ttl: Duration) -> u64 {
    SystemTime::now()
        .checked_add(ttl)
        .map_or(u64::MAX, unix_seconds)
}

impl Token {
    /// The token admitting `player` to `match_id` until `expires`, as a player.
    pub fn mint(secret: &[u8], match_id: &str, player: &str, expires: SystemTime) -> Self {
        Self::mint_as(Role::Player, secret, match_id, player, expires)
    }

    /// The token admitting `name` to `match_id` in `role` until `expires`.
    pub fn mint_as(
        role: Role,
        secret: &[u8],
        match_id: &str,
        name: &str,
        expires: SystemTime,
    ) -> Self {
        Self::mint_until(role, secret, match_id, name, unix_seconds(expires))
    }

    fn mint_until(role: Role, secret: &[u8], match_id: &str, name: &str, expires: u64) -> Self {
        let mut claims = Claims {
            match_id: match_id.to_owned(),
            player: name.to_owned(),
            role,
            expires,
            settings: None,
            mac: [0; 32],
        };
        claims.mac = mac(secret, &claims).finalize().into_bytes().into();
        Self(Box::new(claims))
    }

    /// This token, bound to the match settings `settings` (minted again under `secret`):
    /// the relay admits its holder only to a match with exactly these settings, so that
    /// whoever joins first cannot choose others.
    pub fn with_settings(mut self, secret: &[u8], settings: &[u8]) -> Self {
        self.0.settings = Some(settings_digest(settings));
        self.0.mac = mac(secret, &self.0).finalize().into_bytes().into();
        self
    }

    /// The token admitting `player` to `match_id` for `ttl` from now, as a player.
    ///
    /// It reads the system clock, which `wasm32-unknown-unknown` has none of (std panics
    /// there): tokens are minted by a backend, and a browser only parses them; [`Token::mint`]
    /// takes the expiry instead.
    pub fn mint_for(secret: &[u8], match_id: &str, player: &str, ttl: Duration) -> Self {
        Self::mint_until(
            Role::Player,
            secret,
            match_id,
            player,
            seconds_from_now(ttl),
        )
    }

    /// The token admitting spectator `name` to `match_id` for `ttl` from now (the system
    /// clock, as [`Token::mint_for`]).
    pub fn spectator_for(secret: &[u8], match_id: &str, name: &str, ttl: Duration) -> Self {
        Self::mint_until(
            Role::Spectator,
            secret,
            match_id,
            name,
            seconds_from_now(ttl),
        )
    }

    /// The match it is for.
    pub fn match_id(&self) -> &str {
        &self.0.match_id
    }
    /// The player it names: the name the player plays (or watches) under.
    pub fn player(&self) -> &str {
        &self.0.player
    }
    /// What it admits its holder as.
    pub fn role(&self) -> Role {
        self.0.role
    }
    /// The digest of the settings it binds ([`settings_digest`]), if it binds any.
    pub fn settings(&self) -> Option<&[u8; 32]> {
        self.0.settings.as_ref()
    }
    /// When it stops admitting; None if that is past what the system clock can hold (a
    /// token that never expires, or one whose sender claims so).
    pub fn expires(&self) -> Option<SystemTime> {
        UNIX_EPOCH.checked_add(Duration::from_secs(self.0.expires))
    }

    /// Whether it admits its player to `match_id` at `now`: the lengths of its fields, the
    /// MAC (in constant time), then the match, then the time.
    pub fn check(&self, secret: &[u8], match_id: &str, now: SystemTime) -> Result<(), TokenError> {
        if self.0.match_id.len() > MAX_NAME_LEN || self.0.player.len() > MAX_NAME_LEN {
            return Err(TokenError::TooLong);
        }
        mac(secret, &self.0)
            .verify_slice(&self.0.mac)
            .map_err(|_| TokenError::Forged)?;
        if self.0.match_id != match_id {
            return Err(TokenError::OtherMatch);
        }
        if unix_seconds(now) >= self.0.expires {
            return Err(TokenError::Expired);
        }
        Ok(())
    }

    /// The token as text (lower-case hex), for command lines and configuration.
    pub fn to_text(&self) -> String {
        let bytes = bincode::serde::encode_to_vec(self, bincode::config::standard())
            .expect("a token always encodes");
        hex::encode(bytes)
    }
}

impl std::str::FromStr for Token {
    type Err = BadTokenText;

    /// Reads [`Token::to_text`]'s form (surrounding whitespace allowed).
    fn from_str(text: &str) -> Result<Self, BadTokenText> {
        let text = text.trim();
        if text.len() > MAX_TEXT_LEN {
            return Err(BadTokenText);
        }
        let bytes = hex::decode(text).map_err(|_| BadTokenText)?;
        let config = bincode::config::standard().with_limit::<{ MAX_TEXT_LEN / 2 }>();
        let (token, used): (Token, usize) =
            bincode::serde::decode_from_slice(&bytes, config).map_err(|_| BadTokenText)?;
        let names_fit =
            token.0.match_id.len() <= MAX_NAME_LEN && token.0.player.len() <= MAX_NAME_LEN;
        if used != bytes.len() || !names_fit {
            return Err(BadTokenText);
        }
        Ok(token)
    }
}

impl std::fmt::Debug for Token {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Token")
            .field("match_id", &self.0.match_id)
            .field("player", &self.0.player)
            .field("role", &self.0.role)
            .field("expires", &self.0.expires)
            .field("settings", &self.0.settings.map(hex::encode))
            .finish_non_exhaustive()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_longer_than_a_name_are_refused_before_the_mac_is_computed() {
        let now = SystemTime::now();
        let long = "x".repeat(MAX_NAME_LEN + 1);
        let minted = Token::mint(b"secret", &long, "ada", now + HOUR);
        assert_eq!(
            minted.check(b"secret", &long, now),
            Err(TokenError::TooLong)
        );
        let minted = Token::mint(b"secret", "arena", &long, now + HOUR);
        assert_eq!(
            minted.check(b"secret", "arena", now),
            Err(TokenError::TooLong)
        );
        let longest = "x".repeat(MAX_NAME_LEN);
        let minted = Token::mint(b"secret", "arena", &longest, now + HOUR);
        assert_eq!(minted.check(b"secret", "arena", now), Ok(()));
    }

    const HOUR: Duration = Duration::from_secs(3600);

    #[test]
    fn a_token_admits_its_player_to_its_match_until_it_expires() {
        let now = SystemTime::now();
        let t = Token::mint(b"secret", "arena", "ada", now + HOUR);
        assert_eq!((t.match_id(), t.player()), ("arena", "ada"));
        assert_eq!(t.check(b"secret", "arena", now), Ok(()));
        assert_eq!(
            t.check(b"secret", "arena2", now),
            Err(TokenError::OtherMatch)
        );
        assert_eq!(t.check(b"other", "arena", now), Err(TokenError::Forged));
        assert_eq!(
            t.check(b"secret", "arena", now + 2 * HOUR),
            Err(TokenError::Expired)
        );
    }

    #[test]
    fn altered_claims_are_forgeries() {
        let now = SystemTime::now();
        let t = Token::mint(b"secret", "arena", "ada", now + HOUR);
        let mut bob = t.clone();
        bob.0.player = "bob".into();
        let mut later = t.clone();
        later.0.expires += 3600;
        let mut watching = t.clone();
        watching.0.role = Role::Spectator;
        let mut shifted = t.clone();
        // "arena" + "ada" must not equal "aren" + "aada".
        shifted.0.match_id = "aren".into();
        shifted.0.player = "aada".into();
        for forged in [bob, later, watching, shifted] {
            assert_eq!(
                forged.check(b"secret", forged.match_id(), now),
                Err(TokenError::Forged)
            );
        }
    }

    #[test]
    fn a_ttl_past_the_clock_never_expires_and_any_claimed_expiry_reads_without_panic() {
        let forever = Token::spectator_for(b"s", "m", "eve", Duration::MAX);
        let far = SystemTime::now() + 1000 * 365 * 24 * HOUR;
        assert_eq!(forever.check(b"s", "m", far), Ok(()));
        // None where the clock cannot hold u64::MAX seconds (Linux's cannot: i64 seconds).
        let never = |t: &Token| t.expires().is_none_or(|at| at > far);
        assert!(never(&forever));
        assert!(never(&Token::mint_for(b"s", "m", "p", Duration::MAX)));
        // A sender may claim any expiry; reading it back does not panic.
        let mut claimed = Token::mint_for(b"s", "m", "p", HOUR);
        claimed.0.expires = u64::MAX;
        let read: Token = claimed.to_text().parse().unwrap();
        assert!(never(&read));
        let soon = Token::mint_for(b"s", "m", "p", HOUR).expires().unwrap();
        let off = soon.duration_since(SystemTime::now()).unwrap();
        assert!(
            off <= HOUR && off > HOUR - Duration::from_secs(2),
            "{off:?}"
        );
    }

    #[test]
    fn a_spectators_token_says_so_and_survives_its_text() {
        let t = Token::spectator_for(b"s", "m", "eve", HOUR);
        assert_eq!(t.role(), Role::Spectator);
        assert_eq!(Token::mint_for(b"s", "m", "eve", HOUR).role(), Role::Player);
        let back: Token = t.to_text().parse().unwrap();
        assert_eq!(back.role(), Role::Spectator);
        assert_eq!(back.check(b"s", "m", SystemTime::now()), Ok(()));
    }

    #[test]
    fn tokens_survive_their_text_and_bad_text_is_refused() {
        let t = Token::mint_for(b"s", "m", "p", HOUR);
        let text = t.to_text();
        assert_eq!(text.parse::<Token>(), Ok(t.clone()));
        assert_eq!(format!(" {text}\n").parse::<Token>(), Ok(t));
        let long_name = Token::mint_for(b"s", "m", &"x".repeat(MAX_NAME_LEN + 1), HOUR);
        for bad in [
            String::new(),
            text[..text.len() - 2].to_owned(),
            format!("{text}00"),
            format!("+{}", &text[1..]),
            format!("g{}", &text[1..]),
            "é".repeat(40),
            "0".repeat(MAX_TEXT_LEN + 2),
            "ff".repeat(60),
            long_name.to_text(),
        ] {
            assert_eq!(bad.parse::<Token>(), Err(BadTokenText), "{bad:?}");
        }
    }
}
