//! Key-expression matching for backends without native wildcards (iceoryx2).
//! Keys are `/`-separated chunks; in a pattern `*` matches one chunk and `**`
//! zero or more chunks, as in Zenoh.

use crate::TransportError;

/// Checks that `key` is a concrete key: non-empty chunks, no wildcards, no
/// leading or trailing `/`, only `[A-Za-z0-9_./-]` and `~`.
pub fn check_key(key: &str) -> Result<(), TransportError> {
    check(key, false)
}

pub fn check_pattern(pattern: &str) -> Result<(), TransportError> {
    check(pattern, true)
}

fn check(key: &str, wildcards: bool) -> Result<(), TransportError> {
    let err = |reason: &str| TransportError::Key {
        key: key.to_owned(),
        reason: reason.to_owned(),
    };
    if key.is_empty() {
        return Err(err("empty"));
    }
    for chunk in key.split('/') {
        if chunk.is_empty() {
            return Err(err("empty chunk"));
        }
        if chunk == "*" || chunk == "**" {
            if !wildcards {
                return Err(err("wildcards are not allowed here"));
            }
            continue;
        }
        if !chunk
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.' | b'~'))
        {
            return Err(err("only [A-Za-z0-9_.~-] and '/' are allowed"));
        }
    }
    Ok(())
}

/// Whether the concrete `key` matches `pattern`.
pub fn matches(pattern: &str, key: &str) -> bool {
    let p: Vec<&str> = pattern.split('/').collect();
    let k: Vec<&str> = key.split('/').collect();
    match_chunks(&p, &k)
}

fn match_chunks(p: &[&str], k: &[&str]) -> bool {
    match (p.first(), k.first()) {
        (None, None) => true,
        (Some(&"**"), _) => match_chunks(&p[1..], k) || (!k.is_empty() && match_chunks(p, &k[1..])),
        (Some(&"*"), Some(_)) => match_chunks(&p[1..], &k[1..]),
        (Some(a), Some(b)) if a == b => match_chunks(&p[1..], &k[1..]),
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wildcards_match_like_zenoh() {
        assert!(matches("aim/f/agent/*/map", "aim/f/agent/r1/map"));
        assert!(!matches("aim/f/agent/*/map", "aim/f/agent/r1/pose"));
        assert!(!matches("aim/f/agent/*/map", "aim/f/agent/a/b/map"));
        assert!(matches("aim/f/**", "aim/f/agent/r1/map"));
        assert!(matches("aim/**/map", "aim/map"));
        assert!(matches("aim/f/alive/agent/*", "aim/f/alive/agent/r9"));
        assert!(matches("a/b", "a/b"));
        assert!(!matches("a/b", "a/b/c"));
    }

    #[test]
    fn keys_are_checked() {
        assert!(check_key("aim/f/agent/r1/map").is_ok());
        assert!(check_key("aim//x").is_err());
        assert!(check_key("aim/*").is_err());
        assert!(check_pattern("aim/*").is_ok());
        assert!(check_key("/aim").is_err());
        assert!(check_key("aim/x y").is_err());
    }
}
