use crate::{TransportError, WriteBuf};

/// A received message: the key it was published on and its payload, borrowed
/// from transport memory for the duration of the callback.
#[derive(Debug, Clone, Copy)]
pub struct Sample<'a> {
    pub key: &'a str,
    pub payload: &'a [u8],
    /// The payload was read in place from shared memory (no copy on the way).
    pub shared_memory: bool,
    /// Bytes the sender attached beside the payload (Zenoh attachments,
    /// e.g. rmw_zenoh's sequence number, timestamp and GID); `None` without.
    pub attachment: Option<&'a [u8]>,
}

/// A liveliness change: `key` appeared (`alive`) or disappeared.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LivelinessEvent {
    pub key: String,
    pub alive: bool,
}

/// Called on the transport's receive thread for every sample; keep it short
/// (decode, validate, hand over to a bounded channel).
pub type SampleHandler = Box<dyn FnMut(Sample<'_>) + Send + 'static>;
/// How a [`Query`] is answered: key, payload, attachment.
pub(crate) type ReplyFn<'a> =
    &'a mut dyn FnMut(&str, &[u8], Option<&[u8]>) -> Result<(), TransportError>;

/// A query received by a queryable: the key it asked on, its parameters
/// (Zenoh selector parameters, `a=1;b=2`) and payload, and a way to answer.
pub struct Query<'a> {
    pub key: &'a str,
    pub parameters: &'a str,
    pub payload: Option<&'a [u8]>,
    pub(crate) reply: ReplyFn<'a>,
}

impl Query<'_> {
    /// Answers with `payload` on `key` (a key the query's selector matches),
    /// with an optional attachment. A query may get several replies.
    pub fn reply(
        &mut self,
        key: &str,
        payload: &[u8],
        attachment: Option<&[u8]>,
    ) -> Result<(), TransportError> {
        (self.reply)(key, payload, attachment)
    }
}

/// One reply to a [`Transport::get`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reply {
    pub key: String,
    pub payload: Vec<u8>,
    pub attachment: Option<Vec<u8>>,
}

/// Called on the transport's thread for every query; answer there.
pub type QueryHandler = Box<dyn FnMut(Query<'_>) + Send + 'static>;
/// Called on the transport's thread for every liveliness change.
pub type LivelinessHandler = Box<dyn FnMut(LivelinessEvent) + Send + 'static>;

/// A publisher bound to one key. Dropping it right after a put can lose
/// what no subscriber has read yet (on iceoryx2 a sample lives in its
/// publisher's memory); keep it until its last messages must have arrived.
pub trait Publisher: Send + Sync {
    /// Publishes a copy of `payload`.
    fn put(&self, payload: &[u8]) -> Result<(), TransportError> {
        self.put_with(payload.len(), &mut |buf| buf.write(payload))
    }

    /// Publishes a message of exactly `len` bytes written in place by `write` into
    /// the transport's own buffer (shared memory for zero-copy backends), avoiding
    /// an intermediate copy. `write` must fill all `len` bytes.
    fn put_with(
        &self,
        len: usize,
        write: &mut dyn FnMut(&mut WriteBuf<'_>),
    ) -> Result<(), TransportError>;

    /// Publishes `payload` with `attachment` beside it (what ROS 2's
    /// rmw_zenoh requires on every sample). Backends without attachments
    /// refuse.
    fn put_attached(&self, payload: &[u8], attachment: &[u8]) -> Result<(), TransportError> {
        let _ = (payload, attachment);
        Err(TransportError::Unsupported("attachments"))
    }

    fn key(&self) -> &str;

    /// Whether at least one subscriber is currently matched (as far as this
    /// backend can tell). Lets a caller wait before a burst it must not lose.
    fn has_subscribers(&self) -> bool;
}

/// Keeps a subscription alive; dropping it unsubscribes.
pub trait Subscription: Send {}

/// Keeps a liveliness token declared; dropping it withdraws the token.
pub trait Token: Send {}

/// The transport API every backend implements.
pub trait Transport: Send + Sync {
    /// The backend's name: `zenoh`, `zenoh-shm` or `iceoryx2`.
    fn kind(&self) -> &'static str;

    /// This process's id on the transport (a Zenoh session's ZID, in
    /// Zenoh's own text form: lowercase hex without leading zeros, so 1 to
    /// 32 digits; what ROS 2's graph tokens name a node by).
    fn session_id(&self) -> String;

    fn publisher(&self, key: &str) -> Result<Box<dyn Publisher>, TransportError>;

    /// Subscribes to every key matching `pattern` (`*` one chunk, `**` any chunks),
    /// including publishers that appear later.
    fn subscribe(
        &self,
        pattern: &str,
        handler: SampleHandler,
    ) -> Result<Box<dyn Subscription>, TransportError>;

    fn declare_token(&self, key: &str) -> Result<Box<dyn Token>, TransportError>;

    /// Watches tokens matching `pattern`; tokens alive at the time of the call are
    /// reported as appearing.
    fn watch_liveliness(
        &self,
        pattern: &str,
        handler: LivelinessHandler,
    ) -> Result<Box<dyn Subscription>, TransportError>;

    /// Answers queries on keys matching `pattern` (request/reply: operator
    /// commands, a latched topic's history). Backends without queries
    /// refuse.
    fn declare_queryable(
        &self,
        pattern: &str,
        handler: QueryHandler,
    ) -> Result<Box<dyn Subscription>, TransportError> {
        let _ = (pattern, handler);
        Err(TransportError::Unsupported("queries"))
    }

    /// Asks every queryable matching `selector` (`key` or `key?params`) with
    /// an optional payload and collects the replies until all have answered
    /// or `timeout` has passed.
    fn get(
        &self,
        selector: &str,
        payload: Option<&[u8]>,
        timeout: std::time::Duration,
    ) -> Result<Vec<Reply>, TransportError> {
        let _ = (selector, payload, timeout);
        Err(TransportError::Unsupported("queries"))
    }
}
