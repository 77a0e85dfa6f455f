//! `[sensors]`: every endpoint the vehicle's sensors talk on.

use crate::Validator;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorsConfig {
    /// The multibeam's 7k record stream over TCP.
    pub sonar: Option<SonarTcpConfig>,
    /// Serial sensors (INS NMEA, DVL PD0/PD6, ...).
    pub serial: Vec<SerialSensorConfig>,
    /// UDP navigation broadcast on the vehicle LAN.
    pub udp: Vec<UdpSensorConfig>,
    /// Linux PPS device.
    pub pps: Option<PpsConfig>,
    /// Vehicle CAN bus.
    pub can: Option<CanConfig>,
}

/// Wire format of a byte stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StreamFormat {
    S7k,
    Nmea,
    Pd0,
    Pd6,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SonarTcpConfig {
    /// Sensor name, used in topics (`/raw/<name>`) and health.
    pub name: String,
    /// `host:port` of the sonar's 7k data port.
    pub address: String,
    /// First reconnect delay, seconds; doubles up to `reconnect_max_s`.
    pub reconnect_initial_s: f64,
    pub reconnect_max_s: f64,
}

impl Default for SonarTcpConfig {
    fn default() -> Self {
        Self {
            name: "sonar".into(),
            address: "127.0.0.1:7000".into(),
            reconnect_initial_s: 0.1,
            reconnect_max_s: 5.0,
        }
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Parity {
    #[default]
    None,
    Odd,
    Even,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SerialSensorConfig {
    pub name: String,
    /// Device path, e.g. `/dev/ttyS1`.
    pub path: PathBuf,
    pub baud: u32,
    pub parity: Parity,
    pub data_bits: u8,
    pub stop_bits: u8,
    pub format: StreamFormat,
    /// First delay before reopening a port that vanished (USB serial
    /// unplugged, EIO), seconds; doubles up to `reopen_max_s`.
    pub reopen_initial_s: f64,
    pub reopen_max_s: f64,
}

impl Default for SerialSensorConfig {
    fn default() -> Self {
        Self {
            name: "ins".into(),
            path: PathBuf::from("/dev/ttyS1"),
            baud: 115_200,
            parity: Parity::None,
            data_bits: 8,
            stop_bits: 1,
            format: StreamFormat::Nmea,
            reopen_initial_s: 0.5,
            reopen_max_s: 5.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UdpSensorConfig {
    pub name: String,
    /// `address:port` to bind: the vehicle LAN address, e.g. `192.168.1.10:5602`.
    pub bind: String,
    pub format: StreamFormat,
    /// The senders accepted, `address` or `address:port`; datagrams from
    /// anyone else are dropped and counted. Left out: every sender is
    /// accepted (a configuration from before the key keeps working) and the
    /// service warns at start.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub allow: Option<Vec<String>>,
}

impl Default for UdpSensorConfig {
    fn default() -> Self {
        Self {
            name: "nav_udp".into(),
            bind: "127.0.0.1:5602".into(),
            format: StreamFormat::Nmea,
            allow: None,
        }
    }
}

impl UdpSensorConfig {
    /// The parsed `allow` list (`None`: everyone); entries that do not
    /// parse are left out here, validation has already refused them.
    pub fn allowed_peers(&self) -> Option<Vec<crate::UdpPeer>> {
        self.allow.as_ref().map(|l| l.iter().filter_map(|s| crate::UdpPeer::parse(s)).collect())
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpsConfig {
    pub name: String,
    /// e.g. `/dev/pps0`.
    pub device: PathBuf,
}

impl Default for PpsConfig {
    fn default() -> Self {
        Self { name: "pps".into(), device: PathBuf::from("/dev/pps0") }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CanConfig {
    pub name: String,
    /// SocketCAN interface, e.g. `can0`.
    pub interface: String,
    /// id -> signal table.
    pub signals: Vec<CanSignalConfig>,
    /// First delay before reopening the interface after an error (link
    /// down), seconds; doubles up to `reopen_max_s`.
    pub reopen_initial_s: f64,
    pub reopen_max_s: f64,
}

impl Default for CanConfig {
    fn default() -> Self {
        Self {
            name: "can".into(),
            interface: "can0".into(),
            signals: Vec::new(),
            reopen_initial_s: 0.5,
            reopen_max_s: 5.0,
        }
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Endianness {
    #[default]
    Little,
    Big,
}

/// One signal in a CAN frame: `value = raw * scale + offset`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CanSignalConfig {
    pub name: String,
    /// CAN identifier (11- or 29-bit).
    pub id: u32,
    /// 29-bit (extended) identifier. A standard id 0x123 and an extended id
    /// 0x123 are different frames on the bus, so this is explicit.
    #[serde(default)]
    pub extended: bool,
    /// First byte of the signal in the 8-byte payload.
    pub start_byte: u8,
    /// Length in bytes (1, 2, 4 or 8).
    pub length: u8,
    #[serde(default = "one")]
    pub scale: f64,
    #[serde(default)]
    pub offset: f64,
    #[serde(default)]
    pub unit: String,
    #[serde(default)]
    pub signed: bool,
    #[serde(default)]
    pub endianness: Endianness,
}

fn one() -> f64 {
    1.0
}

fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 32
        && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

impl SensorsConfig {
    pub(crate) fn validate(&self, v: &mut Validator) {
        let mut names: Vec<String> = Vec::new();
        let mut name = |v: &mut Validator, key: String, n: &str| {
            v.check(valid_name(n), &key, n, "1-32 letters, digits, '-' or '_'");
            v.check(!names.iter().any(|m| m == n), &key, n, "sensor names must be unique");
            names.push(n.to_string());
        };
        if let Some(s) = &self.sonar {
            name(v, "sensors.sonar.name".into(), &s.name);
            v.check(
                s.address.parse::<std::net::SocketAddr>().is_ok() || s.address.contains(':'),
                "sensors.sonar.address",
                &s.address,
                "must be host:port",
            );
            v.positive("sensors.sonar.reconnect_initial_s", s.reconnect_initial_s);
            v.check(
                s.reconnect_max_s >= s.reconnect_initial_s,
                "sensors.sonar.reconnect_max_s",
                s.reconnect_max_s,
                "must be at least reconnect_initial_s",
            );
        }
        for (i, s) in self.serial.iter().enumerate() {
            let k = |f: &str| format!("sensors.serial[{i}].{f}");
            name(v, k("name"), &s.name);
            v.int_range(&k("baud"), s.baud, 300, 4_000_000);
            v.int_range(&k("data_bits"), s.data_bits, 5, 8);
            v.check((1..=2).contains(&s.stop_bits), &k("stop_bits"), s.stop_bits, "must be 1 or 2");
            v.positive(&k("reopen_initial_s"), s.reopen_initial_s);
            v.check(
                s.reopen_max_s >= s.reopen_initial_s && s.reopen_max_s.is_finite(),
                &k("reopen_max_s"),
                s.reopen_max_s,
                "must be at least reopen_initial_s",
            );
            v.check(
                s.format != StreamFormat::S7k,
                &k("format"),
                "s7k",
                "7k comes over TCP, not serial",
            );
        }
        for (i, s) in self.udp.iter().enumerate() {
            let k = |f: &str| format!("sensors.udp[{i}].{f}");
            name(v, k("name"), &s.name);
            v.check(
                s.bind.parse::<std::net::SocketAddr>().is_ok(),
                &k("bind"),
                &s.bind,
                "must be address:port",
            );
            if let Some(allow) = &s.allow {
                v.check(
                    !allow.is_empty(),
                    &k("allow"),
                    "[]",
                    "must name at least one sender; leave the key out to accept any",
                );
                for (j, peer) in allow.iter().enumerate() {
                    v.check(
                        crate::UdpPeer::parse(peer).is_some(),
                        &format!("sensors.udp[{i}].allow[{j}]"),
                        peer,
                        "must be an IP address, optionally with :port (e.g. 192.168.1.30:5602)",
                    );
                }
            }
        }
        if let Some(p) = &self.pps {
            name(v, "sensors.pps.name".into(), &p.name);
        }
        if let Some(c) = &self.can {
            name(v, "sensors.can.name".into(), &c.name);
            v.check(
                !c.interface.is_empty() && c.interface.len() < 16,
                "sensors.can.interface",
                &c.interface,
                "must be a network interface name of 1-15 characters",
            );
            v.positive("sensors.can.reopen_initial_s", c.reopen_initial_s);
            v.check(
                c.reopen_max_s >= c.reopen_initial_s && c.reopen_max_s.is_finite(),
                "sensors.can.reopen_max_s",
                c.reopen_max_s,
                "must be at least reopen_initial_s",
            );
            let mut signal_names: Vec<&str> = Vec::new();
            for (i, s) in c.signals.iter().enumerate() {
                let k = |f: &str| format!("sensors.can.signals[{i}].{f}");
                v.check(!s.name.is_empty(), &k("name"), &s.name, "must not be empty");
                v.check(
                    !signal_names.contains(&s.name.as_str()),
                    &k("name"),
                    &s.name,
                    "signal names must be unique",
                );
                signal_names.push(&s.name);
                if s.extended {
                    v.check(s.id <= 0x1FFF_FFFF, &k("id"), s.id, "must fit in 29 bits");
                } else {
                    v.check(
                        s.id <= 0x7FF,
                        &k("id"),
                        s.id,
                        "a standard id fits in 11 bits (set extended = true for 29-bit ids)",
                    );
                }
                v.check(s.offset.is_finite(), &k("offset"), s.offset, "must be finite");
                v.check(
                    matches!(s.length, 1 | 2 | 4 | 8),
                    &k("length"),
                    s.length,
                    "must be 1, 2, 4 or 8",
                );
                v.check(
                    u16::from(s.start_byte) + u16::from(s.length) <= 8,
                    &k("start_byte"),
                    s.start_byte,
                    "start_byte + length must be at most 8",
                );
                v.check(
                    s.scale.is_finite() && s.scale != 0.0,
                    &k("scale"),
                    s.scale,
                    "must be finite and non-zero",
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::validate::problems;

    #[test]
    fn can_standard_id_must_fit_11_bits_unless_extended() {
        let sig = |extra: &str| {
            format!(
                "[sensors.can]\n[[sensors.can.signals]]\nname = \"t\"\nid = 0x18FF0010\nstart_byte = 0\nlength = 4\n{extra}"
            )
        };
        let e = problems(&sig(""));
        assert!(e.contains("sensors.can.signals[0].id") && e.contains("extended = true"), "{e}");
        assert_eq!(problems(&sig("extended = true\n")), "");
    }

    #[test]
    fn can_signal_names_are_unique_and_fit_the_payload() {
        let e = problems(
            "[sensors.can]\n\
             [[sensors.can.signals]]\nname = \"depth\"\nid = 1\nstart_byte = 0\nlength = 2\n\
             [[sensors.can.signals]]\nname = \"depth\"\nid = 2\nstart_byte = 6\nlength = 4\n",
        );
        assert!(e.contains("signals[1].name = depth: signal names must be unique"), "{e}");
        assert!(e.contains("signals[1].start_byte = 6"), "{e}");
    }

    #[test]
    fn serial_reopen_delays_are_checked() {
        let e = problems(
            "[[sensors.serial]]\nname = \"ins\"\nreopen_initial_s = 2.0\nreopen_max_s = 1.0\n",
        );
        assert!(e.contains("sensors.serial[0].reopen_max_s = 1"), "{e}");
        let e = problems("[[sensors.serial]]\nname = \"ins\"\nreopen_initial_s = -1.0\n");
        assert!(e.contains("sensors.serial[0].reopen_initial_s = -1"), "{e}");
    }

    #[test]
    fn duplicate_sensor_names_across_kinds_are_rejected() {
        let e = problems("[sensors.pps]\nname = \"ins\"\n[[sensors.serial]]\nname = \"ins\"\n");
        assert!(e.contains("sensor names must be unique"), "{e}");
    }

    #[test]
    fn udp_allow_entries_must_be_addresses() {
        let udp = |allow: &str| {
            format!("[[sensors.udp]]\nname = \"nav\"\nbind = \"127.0.0.1:5602\"\n{allow}")
        };
        assert_eq!(problems(&udp("")), "");
        assert_eq!(problems(&udp("allow = [\"192.168.1.30\", \"192.168.1.31:5602\"]\n")), "");
        let e = problems(&udp("allow = [\"192.168.1.30\", \"ins.local\"]\n"));
        assert!(e.contains("sensors.udp[0].allow[1] = ins.local"), "{e}");
        assert!(!e.contains("allow[0]"), "{e}");
        let e = problems(&udp("allow = []\n"));
        assert!(e.contains("sensors.udp[0].allow") && e.contains("leave the key out"), "{e}");
    }
}
