//! Zenoh and Zenoh shared-memory backends.

use std::sync::{Arc, Mutex};

use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;
use zenoh::shm::{
    BlockOn, GarbageCollect, PosixShmProviderBackend, ShmProvider, ShmProviderBuilder,
};
use zenoh::Wait;

use crate::api::{
    LivelinessEvent, LivelinessHandler, Publisher, Sample, SampleHandler, Subscription, Token,
    Transport,
};
use crate::keyexpr::{check_zenoh_key as check_key, check_zenoh_pattern as check_pattern};
use crate::{Query, QueryHandler, Reply, TransportError, WriteBuf, ZenohConfig, ZenohMode};

fn zerr(e: impl std::fmt::Display) -> TransportError {
    TransportError::Zenoh(e.to_string())
}

/// Builds the Zenoh config: the json5 file or text through Zenoh's own loader,
/// then the TOML fields on top.
pub fn zenoh_config(cfg: &ZenohConfig, shm: bool) -> Result<zenoh::Config, TransportError> {
    let mut zc = if let Some(path) = &cfg.config_file {
        zenoh::Config::from_file(path).map_err(|e| TransportError::ConfigFile {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?
    } else if let Some(text) = &cfg.config_json5 {
        zenoh::Config::from_json5(text)
            .map_err(|e| TransportError::Config(format!("zenoh json5: {e}")))?
    } else {
        zenoh::Config::default()
    };
    let mut set = |key: &str, value: String| {
        zc.insert_json5(key, &value)
            .map_err(|e| TransportError::Config(format!("zenoh {key} = {value}: {e}")))
    };
    if let Some(mode) = cfg.mode {
        let m = match mode {
            ZenohMode::Peer => "peer",
            ZenohMode::Client => "client",
            ZenohMode::Router => "router",
        };
        set("mode", format!("\"{m}\""))?;
    }
    let list = |v: &[String]| {
        format!(
            "[{}]",
            v.iter()
                .map(|e| format!("\"{e}\""))
                .collect::<Vec<_>>()
                .join(",")
        )
    };
    if !cfg.connect.is_empty() {
        set("connect/endpoints", list(&cfg.connect))?;
        if cfg.retry_connect && cfg.mode == Some(ZenohMode::Client) {
            // A client's open waits (retrying) for its router instead of
            // failing at once; peers retry in the background anyway.
            set("connect/timeout_ms", "-1".into())?;
        }
    }
    if !cfg.listen.is_empty() {
        set("listen/endpoints", list(&cfg.listen))?;
    } else if cfg.tls.is_some() && matches!(cfg.mode, None | Some(ZenohMode::Peer)) {
        // Zenoh's default for a peer is plain TCP on every interface; a
        // secured process takes peer connections over mutual TLS (in QUIC)
        // only.
        set("listen/endpoints", list(&["quic/[::]:0".to_owned()]))?;
    }
    set(
        "scouting/multicast/enabled",
        cfg.multicast_scouting.to_string(),
    )?;
    if shm {
        set("transport/shared_memory/enabled", "true".into())?;
    }
    if cfg.max_message_bytes > 0 {
        set(
            "transport/link/rx/max_message_size",
            cfg.max_message_bytes.to_string(),
        )?;
    }
    if cfg.max_sessions > 0 {
        set(
            "transport/unicast/max_sessions",
            cfg.max_sessions.to_string(),
        )?;
    }
    if let Some(tls) = &cfg.tls {
        let path = |p: &std::path::Path| -> Result<String, TransportError> {
            if !p.is_file() {
                return Err(TransportError::ConfigFile {
                    path: p.display().to_string(),
                    reason: "no such file (see `aim certs`)".into(),
                });
            }
            // A json5 string.
            Ok(format!("{:?}", p.display().to_string()))
        };
        set("transport/link/tls/root_ca_certificate", path(&tls.ca)?)?;
        set("transport/link/tls/listen_certificate", path(&tls.cert)?)?;
        set("transport/link/tls/listen_private_key", path(&tls.key)?)?;
        set("transport/link/tls/connect_certificate", path(&tls.cert)?)?;
        set("transport/link/tls/connect_private_key", path(&tls.key)?)?;
        set("transport/link/tls/enable_mtls", "true".into())?;
        set(
            "transport/link/tls/verify_name_on_connect",
            tls.verify_name_on_connect.to_string(),
        )?;
    }
    if let Some(auth) = &cfg.usrpwd {
        let file_err = |p: &std::path::Path, reason: String| TransportError::ConfigFile {
            path: p.display().to_string(),
            reason,
        };
        match (&auth.user, &auth.password_file) {
            (Some(user), Some(file)) => {
                let text = std::fs::read_to_string(file)
                    .map_err(|e| file_err(file, format!("{e} (see `aim certs`)")))?;
                let password = text.lines().next().unwrap_or("").trim();
                if password.is_empty() {
                    return Err(file_err(file, "the password file is empty".into()));
                }
                if user.is_empty() || user.contains(':') {
                    return Err(TransportError::Config(format!(
                        "usrpwd.user {user:?}: not empty and without ':'"
                    )));
                }
                set("transport/auth/usrpwd/user", format!("{user:?}"))?;
                set("transport/auth/usrpwd/password", format!("{password:?}"))?;
            }
            (None, None) => {}
            _ => {
                return Err(TransportError::Config(
                    "usrpwd: give both user and password_file, or neither".into(),
                ))
            }
        }
        if let Some(dict) = &auth.dictionary_file {
            if !dict.is_file() {
                return Err(file_err(dict, "no such file (see `aim certs`)".into()));
            }
            set(
                "transport/auth/usrpwd/dictionary_file",
                format!("{:?}", dict.display().to_string()),
            )?;
        }
    }
    if let Some(file) = &cfg.access_control_file {
        let text = std::fs::read_to_string(file).map_err(|e| TransportError::ConfigFile {
            path: file.display().to_string(),
            reason: e.to_string(),
        })?;
        set("access_control", text)?;
    }
    refuse_unsound_endpoints(&zc)?;
    Ok(zc)
}

/// Refuses `tls/` endpoints, whether they come from the TOML fields or a
/// json5 file: zenoh-link-tls (1.10) aliases one rustls stream between its
/// reading and its writing task (eclipse-zenoh/zenoh#2557), a data race that
/// aborted this project's routers under load. `quic/` links carry the same
/// mutual TLS on separate streams.
fn refuse_unsound_endpoints(zc: &zenoh::Config) -> Result<(), TransportError> {
    for key in ["listen/endpoints", "connect/endpoints"] {
        // A list, or a list per mode ({router: [...], peer: [...]}).
        let json = zc.get_json(key).map_err(zerr)?;
        let value: serde_json::Value = serde_json::from_str(&json).map_err(zerr)?;
        let mut endpoints = Vec::new();
        collect_strings(&value, &mut endpoints);
        if let Some(bad) = endpoints
            .into_iter()
            .find(|e| e.trim().to_ascii_lowercase().starts_with("tls/"))
        {
            return Err(TransportError::UnsoundEndpoint { endpoint: bad });
        }
    }
    Ok(())
}

fn collect_strings(value: &serde_json::Value, out: &mut Vec<String>) {
    match value {
        serde_json::Value::String(s) => out.push(s.clone()),
        serde_json::Value::Array(items) => items.iter().for_each(|v| collect_strings(v, out)),
        serde_json::Value::Object(map) => map.values().for_each(|v| collect_strings(v, out)),
        _ => {}
    }
}

/// The most replies (and reply bytes) one `get` collects.
const MAX_REPLIES: usize = 256;
const MAX_REPLY_BYTES: usize = 64 << 20;

pub struct ZenohTransport {
    session: zenoh::Session,
    shm: Option<Arc<ShmProvider<PosixShmProviderBackend>>>,
    shm_threshold_bytes: usize,
    express: bool,
}

impl ZenohTransport {
    pub fn open(cfg: &ZenohConfig, shm: bool) -> Result<Self, TransportError> {
        let zc = zenoh_config(cfg, shm)?;
        let session = zenoh::open(zc).wait().map_err(zerr)?;
        let shm = if shm {
            let provider = ShmProviderBuilder::default_backend(cfg.shm_pool_bytes)
                .wait()
                .map_err(|e| {
                    TransportError::Shm(format!(
                        "cannot create a {} byte pool: {e}",
                        cfg.shm_pool_bytes
                    ))
                })?;
            Some(Arc::new(provider))
        } else {
            None
        };
        Ok(Self {
            session,
            shm,
            shm_threshold_bytes: cfg.shm_threshold_bytes,
            express: cfg.express,
        })
    }
}

impl Drop for ZenohTransport {
    fn drop(&mut self) {
        if let Err(e) = self.session.close().wait() {
            tracing::debug!("closing the zenoh session: {e}");
        }
    }
}

struct ZenohPublisher {
    key: String,
    publisher: zenoh::pubsub::Publisher<'static>,
    shm: Option<Arc<ShmProvider<PosixShmProviderBackend>>>,
    shm_threshold_bytes: usize,
}

impl Publisher for ZenohPublisher {
    fn put_with(
        &self,
        len: usize,
        write: &mut dyn FnMut(&mut WriteBuf<'_>),
    ) -> Result<(), TransportError> {
        match &self.shm {
            Some(provider) if len >= self.shm_threshold_bytes => {
                let mut sbuf = provider
                    .alloc(len)
                    .with_policy::<BlockOn<GarbageCollect>>()
                    .wait()
                    .map_err(|e| {
                        TransportError::Shm(format!("cannot allocate {len} bytes: {e:?}"))
                    })?;
                let mut buf = WriteBuf::from_init(&mut sbuf[..]);
                write(&mut buf);
                debug_assert_eq!(buf.written(), len);
                self.publisher.put(sbuf).wait().map_err(zerr)
            }
            _ => {
                let mut vec = vec![0u8; len];
                let mut buf = WriteBuf::from_init(&mut vec);
                write(&mut buf);
                let written = buf.written();
                vec.truncate(written);
                self.publisher.put(vec).wait().map_err(zerr)
            }
        }
    }

    fn put_attached(&self, payload: &[u8], attachment: &[u8]) -> Result<(), TransportError> {
        self.publisher
            .put(payload.to_vec())
            .attachment(attachment.to_vec())
            .wait()
            .map_err(zerr)
    }

    fn key(&self) -> &str {
        &self.key
    }

    fn has_subscribers(&self) -> bool {
        self.publisher
            .matching_status()
            .wait()
            .map(|m| m.matching())
            .unwrap_or(false)
    }
}

struct Held<T: Send>(#[allow(dead_code)] T);
impl<T: Send> Subscription for Held<T> {}
impl<T: Send> Token for Held<T> {}

impl Transport for ZenohTransport {
    fn kind(&self) -> &'static str {
        if self.shm.is_some() {
            "zenoh-shm"
        } else {
            "zenoh"
        }
    }

    fn session_id(&self) -> String {
        self.session.zid().to_string()
    }

    fn publisher(&self, key: &str) -> Result<Box<dyn Publisher>, TransportError> {
        check_key(key)?;
        let publisher = self
            .session
            .declare_publisher(key.to_owned())
            .congestion_control(CongestionControl::Block)
            .express(self.express)
            .wait()
            .map_err(zerr)?;
        Ok(Box::new(ZenohPublisher {
            key: key.to_owned(),
            publisher,
            shm: self.shm.clone(),
            shm_threshold_bytes: self.shm_threshold_bytes,
        }))
    }

    fn subscribe(
        &self,
        pattern: &str,
        handler: SampleHandler,
    ) -> Result<Box<dyn Subscription>, TransportError> {
        check_pattern(pattern)?;
        let handler = Mutex::new(handler);
        let sub = self
            .session
            .declare_subscriber(pattern.to_owned())
            .callback(move |sample| {
                let payload = sample.payload();
                let attachment = sample.attachment().map(|a| a.to_bytes());
                let attachment = attachment.as_deref();
                let Ok(mut h) = handler.lock() else { return };
                match payload.as_shm() {
                    Some(shm) => h(Sample {
                        // Zero-copy: the slice is the publisher's shared memory.
                        key: sample.key_expr().as_str(),
                        payload: shm,
                        shared_memory: true,
                        attachment,
                    }),
                    None => {
                        let bytes = payload.to_bytes();
                        h(Sample {
                            key: sample.key_expr().as_str(),
                            payload: &bytes,
                            shared_memory: false,
                            attachment,
                        })
                    }
                }
            })
            .wait()
            .map_err(zerr)?;
        Ok(Box::new(Held(sub)))
    }

    fn declare_token(&self, key: &str) -> Result<Box<dyn Token>, TransportError> {
        check_key(key)?;
        let token = self
            .session
            .liveliness()
            .declare_token(key.to_owned())
            .wait()
            .map_err(zerr)?;
        Ok(Box::new(Held(token)))
    }

    fn watch_liveliness(
        &self,
        pattern: &str,
        handler: LivelinessHandler,
    ) -> Result<Box<dyn Subscription>, TransportError> {
        check_pattern(pattern)?;
        let handler = Mutex::new(handler);
        let sub = self
            .session
            .liveliness()
            .declare_subscriber(pattern.to_owned())
            .history(true)
            .callback(move |sample| {
                let event = LivelinessEvent {
                    key: sample.key_expr().as_str().to_owned(),
                    alive: sample.kind() == SampleKind::Put,
                };
                if let Ok(mut h) = handler.lock() {
                    h(event);
                }
            })
            .wait()
            .map_err(zerr)?;
        Ok(Box::new(Held(sub)))
    }

    fn declare_queryable(
        &self,
        pattern: &str,
        handler: QueryHandler,
    ) -> Result<Box<dyn Subscription>, TransportError> {
        check_pattern(pattern)?;
        let handler = Mutex::new(handler);
        let q = self
            .session
            .declare_queryable(pattern.to_owned())
            .callback(move |query| {
                let payload = query.payload().map(|p| p.to_bytes());
                let params = query.parameters().as_str().to_owned();
                let key = query.key_expr().as_str().to_owned();
                let mut reply = |k: &str, p: &[u8], a: Option<&[u8]>| {
                    let mut r = query.reply(k.to_owned(), p.to_vec());
                    if let Some(a) = a {
                        r = r.attachment(a.to_vec());
                    }
                    r.wait().map_err(zerr)
                };
                let mut h = handler
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner);
                h(Query {
                    key: &key,
                    parameters: &params,
                    payload: payload.as_deref(),
                    reply: &mut reply,
                });
            })
            .wait()
            .map_err(zerr)?;
        Ok(Box::new(Held(q)))
    }

    fn get(
        &self,
        selector: &str,
        payload: Option<&[u8]>,
        timeout: std::time::Duration,
    ) -> Result<Vec<Reply>, TransportError> {
        let key = selector.split_once('?').map_or(selector, |(k, _)| k);
        check_pattern(key)?;
        // Every matching queryable answers, every reply is kept (a latched
        // topic's history comes from each of its publishers).
        let mut get = self
            .session
            .get(selector.to_owned())
            .target(zenoh::query::QueryTarget::All)
            .consolidation(zenoh::query::ConsolidationMode::None)
            .timeout(timeout);
        if let Some(p) = payload {
            get = get.payload(p.to_vec());
        }
        let replies = get.wait().map_err(zerr)?;
        let mut out = Vec::new();
        let mut bytes = 0usize;
        while let Ok(reply) = replies.recv() {
            match reply.result() {
                // Bounded: a flood of replies is cut, not collected.
                Ok(sample) if out.len() >= MAX_REPLIES || bytes >= MAX_REPLY_BYTES => {
                    tracing::debug!(
                        "dropping a reply to {selector} on {} (over {MAX_REPLIES} replies or {MAX_REPLY_BYTES} bytes)",
                        sample.key_expr()
                    );
                }
                Ok(sample) => out.push({
                    bytes += sample.payload().len();
                    Reply {
                        key: sample.key_expr().as_str().to_owned(),
                        payload: sample.payload().to_bytes().into_owned(),
                        attachment: sample.attachment().map(|a| a.to_bytes().into_owned()),
                    }
                }),
                Err(e) => tracing::debug!(
                    "error reply to {selector}: {}",
                    String::from_utf8_lossy(&e.payload().to_bytes())
                ),
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::UserPassword;

    fn with(auth: UserPassword) -> Result<zenoh::Config, TransportError> {
        let cfg = ZenohConfig {
            usrpwd: Some(auth),
            ..ZenohConfig::default()
        };
        zenoh_config(&cfg, false)
    }

    #[test]
    fn tls_endpoints_are_refused_wherever_they_come_from() {
        let endpoint = |e: &str| ZenohConfig {
            connect: vec![e.to_owned()],
            ..ZenohConfig::default()
        };
        let refused = zenoh_config(&endpoint("tls/10.0.0.1:7447"), false);
        assert!(
            matches!(&refused, Err(TransportError::UnsoundEndpoint { endpoint }) if endpoint == "tls/10.0.0.1:7447"),
            "{refused:?}"
        );
        assert!(refused.unwrap_err().to_string().contains("quic/"));
        assert!(zenoh_config(&endpoint("quic/10.0.0.1:7447"), false).is_ok());
        let json5 = ZenohConfig {
            config_json5: Some(
                r#"{ listen: { endpoints: { router: ["tcp/0.0.0.0:7447"], peer: ["TLS/0.0.0.0:0"] } } }"#
                    .into(),
            ),
            ..ZenohConfig::default()
        };
        assert!(matches!(
            zenoh_config(&json5, false),
            Err(TransportError::UnsoundEndpoint { .. })
        ));
    }

    #[test]
    fn user_password_settings_are_checked() {
        let dir = tempfile::tempdir().expect("temp dir");
        let pw = dir.path().join("r.password");
        std::fs::write(&pw, "s3cret\n").expect("write");
        assert!(with(UserPassword {
            user: Some("r".into()),
            password_file: Some(pw.clone()),
            dictionary_file: None,
        })
        .is_ok());
        let missing = with(UserPassword {
            user: Some("r".into()),
            password_file: Some(dir.path().join("nope")),
            dictionary_file: None,
        });
        assert!(matches!(missing, Err(TransportError::ConfigFile { .. })));
        let empty = dir.path().join("empty");
        std::fs::write(&empty, "\n").expect("write");
        let e = with(UserPassword {
            user: Some("r".into()),
            password_file: Some(empty),
            dictionary_file: None,
        });
        assert!(e.is_err_and(|e| e.to_string().contains("empty")));
        let half = with(UserPassword {
            user: Some("r".into()),
            ..UserPassword::default()
        });
        assert!(half.is_err_and(|e| e.to_string().contains("both")));
        let colon = with(UserPassword {
            user: Some("a:b".into()),
            password_file: Some(pw),
            dictionary_file: None,
        });
        assert!(colon.is_err());
        let no_dict = with(UserPassword {
            dictionary_file: Some(dir.path().join("passwords.txt")),
            ..UserPassword::default()
        });
        assert!(matches!(no_dict, Err(TransportError::ConfigFile { .. })));
    }
}
