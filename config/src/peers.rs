//! Who a UDP sensor accepts datagrams from: `allow = ["192.168.1.30",
//! "192.168.1.31:5602"]` in a `[[sensors.udp]]` entry.

use std::net::{IpAddr, SocketAddr};

/// One allowed sender: an address, and optionally the one port it sends from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UdpPeer {
    pub ip: IpAddr,
    /// `None`: any port of `ip`.
    pub port: Option<u16>,
}

impl UdpPeer {
    /// `address` or `address:port` (IPv6 with a port in brackets:
    /// `[fd00::1]:5602`); `None` for anything else, host names included
    /// (a name would need a resolver the vehicle LAN may not have).
    pub fn parse(text: &str) -> Option<UdpPeer> {
        let text = text.trim();
        if let Ok(a) = text.parse::<SocketAddr>() {
            return Some(UdpPeer { ip: a.ip().to_canonical(), port: Some(a.port()) });
        }
        text.parse::<IpAddr>().ok().map(|ip| UdpPeer { ip: ip.to_canonical(), port: None })
    }

    /// Whether a datagram from `from` is this sender's. An IPv4 sender seen
    /// through a dual-stack socket (`::ffff:a.b.c.d`) is the same sender.
    pub fn matches(&self, from: SocketAddr) -> bool {
        from.ip().to_canonical() == self.ip && self.port.is_none_or(|p| p == from.port())
    }
}

/// Whether `from` may send: with no list every sender may.
pub fn peer_allowed(allow: Option<&[UdpPeer]>, from: SocketAddr) -> bool {
    allow.is_none_or(|peers| peers.iter().any(|p| p.matches(from)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn addr(s: &str) -> SocketAddr {
        s.parse().unwrap()
    }

    #[test]
    fn addresses_with_and_without_port() {
        let any_port = UdpPeer::parse("192.168.1.30").unwrap();
        assert!(any_port.matches(addr("192.168.1.30:40000")));
        assert!(!any_port.matches(addr("192.168.1.31:40000")));
        let one_port = UdpPeer::parse("192.168.1.31:5602").unwrap();
        assert!(one_port.matches(addr("192.168.1.31:5602")));
        assert!(!one_port.matches(addr("192.168.1.31:5603")));
        let v6 = UdpPeer::parse("[fd00::7]:10110").unwrap();
        assert!(v6.matches(addr("[fd00::7]:10110")));
        assert!(!v6.matches(addr("[fd00::8]:10110")));
    }

    #[test]
    fn an_ipv4_sender_on_a_dual_stack_socket_is_recognised() {
        let p = UdpPeer::parse("10.0.0.5").unwrap();
        assert!(p.matches(addr("[::ffff:10.0.0.5]:1234")));
    }

    #[test]
    fn names_and_garbage_are_not_peers() {
        for bad in ["ins.local", "", "192.168.1", "192.168.1.30:99999", "10.0.0.1/24", "*"] {
            assert_eq!(UdpPeer::parse(bad), None, "{bad}");
        }
    }

    #[test]
    fn no_list_lets_everyone_in_and_a_list_only_its_own() {
        assert!(peer_allowed(None, addr("1.2.3.4:5")));
        let list = [UdpPeer::parse("1.2.3.4").unwrap()];
        assert!(peer_allowed(Some(&list), addr("1.2.3.4:5")));
        assert!(!peer_allowed(Some(&list), addr("1.2.3.5:5")));
    }
}
