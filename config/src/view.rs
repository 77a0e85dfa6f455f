//! `[view]`: the live view, a Foxglove WebSocket server for an operator on
//! the surface or on a tether. Off unless asked for: it opens a TCP port.

use crate::Validator;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ViewConfig {
    /// Serve the live view at all.
    pub enabled: bool,
    /// The one address it binds, `host:port` (a numeric address: no name
    /// lookup decides which interface a vehicle exposes).
    pub listen: String,
    /// Viewers connected at once; one more is told why and closed.
    pub max_clients: usize,
    /// Messages waiting for one viewer; past it that viewer's newest
    /// messages are dropped (and counted), nobody else's.
    pub client_queue_messages: usize,
}

impl Default for ViewConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            listen: "127.0.0.1:8765".to_string(),
            max_clients: 4,
            client_queue_messages: 256,
        }
    }
}

impl ViewConfig {
    /// The address to bind, if `listen` is one.
    pub fn address(&self) -> Option<std::net::SocketAddr> {
        self.listen.parse().ok()
    }

    pub(crate) fn validate(&self, v: &mut Validator) {
        v.check(
            self.address().is_some(),
            "view.listen",
            format!("{:?}", self.listen),
            "must be a numeric address and port, e.g. \"127.0.0.1:8765\" or \"[::1]:8765\"",
        );
        v.int_range("view.max_clients", self.max_clients, 1, 64);
        v.int_range("view.client_queue_messages", self.client_queue_messages, 1, 65_536);
    }
}

#[cfg(test)]
mod tests {
    use crate::validate::problems;

    #[test]
    fn off_by_default_and_on_loopback() {
        let c = crate::Config::default();
        assert!(!c.view.enabled);
        assert!(c.view.address().is_some_and(|a| a.ip().is_loopback()));
    }

    #[test]
    fn bad_values_are_named() {
        let p = problems(
            "[view]\nenabled = true\nlisten = \"vehicle.local:8765\"\nmax_clients = 0\nclient_queue_messages = 0\n",
        );
        assert!(p.contains("view.listen = \"vehicle.local:8765\""), "{p}");
        assert!(p.contains("view.max_clients = 0"), "{p}");
        assert!(p.contains("view.client_queue_messages = 0"), "{p}");
        assert_eq!(problems("[view]\nenabled = true\nlisten = \"0.0.0.0:9000\"\n"), "");
    }
}
