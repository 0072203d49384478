//! Provenance: what every output says about where it came from.
//!
//! One home for the facts that stimulus manifests, session sidecars,
//! reports and exports all record: the program's name and version, content
//! hashes (SHA-256, lower-case hex) and wall-clock timestamps (UTC,
//! ISO 8601 with milliseconds).

use sha2::{Digest, Sha256};

/// The program name and version written into every output, e.g.
/// `texsearch 0.1.0`.
#[must_use]
pub fn software_version() -> String {
    format!("texsearch {}", env!("CARGO_PKG_VERSION"))
}

/// SHA-256 of `bytes`, lower-case hex (64 characters).
#[must_use]
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

/// Lower-case hex of `bytes`.
#[must_use]
pub fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write;
    bytes.iter().fold(String::new(), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

/// The current UTC time as ISO 8601 with milliseconds, e.g.
/// `2026-01-31T12:00:00.250Z`.
#[must_use]
pub fn utc_now() -> String {
    let since = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    utc_iso8601(since.as_secs(), since.subsec_millis())
}

/// `secs` since the Unix epoch (plus `millis`) as ISO 8601 UTC.
#[must_use]
pub fn utc_iso8601(secs: u64, millis: u32) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    // Howard Hinnant's days-to-civil algorithm (proleptic Gregorian).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1_460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}.{millis:03}Z",
        rem / 3_600,
        rem % 3_600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_times_match_known_dates() {
        assert_eq!(utc_iso8601(0, 0), "1970-01-01T00:00:00.000Z");
        // 2000-02-29 (a leap day in a century leap year) 12:34:56 UTC.
        assert_eq!(utc_iso8601(951_827_696, 7), "2000-02-29T12:34:56.007Z");
        assert_eq!(utc_iso8601(1_798_761_599, 999), "2026-12-31T23:59:59.999Z");
    }

    #[test]
    fn sha256_of_abc_is_the_fips_vector() {
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }

    #[test]
    fn the_version_names_the_program() {
        assert!(software_version().starts_with("texsearch "));
    }
}
