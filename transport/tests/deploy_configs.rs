//! Every config file in `deploy/` parses: TOML with the typed (deny-unknown)
//! structs, Zenoh json5 with Zenoh's own loader.

use std::path::{Path, PathBuf};

use aim_transport::TransportConfig;

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct TransportOnly {
    transport: TransportConfig,
}

fn files(dir: &Path, ext: &str, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let p = entry.path();
        if p.is_dir() {
            files(&p, ext, out);
        } else if p.extension().and_then(|e| e.to_str()) == Some(ext) {
            out.push(p);
        }
    }
}

fn deploy() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy")
}

#[test]
fn transport_tomls_parse() {
    let mut tomls = Vec::new();
    files(&deploy().join("transport"), "toml", &mut tomls);
    assert!(tomls.len() >= 4, "found {tomls:?}");
    for path in tomls {
        let text = std::fs::read_to_string(&path).expect("readable");
        let parsed: TransportOnly =
            toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let _ = parsed.transport;
    }
}

#[test]
fn zenoh_json5_configs_load_with_zenohs_loader() {
    let mut json5 = Vec::new();
    files(&deploy(), "json5", &mut json5);
    assert!(json5.len() >= 4, "found {json5:?}");
    for path in json5 {
        if let Err(e) = zenoh::Config::from_file(&path) {
            panic!("{}: {e}", path.display());
        }
    }
}

/// `tls/` endpoints are refused at start (zenoh#2557), so no shipped config
/// may carry one, in our TOML or in a json5 for zenohd.
#[test]
fn no_deploy_config_has_a_tls_endpoint() {
    let mut found = Vec::new();
    files(&deploy(), "json5", &mut found);
    files(&deploy(), "toml", &mut found);
    assert!(found.len() >= 10, "found {found:?}");
    for path in found {
        let text = std::fs::read_to_string(&path).expect("readable");
        assert!(
            !text.contains("\"tls/"),
            "{} has a tls/ endpoint: use quic/",
            path.display()
        );
    }
}

#[test]
fn unknown_fields_are_rejected() {
    let err = TransportConfig::from_toml("kind = \"zenoh\"\nspeed = 3\n").unwrap_err();
    assert!(err.to_string().contains("speed"), "{err}");
    let err = TransportConfig::from_toml("kind = \"carrier-pigeon\"\n").unwrap_err();
    assert!(err.to_string().contains("carrier-pigeon"), "{err}");
    let ok = TransportConfig::from_toml("").expect("all defaults");
    assert_eq!(ok, TransportConfig::default());
}
