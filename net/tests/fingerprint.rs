//! Fingerprints as people copy them: the relay's own form, openssl's colon form, and text
//! that is neither (refused, never a panic).

use proptest::prelude::*;
use springlock_net::{BadFingerprint, Fingerprint};

#[test]
fn the_relays_form_and_openssls_form_read_the_same() {
    let fingerprint = Fingerprint::of(b"a certificate's DER bytes");
    let shown = fingerprint.to_string();
    assert_eq!(shown.len(), 64);
    assert_eq!(shown.parse(), Ok(fingerprint));
    let openssl: Vec<String> = fingerprint.0.iter().map(|b| format!("{b:02X}")).collect();
    assert_eq!(openssl.join(":").parse(), Ok(fingerprint));
    assert_eq!(
        format!("  {shown}\n").parse(),
        Ok(fingerprint),
        "copied with spaces"
    );
    assert_ne!(Fingerprint::of(b"another certificate"), fingerprint);
}

#[test]
fn text_that_is_not_a_fingerprint_is_refused() {
    let good = "ab".repeat(32);
    let colons = vec!["ab"; 32].join(":");
    for bad in [
        String::new(),
        "ab".repeat(31),
        "ab".repeat(33),
        format!("{}g", &good[..63]),
        format!("{good}:"),
        format!(":{good}"),
        colons.replacen(':', "", 1),
        colons.replacen(":ab", ":a:b", 1),
        format!("{colons}:ab"),
        "é".repeat(32),
        vec!["é"; 32].join(":"),
        "0x".to_owned() + &good[2..],
    ] {
        assert_eq!(bad.parse::<Fingerprint>(), Err(BadFingerprint), "{bad:?}");
    }
}

proptest! {
    #[test]
    fn any_fingerprint_reads_back(bytes in any::<[u8; 32]>()) {
        let fingerprint = Fingerprint(bytes);
        prop_assert_eq!(fingerprint.to_string().parse(), Ok(fingerprint));
    }

    /// Either written form with one character changed, dropped or added: read as what it
    /// now says, or refused; never a panic.
    #[test]
    fn a_mangled_fingerprint_is_read_as_written_or_refused(
        bytes in any::<[u8; 32]>(),
        colons in any::<bool>(),
        at in any::<prop::sample::Index>(),
        edit in 0..3u8,
        put in prop::sample::select(vec!['0', 'f', 'F', ':', 'g', ' ', 'é']),
    ) {
        let written = match colons {
            false => Fingerprint(bytes).to_string(),
            true => bytes.iter().map(|b| format!("{b:02X}")).collect::<Vec<_>>().join(":"),
        };
        let mut chars: Vec<char> = written.chars().collect();
        let i = at.index(chars.len());
        match edit {
            0 => chars[i] = put,
            1 => drop(chars.remove(i)),
            _ => chars.insert(i, put),
        }
        let text: String = chars.into_iter().collect();
        if let Ok(read) = text.parse::<Fingerprint>() {
            let digits = text.trim().replace(':', "").to_lowercase();
            prop_assert_eq!(read.to_string(), digits);
        }
    }
}
